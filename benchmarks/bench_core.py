"""Benchmark: one study cell through mcqcl's fused kernel against scipy + NumPy.

Cell: Genz Gaussian, d = 8, a_j = 5, u_j = 0.5, Sobol with a per-trial randomization,
N = 2^20, 32 trials. The baseline is what a user would write: scipy.stats.qmc.Sobol
(scrambled, one engine per trial), evaluate the integrand with NumPy, take the mean.
Contenders run interleaved in one process; medians are reported (the machines drift).

    python benchmarks/bench_core.py [--repeats 5] [--m 20] [--trials 32]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.stats import qmc

import mcqcl
from mcqcl import genz

D, A, U = 8, 5.0, 0.5
SPEC = {"name": "genz_gaussian", "a": A, "u": U}


def scipy_pipeline(m: int, trials: int, seed: int) -> np.ndarray:
    a, u = genz.broadcast_params("genz_gaussian", D, A, U)
    rng = np.random.default_rng(seed)
    out = np.empty(trials)
    for t in range(trials):
        x = qmc.Sobol(D, scramble=True, rng=rng).random_base2(m)
        out[t] = np.mean(np.exp(-np.sum((a * (x - u)) ** 2, axis=1)))
    return out


def mcqcl_cell(m: int, trials: int, seed: int, randomize: str) -> np.ndarray:
    df = mcqcl.estimate(SPEC, "sobol", d=D, n=2**m, trials=trials, randomize=randomize,
                        seed=seed)
    return df.estimate.to_numpy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--m", type=int, default=20, help="log2 N")
    ap.add_argument("--trials", type=int, default=32)
    args = ap.parse_args()
    m, trials = args.m, args.trials
    exact = genz.exact("genz_gaussian", *genz.broadcast_params("genz_gaussian", D, A, U))
    contenders = {
        "scipy+numpy (scrambled Sobol)": lambda s: scipy_pipeline(m, trials, s),
        "mcqcl sobol/shift": lambda s: mcqcl_cell(m, trials, s, "shift"),
        "mcqcl sobol/owen": lambda s: mcqcl_cell(m, trials, s, "owen"),
    }
    for f in contenders.values():  # warm-up: builds, caches, first-touch
        f(0)
    times = {k: [] for k in contenders}
    rmse = {}
    for r in range(args.repeats):
        for name, f in contenders.items():
            t0 = time.perf_counter()
            est = f(r + 1)
            times[name].append(time.perf_counter() - t0)
            rmse[name] = float(np.sqrt(np.mean((est - exact) ** 2)))
    base = statistics.median(times["scipy+numpy (scrambled Sobol)"])
    samples = trials * 2**m
    dev = mcqcl.device.get_device()
    print(f"device: {dev.name}")
    print(f"cell: genz_gaussian d={D} a={A} u={U}, N=2^{m}, {trials} trials, "
          f"median of {args.repeats}")
    print(f"{'contender':<32}{'median s':>10}{'ns/sample':>11}{'ratio':>9}{'rmse':>11}")
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:<32}{med:>10.4f}{med / samples * 1e9:>11.2f}{base / med:>9.1f}"
              f"{rmse[name]:>11.2e}")


if __name__ == "__main__":
    main()
