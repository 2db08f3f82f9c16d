"""Benchmark: the cost of the importance-weight diagnostics (mcqcl/catalog/weights.py), before and
after a change of their design, side by side in one run.

Each case runs the same estimator with ``diagnostics: true`` (the default: four more
channels, the two largest weights of every sub-block, the device's cutoff of the largest
weights, the re-evaluation of the few sub-blocks that hold two weights above it, then
the host's k-hat fit) and
``diagnostics: false``, N = 2^m in one pass, interleaved in one process after a warm-up
(builds excluded). ``on/off`` is the median over repeats of the ratio of the wall times
of ``mcqcl.estimate`` (the goal: <= 1.2 at N = 2^20), ``pass`` the same for the fused
pass alone (the ``seconds`` column: the channels and the sub-block maxima, without the
tails and the fits).

The "before" tree is ``git archive`` of ``--before`` run from a temporary directory
(default: 840e350, where the host read the sub-block maxima back and scanned them with
NumPy; 9d19fe4 is the design before, where the M sub-blocks of the largest maxima were
all evaluated again); "after" is this checkout.
The two run in alternating subprocesses (``--rounds`` each), so a drift of the shared
machine's load hits both alike; trust the ratios, not the absolute times.

    python benchmarks/bench_weights.py [--before 840e350] [--rounds 3] [--repeats 5]
                                       [--m 20] [--trials 16]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CASES = {
    # the issue's integrand with a good (wider) and the bad (unit) normal proposal
    "is normal(std 2), real line": (
        {"expr": "exp(-0.25*x[0]*x[0])", "exact": 2 * math.sqrt(math.pi),
         "domain": "real_line"}, 1, {"type": "is", "warp": "normal", "std": 2.0}),
    "is normal (light tails)": (
        {"expr": "exp(-0.25*x[0]*x[0])", "exact": 2 * math.sqrt(math.pi),
         "domain": "real_line"}, 1, {"type": "is", "warp": "normal"}),
    "is cosine, hemisphere": (
        {"expr": "x[2] * x[2]", "domain": "hemisphere", "exact": 2 * math.pi / 3}, 2,
        {"type": "is", "warp": "cosine_hemisphere"}),
    "mis power, hemisphere": (
        {"expr": "x[2] * x[2]", "domain": "hemisphere", "exact": 2 * math.pi / 3}, 2,
        {"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"],
         "heuristic": "power"}),
}


def worker(m: int, trials: int, repeats: int) -> dict:
    """In this process (whatever mcqcl is on the path): per case the lists of on/off
    ratios of the wall time and of the pass, and the medians of the wall times."""
    import mcqcl
    warnings.simplefilter("ignore", mcqcl.WeightWarning)

    def run(spec, d, estimator, on: bool) -> tuple[float, float]:
        t0 = time.perf_counter()
        df = mcqcl.estimate(spec, "sobol", d=d, n=2 ** m, trials=trials, randomize="owen",
                            seed=5, estimator=dict(estimator, diagnostics=on))
        return time.perf_counter() - t0, float(df.seconds.sum())

    out = {}
    for name, (spec, d, e) in CASES.items():
        for on in (False, True):                       # warm-up: builds, caches
            run(spec, d, e, on)
        wall, pas, times = [], [], {False: [], True: []}
        for _ in range(repeats):
            pair = {on: run(spec, d, e, on) for on in (False, True)}
            wall.append(pair[True][0] / pair[False][0])
            pas.append(pair[True][1] / pair[False][1])
            for on in pair:
                times[on].append(pair[on][0])
        out[name] = {"wall": wall, "pass": pas, "off": statistics.median(times[False]),
                     "on": statistics.median(times[True])}
    return out


def tree_of(rev: str, into: Path) -> Path:
    """``git archive`` of the package and kernels at ``rev`` under ``into``."""
    tar = into / "tree.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(tar), rev, "mcqcl",
                    "kernels"], check=True)
    with tarfile.open(tar) as tf:
        tf.extractall(into / "tree", filter="data")
    return into / "tree"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="840e350",
                    help="git revision of the design to compare with (default 840e350)")
    ap.add_argument("--rounds", type=int, default=3, help="subprocesses per tree")
    ap.add_argument("--repeats", type=int, default=5, help="on/off pairs per subprocess")
    ap.add_argument("--m", type=int, default=20, help="log2 N")
    ap.add_argument("--trials", type=int, default=16)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(args.m, args.trials, args.repeats)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"before": tree_of(args.before, Path(tmp)), "after": ROOT}
        got: dict[str, dict[str, dict]] = {k: {} for k in trees}
        for _ in range(args.rounds):
            for label, tree in trees.items():
                env = dict(os.environ, PYTHONPATH=str(tree))
                res = subprocess.run(
                    [sys.executable, str(Path(__file__).resolve()), "--worker", "--m",
                     str(args.m), "--trials", str(args.trials), "--repeats",
                     str(args.repeats)], env=env, cwd=tmp, check=True,
                    capture_output=True, text=True)
                for name, r in json.loads(res.stdout.splitlines()[-1]).items():
                    acc = got[label].setdefault(name, {"wall": [], "pass": [], "off": [],
                                                       "on": []})
                    acc["wall"] += r["wall"]
                    acc["pass"] += r["pass"]
                    acc["off"].append(r["off"])
                    acc["on"].append(r["on"])
    med = statistics.median
    print(f"sobol/owen, N = 2^{args.m}, {args.trials} trials; before = {args.before}, "
          f"after = this checkout; medians of {args.rounds} x {args.repeats} interleaved "
          "on/off pairs (wall time of mcqcl.estimate; pass: the seconds column)")
    print(f"{'case':30s} {'off [s]':>8s} | {'before on/off':>13s} {'pass':>6s} | "
          f"{'after on/off':>12s} {'pass':>6s}")
    for name in CASES:
        b, a = got["before"][name], got["after"][name]
        print(f"{name:30s} {med(a['off']):8.4f} | {med(b['wall']):13.3f} "
              f"{med(b['pass']):6.3f} | {med(a['wall']):12.3f} {med(a['pass']):6.3f}")


if __name__ == "__main__":
    main()
