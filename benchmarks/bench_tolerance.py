"""Benchmark: integrate to a tolerance, QMCPy's stopping criteria against mcqcl's.

QMCPy is an optional benchmark dependency, not one of mcqcl's:

    pip install qmcpy          # 2.4 was measured
    python benchmarks/bench_tolerance.py [--seeds 5] [--tols 1e-3 3e-4] [--qmc-tols 1e-4 1e-6]

Pairs, with the same parameters (alpha 0.01; QMCPy's defaults):

* CubMCCLT (IIDStdUniform)                 vs  mcqcl clt, sampler random
  (n_init 1024, inflate 1.2);
* CubMCG (IIDStdUniform)                   vs  mcqcl mc_guaranteed, sampler random
  (n_init 1024, inflate 1.2, kurtosis bound from n_init);
* CubQMCRepStudentT (DigitalNetB2 'LMS DS', 16 replications, n_init 256)
                                           vs  mcqcl rqmc_t, sampler sobol randomize lms;
* CubQMCRepStudentT (Lattice 'SHIFT', 16 replications, n_init 256)
                                           vs  mcqcl rqmc_t, sampler lattice randomize shift;
* CubQMCLatticeG (Lattice 'SHIFT', ptransform BAKER, n_init 1024)
                                           vs  mcqcl fourier_cone, lattice shift_baker;
* CubQMCNetG (DigitalNetB2 'LMS DS', n_init 1024)
                                           vs  mcqcl walsh_cone, sobol lms.

For the two cone criteria a third column runs QMCPy's criterion on mcqcl's own values
(the integrand hands QMCPy mcqcl's values in QMCPy's order, ignoring the points): it
must stop at mcqcl's n exactly, since the rule is the same and only the point sets
(generating vector, direction numbers, randomization) differ between the first two.

Integrands: Genz Gaussian and continuous (kink), a = 1, u = 0.5, d = 2 and 8, QMCPy's
g from mcqcl.catalog.genz.evaluate (the NumPy oracle of mcqcl's kernels). Each pair runs
``--seeds`` independent seeds, interleaved in one process after one warm-up call each
(kernel builds and imports out of the timings); the table shows median n, median
seconds and how many runs met the tolerance (|error| <= tol against the exact value).
n is random for both (it follows the pilot's or the replicates' sample deviation), so
agreement means the same distribution of n, not the same number.
"""
from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np

import mcqcl
from mcqcl.catalog import genz
from mcqcl.catalog.integrands import resolve_integrand

try:
    import qmcpy as qp
except ImportError:  # pragma: no cover - an optional dependency
    raise SystemExit("bench_tolerance needs QMCPy: pip install qmcpy") from None


def qmcpy_run(kind: str, name: str, d: int, tol: float, seed: int):
    a, u = genz.broadcast_params(name, d, 1.0, 0.5)
    if kind in ("clt", "mc_guaranteed"):
        dd = qp.IIDStdUniform(d, seed=seed)
    elif kind == "rqmc_t/sobol":
        dd = qp.DigitalNetB2(d, replications=16, seed=seed, randomize="LMS DS")
    elif kind == "rqmc_t/lattice":
        dd = qp.Lattice(d, replications=16, seed=seed, randomize="SHIFT")
    elif kind == "fourier_cone":
        dd = qp.Lattice(d, seed=seed, randomize="SHIFT")
    else:
        dd = qp.DigitalNetB2(d, seed=seed, randomize="LMS DS")
    def g(x):   # QMCPy passes (n, d) or, replicated, (replications, n, d)
        return genz.evaluate(name, x.reshape(-1, d), a, u).reshape(x.shape[:-1])

    f = qp.CustomFun(qp.Uniform(dd), g)
    if kind == "clt":
        sc = qp.CubMCCLT(f, abs_tol=tol, n_init=1024, inflate=1.2, alpha=0.01)
    elif kind == "mc_guaranteed":
        sc = qp.CubMCG(f, abs_tol=tol, n_init=1024, inflate=1.2, alpha=0.01)
    elif kind == "fourier_cone":
        sc = qp.CubQMCLatticeG(f, abs_tol=tol, n_init=1024, n_limit=N_LIMIT)
    elif kind == "walsh_cone":
        sc = qp.CubQMCNetG(f, abs_tol=tol, n_init=1024, n_limit=N_LIMIT)
    else:
        sc = qp.CubQMCRepStudentT(f, abs_tol=tol, n_init=256, alpha=0.01)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol, data = sc.integrate()
    return float(np.asarray(sol)), int(np.asarray(data.n_total)), time.perf_counter() - t0


N_LIMIT = 1 << 20    # the cone criteria's budget on both sides (QMCPy's lattice stops there)
MCQCL = {
    "clt": ("clt", "random", "none"),
    "mc_guaranteed": ("mc_guaranteed", "random", "none"),
    "rqmc_t/sobol": ("rqmc_t", "sobol", "lms"),
    "rqmc_t/lattice": ("rqmc_t", "lattice", "shift"),
    "fourier_cone": ("fourier_cone", "lattice", "shift_baker"),
    "walsh_cone": ("walsh_cone", "sobol", "lms")}


def mcqcl_run(kind: str, name: str, d: int, tol: float, seed: int, dev):
    spec = {"name": name, "a": 1.0, "u": 0.5}
    crit, sampler, randomize = MCQCL[kind]
    extra = {"n_max": N_LIMIT} if kind.endswith("_cone") else {}
    r = mcqcl.integrate(spec, sampler, d=d, abs_tol=tol, criterion=crit,
                        randomize=randomize, seed=seed, device=dev, **extra)
    return r.estimate, r.n, r.seconds


def qmcpy_on_mcqcl_values(kind: str, name: str, d: int, tol: float, seed: int, dev) -> int:
    """QMCPy's cone criterion fed mcqcl's values (its points ignored): its n."""
    from mcqcl import cone

    crit, sampler, randomize = MCQCL[kind]
    f = resolve_integrand({"name": name, "a": 1.0, "u": 0.5}, d)
    vals = cone.ValueStream(dev, sampler, randomize, f, d, seed, 0).extend(N_LIMIT)
    y = vals if kind == "fourier_cone" else cone.gray_to_natural(vals)
    at = [0]

    def g(x):
        a = at[0]
        at[0] += x.shape[0]
        return y[a:at[0]].copy()

    if kind == "fourier_cone":
        fq = qp.CustomFun(qp.Uniform(qp.Lattice(d, seed=1)), g)
        sc = qp.CubQMCLatticeG(fq, abs_tol=tol, n_init=1024, n_limit=N_LIMIT,
                               ptransform="none")
    else:
        fq = qp.CustomFun(qp.Uniform(qp.DigitalNetB2(d, seed=1)), g)
        sc = qp.CubQMCNetG(fq, abs_tol=tol, n_init=1024, n_limit=N_LIMIT)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, data = sc.integrate()
    return int(np.asarray(data.n_total))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--tols", type=float, nargs="+", default=[1e-3, 3e-4],
                   help="absolute tolerances of the iid MC pairs")
    p.add_argument("--qmc-tols", type=float, nargs="+", default=[1e-4, 1e-6],
                   help="absolute tolerances of the replicated RQMC pairs")
    p.add_argument("--dims", type=int, nargs="+", default=[2, 8])
    p.add_argument("--kinds", nargs="+", default=list(MCQCL), choices=list(MCQCL),
                   help="the criteria pairs to run")
    args = p.parse_args()
    from mcqcl.device import get_device

    dev = get_device()
    kinds = [k for k in MCQCL if k in args.kinds]
    print(f"mcqcl {mcqcl.__version__} on {dev.describe()}; QMCPy {qp.__version__}")
    print(f"{'criterion':15s} {'integrand':18s} {'d':>2s} {'tol':>7s} | "
          f"{'QMCPy n':>10s} {'s':>8s} {'met':>4s} | {'mcqcl n':>10s} {'s':>8s} {'met':>4s}"
          f" | {'speedup':>7s} | {'QMCPy on mcqcl values: n':>24s}")
    for name in ("genz_gaussian", "genz_continuous"):
        for d in args.dims:
            exact = resolve_integrand({"name": name, "a": 1.0, "u": 0.5}, d).exact
            for kind in kinds:
                # warm-up: kernel builds, imports, caches
                mcqcl_run(kind, name, d, 1e-2, 10 ** 6, dev)
                qmcpy_run(kind, name, d, 1e-2, 10 ** 6)
                qmc = kind.startswith("rqmc") or kind.endswith("_cone")
                for tol in (args.qmc_tols if qmc else args.tols):
                    q, m, same = [], [], []
                    for s in range(args.seeds):
                        q.append(qmcpy_run(kind, name, d, tol, 1 + s))
                        m.append(mcqcl_run(kind, name, d, tol, 1 + s, dev))
                        if kind.endswith("_cone"):
                            same.append(qmcpy_on_mcqcl_values(kind, name, d, tol, 1 + s,
                                                              dev) == m[-1][1])
                    row = []
                    for res in (q, m):
                        row += [statistics.median(r[1] for r in res),
                                statistics.median(r[2] for r in res),
                                sum(abs(r[0] - exact) <= tol for r in res)]
                    print(f"{kind:15s} {name:18s} {d:2d} {tol:7.0e} | {row[0]:10.0f} "
                          f"{row[1]:8.4f} {row[2]:2d}/{args.seeds} | {row[3]:10.0f} "
                          f"{row[4]:8.4f} {row[5]:2d}/{args.seeds} | "
                          f"{row[1] / row[4]:6.1f}x | "
                          + (f"{'same n in ' + str(sum(same)) + '/' + str(len(same)):>24s}"
                             if same else f"{'':>24s}"), flush=True)


if __name__ == "__main__":
    main()
