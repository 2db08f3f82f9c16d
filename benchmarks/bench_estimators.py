"""Benchmark: estimators through mcqcl's fused kernel against scipy + NumPy.

Cell: int cos^2(theta) dw over the hemisphere (2 pi / 3), scrambled Sobol, N = 2^20,
16 trials, with importance sampling by the cosine warp and with two-strategy power-
heuristic MIS (cosine + uniform hemisphere, 4-D points). The baseline is what a user
would write: scipy.stats.qmc.Sobol (scrambled, one engine per trial), the concentric /
uniform hemisphere maps and the MIS weights in NumPy. Contenders run interleaved in one
process; medians are reported (the machines drift). Prints each estimator's ratio against
its NumPy twin.

    python benchmarks/bench_estimators.py [--repeats 5] [--m 20] [--trials 16]
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from scipy.stats import qmc

import mcqcl

F = {"expr": "x[2] * x[2]", "domain": "hemisphere", "exact": 2 * math.pi / 3}
IS = {"type": "is", "warp": "cosine_hemisphere"}
MIS = {"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"],
       "heuristic": "power"}


def cosine(u):
    a, b = 2 * u[:, 0] - 1, 2 * u[:, 1] - 1
    xm = np.abs(a) > np.abs(b)
    r = np.where(xm, a, b)
    ratio = np.where(xm, b, a) / np.where(r == 0, 1.0, r)
    t = np.where(xm, 0.25 * ratio, 0.5 - 0.25 * ratio) * np.pi
    x, y = r * np.cos(t), r * np.sin(t)
    z = np.sqrt(np.maximum(0.0, 1 - x * x - y * y))
    return z, z / np.pi


def uniform(u):
    return u[:, 0], np.full(len(u), 0.5 / np.pi)


def numpy_is(m, trials, seed):
    rng = np.random.default_rng(seed)
    out = np.empty(trials)
    for t in range(trials):
        u = qmc.Sobol(2, scramble=True, rng=rng).random_base2(m)
        z, p = cosine(u)
        with np.errstate(divide="ignore", invalid="ignore"):
            out[t] = np.mean(np.where(p > 0, z * z / p, 0.0))
    return out


def numpy_mis(m, trials, seed):
    rng = np.random.default_rng(seed)
    out = np.empty(trials)
    for t in range(trials):
        u = qmc.Sobol(4, scramble=True, rng=rng).random_base2(m)
        z0, p00 = cosine(u[:, :2])
        z1, p11 = uniform(u[:, 2:])
        p01, p10 = np.full(len(u), 0.5 / np.pi), z1 / np.pi
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = z0 * z0 * p00 / (p00 ** 2 + p01 ** 2)
            t1 = z1 * z1 * p11 / (p11 ** 2 + p10 ** 2)
        out[t] = np.mean(np.nan_to_num(t0) + np.nan_to_num(t1))
    return out


def fused(estimator, m, trials, seed):
    return mcqcl.estimate(F, "sobol", d=2, n=2 ** m, trials=trials, randomize="owen",
                          seed=seed, estimator=estimator).estimate.to_numpy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--m", type=int, default=20, help="log2 N")
    ap.add_argument("--trials", type=int, default=16)
    args = ap.parse_args()
    m, T = args.m, args.trials
    contenders = {
        "numpy is:cosine": lambda s: numpy_is(m, T, s),
        "mcqcl is:cosine": lambda s: fused(IS, m, T, s),
        "numpy mis_power": lambda s: numpy_mis(m, T, s),
        "mcqcl mis_power": lambda s: fused(MIS, m, T, s),
    }
    for f in contenders.values():
        f(0)
    times = {k: [] for k in contenders}
    rmse = {}
    for r in range(args.repeats):
        for name, f in contenders.items():
            t0 = time.perf_counter()
            est = f(r + 1)
            times[name].append(time.perf_counter() - t0)
            rmse[name] = float(np.sqrt(np.mean((est - F["exact"]) ** 2)))
    samples = T * 2 ** m
    print(f"cell: int cos^2 over the hemisphere, N=2^{m}, {T} trials, scrambled Sobol, "
          f"median of {args.repeats}")
    print(f"{'contender':<20} {'median s':>9} {'ns/sample':>10} {'ratio':>7} {'rmse':>10}")
    for name in contenders:
        med = statistics.median(times[name])
        base = statistics.median(times["numpy " + name.split(" ", 1)[1]])
        print(f"{name:<20} {med:9.4f} {med / samples * 1e9:10.2f} {base / med:7.1f} "
              f"{rmse[name]:10.2e}")


if __name__ == "__main__":
    main()
