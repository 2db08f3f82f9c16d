"""The lecture's studies that are not a grid of cells: a study file with a top-level
``kind`` (``bias_variance``: :mod:`mcqcl.consistency`; ``koksma_hlawka``:
:mod:`mcqcl.koksma_hlawka`) is run here instead of by :mod:`mcqcl.execute.runner`.

The output directory follows the runner's rules (:func:`mcqcl.results.store.choose_target`: an
existing results directory is never replaced without ``force``) and holds what
``mcqcl check`` reads: run.json (status ``complete``, the resolved study with its
``expect``), a slopes.csv whose key columns the expectations select on, and checks.csv
(one row per expectation and matched row, evaluated once here), beside the kind's own
table and plots. docs/lecture.md describes the files."""
from __future__ import annotations

import datetime as _dt
import json
import platform
import sys
import time
from pathlib import Path

from .. import __version__
from ..results import store
from ..analysis.check import CHECKS_FILE
from ..errors import McqclTypeError, StudyError, short
from ..study.kinds import field_error

KINDS = ("bias_variance", "koksma_hlawka")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def read(path) -> tuple[dict, str]:
    """The mapping and text of a study file (bounded, safe YAML: :mod:`mcqcl.safeyaml`)."""
    from ..safeyaml import load_yaml, read_study_text

    text = read_study_text(path)
    try:
        return load_yaml(text), text
    except StudyError as exc:
        raise StudyError(f"{path}: {exc}") from None


def kind_of(data) -> str | None:
    """The study's ``kind`` (one of :data:`KINDS`), or None for a plain study of cells;
    StudyError for an unknown kind."""
    if not isinstance(data, dict) or "kind" not in data:
        return None
    kind = data["kind"]
    if kind not in KINDS:
        raise field_error("kind", f"{short(kind)} is not a study kind; choose one of "
                   f"{', '.join(KINDS)} (or leave 'kind' out for a study of cells)")
    return kind


def file_kind(path) -> str | None:
    """:func:`kind_of` the study file ``path``."""
    try:
        data, _ = read(path)
    except StudyError:
        return None     # the plain loader says what is wrong with it
    try:
        return kind_of(data)
    except StudyError as exc:
        raise StudyError(f"{Path(path).name}: {exc}") from None


# ---- the run -----------------------------------------------------------------------------
def run(study, out=None, *, device=None, force: bool = False, quiet: bool = False,
        make_plots: bool = True) -> Path:
    """Run a study with a ``kind`` (a path or a parsed mapping); returns the output
    directory (default ``results/<name>/``)."""
    from ..study.config import check_name

    text = None
    if isinstance(study, (str, Path)):
        data, text = read(study)
    elif isinstance(study, dict):
        data = study
    else:
        raise McqclTypeError(f"study: expected a path or a mapping, got "
                             f"{type(study).__name__}")
    kind = kind_of(data)
    if kind is None:
        raise field_error("kind", f"missing; one of {', '.join(KINDS)}")
    if "name" not in data:
        raise field_error("name", "missing; study name; results go to results/<name>/")
    check_name(data["name"])
    if kind == "bias_variance":
        from .consistency_study import execute, parse
    else:
        from .koksma_hlawka_study import execute, parse
    spec = parse(data)          # validates everything before anything is written
    resolved = json.loads(json.dumps(data, default=str))
    out = Path("results") / data["name"] if out is None else Path(out)
    target = store.choose_target(out, store.study_hash(resolved), force=force)
    from ..device import get_device

    dev = get_device(device)
    work = target.work
    work.mkdir(parents=True, exist_ok=True)
    info = {"mcqcl_version": __version__, "kind": kind, "device": dev.describe(),
            "python": sys.version.split()[0], "platform": platform.platform(),
            "seed": spec.get("seed", 0), "start": _now(), "end": None,
            "status": "running", "study": resolved,
            "study_sha256": store.study_hash(resolved)}
    t0 = time.perf_counter()
    try:
        store.atomic_write_text(work / "run.json", json.dumps(info, indent=2, default=str))
        if text is not None:
            store.atomic_write_text(work / "study.yaml", text)
        slopes, checks = execute(spec, dev, work, make_plots=make_plots, quiet=quiet)
        store.atomic_csv(work / "slopes.csv", slopes)
        if spec["expect"]:
            store.atomic_csv(work / CHECKS_FILE, checks)
        info.update(end=_now(), status="complete",
                    seconds=round(time.perf_counter() - t0, 3))
        store.atomic_write_text(work / "run.json", json.dumps(info, indent=2, default=str))
        from ..report.html import write_reports

        write_reports(work)
    except BaseException as exc:
        info.update(end=_now(), status="interrupted" if isinstance(exc, KeyboardInterrupt)
                    else "failed", error=short(str(exc) or type(exc).__name__, 2000))
        try:
            store.atomic_write_text(work / "run.json",
                                    json.dumps(info, indent=2, default=str))
        except OSError:  # pragma: no cover
            pass
        target.abandon()
        raise
    target.finish()
    return target.out
