"""Count the OpenCL programs a study builds, without running it.

    python tools/count_builds.py configs/lecture.yaml [configs/other.yaml ...]

For each study: its cells, the distinct programs they need (``runner.build_programs``
builds one per distinct ``engine.program_key``: what ``run.json``'s ``build.programs``
records) and the distinct program texts (the device's cache and PoCL's key on the source
and the build options). Numbers that reach a kernel as arguments do not add programs;
numbers pasted into the source do. Parsing a study with an estimated scene reference runs
that reference on the device first (its build is not counted here).
"""
from __future__ import annotations

import sys
import time

from mcqcl import codegen, engine
from mcqcl.study.config import load_study
from mcqcl.catalog.integrands import resolve_integrand


def count(path: str) -> dict:
    """{"cells", "programs", "sources", "plan_seconds"} of the study at ``path``."""
    study = load_study(path, trusted_code=True)
    t0 = time.perf_counter()
    keys, sources = set(), set()
    for cell in study.cells:
        f = resolve_integrand(cell.integrand_spec, cell.d, reference=False)
        keys.add(engine.program_key(cell.sampler, cell.randomize, f, cell.sampler_d))
        v = codegen.estimate_variant(cell.sampler, cell.randomize, f, cell.sampler_d,
                                     engine.lanes_for(cell.sampler_d, engine.DEFAULT_LANES))
        sources.add(v.source())
    return {"cells": len(study.cells), "programs": len(keys), "sources": len(sources),
            "plan_seconds": round(time.perf_counter() - t0, 3)}


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    print(f"{'study':40s} {'cells':>6s} {'programs':>9s} {'sources':>8s}")
    for path in argv:
        c = count(path)
        print(f"{path:40s} {c['cells']:6d} {c['programs']:9d} {c['sources']:8d}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
