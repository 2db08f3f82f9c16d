"""Is the reported cost what a user pays? Two ratios for three cells (issue 16).

1. cold / warm: the reported ``seconds`` (the sum over the ladder's N, and at N_max) of
   one cell run in a fresh process on an empty PoCL cache, over the same on the cache the
   first run filled. Goal ~1x: builds are not part of ``seconds``.
2. reported / stand-alone at N = 2^6: the ``seconds`` a 2^4..2^16 ladder reports at
   N = 64, over the median seconds of stand-alone runs of N = 64 alone (in a warm
   process). Goal ~1x: small N are not free.

    python benchmarks/bench_timing.py [--baseline /path/to/other/checkout] [--repeats 3]

``--baseline`` runs the same measurements with another checkout's mcqcl (e.g. main
before this change) for a before/after table. Every run is a subprocess with its own
POCL_CACHE_DIR; the machine's load drifts, so compare ratios, not absolute times.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CELLS = [
    ("sobol/owen genz_gaussian d=8",
     dict(integrand={"name": "genz_gaussian", "a": 5.0, "u": 0.5}, sampler="sobol",
          randomize="owen", d=8)),
    ("halton/permute_digits genz_product_peak d=8",
     dict(integrand={"name": "genz_product_peak", "a": 5.0, "u": 0.5}, sampler="halton",
          randomize="permute_digits", d=8)),
    ("random wave (expr) d=2",
     dict(integrand={"name": "wave", "expr": "1.0 + cos(2*M_PI*x[0]) * x[1]", "exact": 1.0},
          sampler="random", randomize="none", d=2)),
]
LADDER = [2 ** k for k in range(4, 17)]
TRIALS = 32

_CHILD = r"""
import json, sys, time, numpy as np, mcqcl
cell = json.loads(sys.argv[1]); mode = sys.argv[2]
kw = dict(d=cell["d"], trials=%d, randomize=cell["randomize"], seed=1)
if mode == "ladder":
    t = time.perf_counter()
    df = mcqcl.estimate(cell["integrand"], cell["sampler"], n=%r, **kw)
    wall = time.perf_counter() - t
    g = df.groupby("n")["seconds"].first()
    print(json.dumps({"sum": float(g.sum()), "nmax": float(g.iloc[-1]),
                      "n64": float(g.loc[64]), "wall": wall}))
else:
    mcqcl.estimate(cell["integrand"], cell["sampler"], n=[64], **kw)   # warm
    s = [float(mcqcl.estimate(cell["integrand"], cell["sampler"], n=[64], **kw)
               ["seconds"].iloc[0]) for _ in range(7)]
    print(json.dumps({"alone64": float(np.median(s))}))
""" % (TRIALS, LADDER)


def _child(code: Path, cell: dict, mode: str, cache: str) -> dict:
    env = dict(os.environ, POCL_CACHE_DIR=cache, PYTHONPATH=str(code))
    out = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(cell), mode], env=env,
                         capture_output=True, text=True, timeout=900, cwd=str(code))
    if out.returncode:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(code: Path, repeats: int) -> list[dict]:
    rows = []
    for label, cell in CELLS:
        cold_sum, cold_max, rep64, alone = [], [], [], []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as cache:
                cold = _child(code, cell, "ladder", cache)
                warm = _child(code, cell, "ladder", cache)
                solo = _child(code, cell, "alone", cache)
            cold_sum.append(cold["sum"] / warm["sum"])
            cold_max.append(cold["nmax"] / warm["nmax"])
            rep64.append(warm["n64"])
            alone.append(solo["alone64"])
        med = lambda v: sorted(v)[len(v) // 2]  # noqa: E731
        rows.append(dict(cell=label, cold_warm_sum=med(cold_sum), cold_warm_nmax=med(cold_max),
                         reported64=med(rep64), alone64=med(alone),
                         ratio64=med([r / a for r, a in zip(rep64, alone)])))
    return rows


def show(title: str, rows: list[dict]) -> None:
    print(f"\n{title}")
    print(f"{'cell':<44} {'cold/warm (sum)':>15} {'cold/warm (Nmax)':>16} "
          f"{'reported@64':>12} {'alone@64':>10} {'ratio@64':>9}")
    for r in rows:
        print(f"{r['cell']:<44} {r['cold_warm_sum']:>14.2f}x {r['cold_warm_nmax']:>15.2f}x "
              f"{r['reported64'] * 1e6:>10.2f}us {r['alone64'] * 1e6:>8.2f}us "
              f"{r['ratio64']:>8.3f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, help="another checkout to measure the same way")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"{len(CELLS)} cells, ladder 2^4..2^16, {TRIALS} trials; medians of "
          f"{args.repeats} (cold, warm, stand-alone) rounds; seconds per trial")
    if args.baseline:
        show(f"baseline: {args.baseline}", measure(args.baseline, args.repeats))
    show(f"this tree: {ROOT}", measure(ROOT, args.repeats))


if __name__ == "__main__":
    main()
