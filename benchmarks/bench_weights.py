"""Benchmark: the cost of the importance-weight diagnostics (mcqcl/weights.py).

Each case runs the same estimator with ``diagnostics: true`` (the default: four more
channels, the sub-block maxima and the re-evaluation of the sub-blocks that hold the
largest weights, then the host's k-hat fits) and ``diagnostics: false``, N = 2^m in one
pass (the whole ladder 2^0 .. 2^m gets k-hat), interleaved in one process after a warm-up
(builds excluded); medians of the wall times of ``mcqcl.estimate`` are reported, and the
ratio on / off (the goal: <= 1.2 at N = 2^20). The machines drift; trust the ratio, not
the absolute times.

    python benchmarks/bench_weights.py [--repeats 7] [--m 20] [--trials 16]
"""
from __future__ import annotations

import argparse
import math
import statistics
import time
import warnings

import mcqcl

CASES = {
    # the integrand with a good (wider) and the bad (unit) normal proposal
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


def run(spec, d, estimator, m, trials, on: bool) -> float:
    t0 = time.perf_counter()
    mcqcl.estimate(spec, "sobol", d=d, n=2 ** m, trials=trials, randomize="owen", seed=5,
                   estimator=dict(estimator, diagnostics=on))
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--m", type=int, default=20, help="log2 N")
    ap.add_argument("--trials", type=int, default=16)
    args = ap.parse_args()
    warnings.simplefilter("ignore", mcqcl.WeightWarning)
    print(f"sobol/owen, N = 2^{args.m}, {args.trials} trials, medians of {args.repeats} "
          "interleaved runs (wall time of mcqcl.estimate)")
    print(f"{'case':34s} {'off [s]':>9s} {'on [s]':>9s} {'on/off':>7s}")
    for name, (spec, d, e) in CASES.items():
        for on in (False, True):                       # warm-up: builds, caches
            run(spec, d, e, args.m, args.trials, on)
        times = {False: [], True: []}
        ratios = []
        for _ in range(args.repeats):
            pair = {on: run(spec, d, e, args.m, args.trials, on) for on in (False, True)}
            for on, t in pair.items():
                times[on].append(t)
            ratios.append(pair[True] / pair[False])
        off, on = statistics.median(times[False]), statistics.median(times[True])
        print(f"{name:34s} {off:9.4f} {on:9.4f} {statistics.median(ratios):7.3f}")


if __name__ == "__main__":
    main()
