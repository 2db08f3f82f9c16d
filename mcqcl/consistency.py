"""Biased but consistent estimators on the device, and their error split into bias^2 and
variance per N (``bias_variance.csv``): the lecture's contrast between unbiased Monte
Carlo and progressive photon mapping.

Two estimators, each compiled into the fused kernel as a generated integrand (OpenCL
text in :attr:`mcqcl.catalog.registry.Integrand.code`; the engine sums its channels like any
other, bit-identical whatever the lanes or launches):

``snis``
    Self-normalized importance sampling of E_pi[g] = int g pi / int pi for an
    unnormalized target pi on [0, 1]^d, with the sampler's points as the (uniform)
    proposal: two channels, sum g(x) pi(x) and sum pi(x), and the estimate is their ratio.
    The ratio of two unbiased means is biased; by the delta method (Owen, *Monte Carlo
    theory, methods and examples*, 2013, Sec. 9.2 and 2.7)

        E[R_N] - mu = -E_q[w^2 (g - mu)] / (Z^2 N) + O(N^-2),
        Var[R_N]    =  E_q[w^2 (g - mu)^2] / (Z^2 N) + O(N^-2),

    w = pi / q, Z = E_q[w]: bias^2 ~ N^-2, variance ~ N^-1, so the bias is invisible in
    the MSE at every N, which is what makes it consistent and harmless.

``density``
    The density estimate at a point x0 from N standard normal samples in R^d (the
    sampler's uniforms through the inverse normal CDF, ``mcq_sample_normal`` of
    warps.h) with a ball of radius r_N = r_0 N^-alpha: the count in the ball over
    N V_d r_N^d, one pass per N (the radius is a kernel argument). This is photon
    mapping's estimate of a density (radiance) from photons. For i.i.d. samples the
    count is binomial(N, P) with P = P(|X - x0| < r) (a noncentral chi-square CDF), so

        E = P / (V_d r^d),  Var = P (1 - P) / (N V_d^2 r^(2d))     (exactly),
        bias = r^2 Laplacian(p)(x0) / (2 (d + 2)) + O(r^4),  Var ~ p(x0) / (N V_d r^d):

    bias^2 ~ N^-4 alpha, variance ~ N^-(1 - d alpha), and the MSE falls fastest,
    as N^-4/(d+4), at alpha = 1/(d + 4) (Hachisuka, Ogaki and Jensen, *Progressive
    photon mapping*, 2008; the kernel-density rate of Silverman 1986). Consistency
    needs r_N -> 0 (alpha > 0) and N r_N^d -> infinity (alpha < 1/d).

The study file (``kind: bias_variance``, :func:`parse`) and the tables
(:func:`decompose`, :func:`fit_components`) are documented in docs/lecture.md; the run
itself (run.json, checks.csv) is :mod:`mcqcl.execute.lecture`'s.
"""
from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .catalog import expr as expr_lang
from .errors import StudyError
from .catalog.registry import Integrand

__all__ = ["ESTIMATOR_TYPES", "ConsistentEstimator", "parse_estimator", "snis_theory",
           "density_theory", "run_estimator", "reference_estimates", "decompose",
           "fit_components", "COMPONENTS", "theory_slopes", "write_plots"]

ESTIMATOR_TYPES = ("snis", "density")
COMPONENTS = ("bias2", "variance", "mse")
MAX_THEORY_D = 3
"""Largest d of an snis target: its exact mean and bias constants come from a tensor
Gauss-Legendre rule on the host."""
THEORY_NODES = {1: 400, 2: 120, 3: 40}


def ball_volume(d: int) -> float:
    """Volume of the unit ball in R^d."""
    return math.pi ** (d / 2) / math.gamma(d / 2 + 1)


@dataclass
class ConsistentEstimator:
    """One estimator of a bias_variance study (validated)."""

    name: str
    type: str
    d: int
    target: str | None = None        # snis: unnormalized density on [0, 1]^d
    g: str | None = None             # snis: the function whose pi-mean is estimated
    point: tuple = ()                # density: x0
    radius: float = float("nan")     # density: r_0
    alpha: float = float("nan")      # density: the radius exponent
    fit: dict = field(default_factory=dict)
    exact: float = float("nan")      # the true value (computed, see snis_theory)
    constants: dict = field(default_factory=dict)

    def label(self) -> str:
        return self.name


def _err(path: str, msg: str) -> StudyError:
    return StudyError(f"{path}: {msg}")


def _number(v, path: str, *, low=None, low_open=True) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
        raise _err(path, f"expected a finite number, got {v!r}")
    if low is not None and (v <= low if low_open else v < low):
        raise _err(path, f"expected a number {'>' if low_open else '>='} {low}, got {v!r}")
    return float(v)


SNIS_KEYS = ("name", "type", "d", "target", "g", "fit")
DENSITY_KEYS = ("name", "type", "d", "point", "radius", "radius_exponent", "fit")


def parse_estimator(raw, path: str) -> list[ConsistentEstimator]:
    """Validate one ``estimators[i]`` entry; a ``radius_exponent`` list gives one
    density estimator per exponent (named ``<name>_a<alpha>``)."""
    if not isinstance(raw, dict):
        raise _err(path, f"expected a mapping with 'type' ({' or '.join(ESTIMATOR_TYPES)})")
    kind = raw.get("type")
    if kind not in ESTIMATOR_TYPES:
        raise _err(f"{path}.type", f"{kind!r} is not a consistent estimator here; choose "
                   f"one of {', '.join(ESTIMATOR_TYPES)}")
    allowed = SNIS_KEYS if kind == "snis" else DENSITY_KEYS
    unknown = [k for k in raw if k not in allowed]
    if unknown:
        raise _err(f"{path}.{unknown[0]}", f"unknown key for type {kind}; the keys are "
                   f"{', '.join(allowed)}")
    d = raw.get("d", 1)
    top = MAX_THEORY_D if kind == "snis" else 8
    if isinstance(d, bool) or not isinstance(d, int) or not 1 <= d <= top:
        raise _err(f"{path}.d", f"expected an integer in 1 .. {top}, got {d!r}")
    name = raw.get("name", kind)
    if not isinstance(name, str) or not name or not all(
            c.isalnum() or c in "_-." for c in name):
        raise _err(f"{path}.name", f"expected a name of letters, digits, '_', '-' or '.', "
                   f"got {name!r}")
    fit = raw.get("fit") or {}
    if not isinstance(fit, dict) or set(fit) - {"n_min", "n_max"}:
        raise _err(f"{path}.fit", f"expected {{n_min, n_max}}, got {fit!r}")
    for k, v in fit.items():
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise _err(f"{path}.fit.{k}", f"expected an integer >= 1, got {v!r}")
    if kind == "snis":
        for key in ("target", "g"):
            if key not in raw:
                raise _err(f"{path}.{key}", "missing; " + (
                    "the unnormalized target density, an expression in x[0] .. x[d-1]"
                    if key == "target" else "the function whose mean under the target "
                    "is estimated, an expression in x[0] .. x[d-1]"))
            expr_lang.compile_expr(raw[key], f"{path}.{key}", expr_lang.point_scope(d))
        est = ConsistentEstimator(name, kind, d, target=raw["target"], g=raw["g"], fit=fit)
        snis_theory(est, path)
        return [est]
    point = raw.get("point", [0.0] * d)
    if _is_number(point):
        point = [point] * d
    if not isinstance(point, list) or len(point) != d:
        raise _err(f"{path}.point", f"expected a list of {d} numbers (x0), got {point!r}")
    point = tuple(_number(p, f"{path}.point[{j}]") for j, p in enumerate(point))
    if "radius" not in raw:
        raise _err(f"{path}.radius", "missing; the initial radius r_0 > 0 of r_N = r_0 "
                   "N^-alpha")
    r0 = _number(raw["radius"], f"{path}.radius", low=0.0)
    if "radius_exponent" not in raw:
        raise _err(f"{path}.radius_exponent", f"missing; alpha in (0, 1/d) = (0, "
                   f"{1 / d:.4g}) for d = {d}")
    alphas = raw["radius_exponent"]
    many = isinstance(alphas, list)
    if not many:
        alphas = [alphas]
    if not alphas:
        raise _err(f"{path}.radius_exponent", "expected a number or a non-empty list")
    out = []
    for k, a in enumerate(alphas):
        where = f"{path}.radius_exponent" + (f"[{k}]" if many else "")
        if isinstance(a, bool) or not isinstance(a, numbers.Real) or not (
                0.0 < a < 1.0 / d):
            raise _err(where, f"{a!r} is outside (0, 1/d) = (0, {1 / d:.4g}) for d = {d}: "
                       "the radius r_N = r_0 N^-alpha must shrink (alpha > 0, else the "
                       "bias stays) while the expected count in the ball N r_N^d grows "
                       "(alpha < 1/d, else the variance stays); the MSE is smallest "
                       f"near alpha = 1/(d + 4) = {1 / (d + 4):.4g}")
        label = f"{name}_a{float(a):g}" if many else name
        est = ConsistentEstimator(label, kind, d, point=point, radius=r0, alpha=float(a),
                                  fit=fit)
        est.exact = float(np.exp(-0.5 * sum(p * p for p in point))
                          / (2 * math.pi) ** (d / 2))
        out.append(est)
    return out


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


# ---- theory (host) -----------------------------------------------------------------------
def _gauss_grid(d: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    t, w = np.polynomial.legendre.leggauss(m)
    t, w = (t + 1) / 2, w / 2
    grids = np.meshgrid(*([t] * d), indexing="ij")
    weights = np.prod(np.meshgrid(*([w] * d), indexing="ij"), axis=0)
    return np.stack([g.ravel() for g in grids]), weights.ravel()


def snis_theory(est: ConsistentEstimator, path: str = "estimator") -> dict:
    """mu = int g pi / int pi and the delta-method constants of the bias and variance of
    SNIS with the uniform proposal (module docstring), from a tensor Gauss-Legendre rule
    (400, 120 or 40 nodes per axis for d = 1, 2, 3); sets ``est.exact`` and
    ``est.constants`` (``Z, mu, bias_n`` = N x bias, ``variance_n`` = N x variance).
    StudyError naming ``path.target`` where the target is negative, not finite or zero
    at the nodes."""
    x, w = _gauss_grid(est.d, THEORY_NODES[est.d])
    scope = expr_lang.point_scope(est.d)
    pi = np.broadcast_to(expr_lang.evaluate(est.target, f"{path}.target", scope, {"x": x}),
                         w.shape)
    g = np.broadcast_to(expr_lang.evaluate(est.g, f"{path}.g", scope, {"x": x}), w.shape)
    if not np.all(np.isfinite(pi)) or np.any(pi < 0):
        bad = np.flatnonzero(~np.isfinite(pi) | (pi < 0))[0]
        raise _err(f"{path}.target", f"a density must be finite and >= 0 wherever it is "
                   f"evaluated; it is {pi[bad]!r} at x = {np.round(x[:, bad], 6).tolist()}")
    if not np.all(np.isfinite(g)):
        bad = np.flatnonzero(~np.isfinite(g))[0]
        raise _err(f"{path}.g", f"must be finite on [0, 1]^d; it is {g[bad]!r} at "
                   f"x = {np.round(x[:, bad], 6).tolist()}")
    Z = float(np.sum(w * pi))
    if not Z > 0:
        raise _err(f"{path}.target", "integrates to 0 on [0, 1]^d; a density needs mass")
    mu = float(np.sum(w * pi * g) / Z)
    est.exact = mu
    est.constants = {"Z": Z, "mu": mu,
                     "bias_n": float(-np.sum(w * pi * pi * (g - mu)) / Z ** 2),
                     "variance_n": float(np.sum(w * pi * pi * (g - mu) ** 2) / Z ** 2)}
    return est.constants


def density_theory(est: ConsistentEstimator, ns) -> pd.DataFrame:
    """Exact mean, bias and variance of the ball estimate for i.i.d. standard normal
    samples at each N (the count is binomial; P from the noncentral chi-square CDF), and
    the leading-order bias r^2 Laplacian(p) / (2 (d + 2))."""
    from scipy import stats

    d = est.d
    nc = float(sum(p * p for p in est.point))
    rows = []
    for n in ns:
        r = est.radius * float(n) ** -est.alpha
        vol = ball_volume(d) * r ** d
        P = float(stats.ncx2.cdf(r * r, d, nc)) if nc > 0 else float(stats.chi2.cdf(r * r, d))
        mean = P / vol
        lap = est.exact * (nc - d)
        rows.append({"n": int(n), "radius": r, "ball_probability": P,
                     "mean_exact": mean, "bias_exact": mean - est.exact,
                     "bias_leading": r * r * lap / (2 * (d + 2)),
                     "variance_exact": P * (1 - P) / (float(n) * vol * vol)})
    return pd.DataFrame(rows)


def theory_slopes(est: ConsistentEstimator) -> dict:
    """The asymptotic log-log slopes of bias^2, variance and MSE."""
    if est.type == "snis":
        return {"bias2": -2.0, "variance": -1.0, "mse": -1.0}
    a, d = est.alpha, est.d
    return {"bias2": -4 * a, "variance": -(1 - d * a), "mse": -min(4 * a, 1 - d * a)}


# ---- device ------------------------------------------------------------------------------
_POW = ["MCQ_SAFE_POW_BEGIN", "#undef pow", "#undef powr",
        "#define pow(a, b) mcq_user_pow(a, b)", "#define powr(a, b) mcq_user_powr(a, b)"]


def integrand_of(est: ConsistentEstimator, radius: float | None = None) -> Integrand:
    """The generated integrand the fused kernel sums for ``est`` (the density estimate at
    the given radius: a kernel argument, one program for every N)."""
    d = est.d
    scope = expr_lang.point_scope(d)
    if est.type == "snis":
        pi = expr_lang.compile_expr(est.target, "target", scope, "mcq_uexpr_snis_p")
        g = expr_lang.compile_expr(est.g, "g", scope, "mcq_uexpr_snis_g")
        helpers = [h for h in (pi.helpers, g.helpers) if h]
        code = "\n".join([
            "/* self-normalized importance sampling (mcqcl/consistency.py): channels",
            " * g(x) pi(x) and pi(x) of the uniform proposal's points */",
            *_POW, *helpers,
            "#define MCQ_K 2",
            "MCQ_INLINE void mcq_integrand_channels(const mcq_real *x, "
            "__global const double *prm, mcq_real *out)",
            "{", f"    const int d = {d};", "    (void)d; (void)prm;",
            f"    const mcq_real w = (mcq_real)({pi.expr});",
            f"    out[0] = w * (mcq_real)({g.expr});",
            "    out[1] = w;", "}", "MCQ_SAFE_POW_END"])

        def finish(sums: np.ndarray, n: int) -> np.ndarray:
            with np.errstate(divide="ignore", invalid="ignore"):
                return sums[:, 0] / sums[:, 1]

        return Integrand(est.name, "snis", None, np.zeros(1), est.exact, code=code, dim=d,
                         channels=2, finish=finish, estimator=est.name)
    r = est.radius if radius is None else radius
    params = np.array([*est.point, r * r, 1.0 / (ball_volume(d) * r ** d)])
    code = "\n".join([
        '#include "warps.h"',
        "/* density estimate in a ball (mcqcl/consistency.py): x = Phi^-1(u) per axis,",
        f" * the sample prm[{d + 1}] = 1 / (V_d r^d) where |x - x0|^2 < r^2 = prm[{d}] */",
        "MCQ_INLINE mcq_real mcq_integrand(const mcq_real *u, __global const double *prm)",
        "{", "    mcq_real s = (mcq_real)0.0;",
        f"    for (int j = 0; j < {d}; ++j) {{",
        "        const mcq_real t = mcq_sample_normal(u[j]) - prm[j];",
        "        s += t * t;", "    }",
        f"    return mcq_select_real((mcq_real)0.0, (mcq_real)prm[{d + 1}], "
        f"(mcq_mask)(s < prm[{d}]));", "}"])
    return Integrand(est.name, "density_ball", None, params, est.exact, code=code, dim=d,
                     estimator=est.name)


def run_estimator(dev, est: ConsistentEstimator, sampler: str, randomize: str, ns,
                  trials: int, seed: int) -> pd.DataFrame:
    """Per-trial estimates of ``est`` at every N in ``ns`` on the device: columns
    ``estimator, n, trial, estimate, exact, error, seconds``. SNIS runs one pass to the
    largest N (every power of two of it from the pass's prefix sums; other N by their own
    pass); the density estimate one pass per N (its radius depends on N)."""
    from . import engine

    ns = sorted({int(n) for n in ns})
    rows = []

    def add(n, values, seconds):
        for t, v in enumerate(values):
            rows.append({"estimator": est.name, "n": n, "trial": t, "estimate": float(v),
                         "exact": est.exact, "error": float(v) - est.exact,
                         "seconds": seconds / trials})

    if est.type == "snis":
        f = integrand_of(est)
        todo = list(ns)
        while todo:
            n_pass = todo[-1]
            t0 = time.perf_counter()
            res = engine.run_pass(dev, sampler, randomize, f, est.d, n_pass, trials, seed)
            sec = time.perf_counter() - t0
            got = [n for n in todo if n in res.sums]
            for n in got:
                add(n, f.estimates(res.sums[n], n), sec * n / n_pass)
            todo = [n for n in todo if n not in res.sums]
    else:
        for n in ns:
            r = est.radius * float(n) ** -est.alpha
            f = integrand_of(est, r)
            t0 = time.perf_counter()
            res = engine.run_pass(dev, sampler, randomize, f, est.d, n, trials, seed,
                                  report_powers=False)
            add(n, f.estimates(res.sums[n], n), time.perf_counter() - t0)
    return pd.DataFrame(rows).sort_values(["n", "trial"], ignore_index=True)


def reference_estimates(points: np.ndarray, est: ConsistentEstimator,
                        radius: float | None = None) -> float:
    """The NumPy estimate of ``est`` from one trial's points (n, d) in [0, 1)^d: the
    oracle of the device estimators (scipy's ndtri for the inverse normal CDF)."""
    from scipy import special

    x = np.asarray(points, dtype=np.float64)
    if est.type == "snis":
        scope = expr_lang.point_scope(est.d)
        pi = np.broadcast_to(expr_lang.evaluate(est.target, "target", scope, {"x": x.T}),
                             len(x))
        g = np.broadcast_to(expr_lang.evaluate(est.g, "g", scope, {"x": x.T}), len(x))
        return float(np.sum(pi * g) / np.sum(pi))
    r = est.radius if radius is None else radius
    y = special.ndtri(x) - np.asarray(est.point)
    inside = np.sum(y * y, axis=1) < r * r
    return float(np.count_nonzero(inside) / (len(x) * ball_volume(est.d) * r ** est.d))


# ---- the decomposition -------------------------------------------------------------------
def _components(err: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """bias^2, variance (ddof 1) and MSE of errors (..., trials) along the last axis."""
    bias = err.mean(axis=-1)
    return bias ** 2, err.var(axis=-1, ddof=1), np.mean(err ** 2, axis=-1)


def decompose(trials: pd.DataFrame, estimators: list[ConsistentEstimator], *,
              n_boot: int = 1000, seed: int = 0, level: float = 0.95) -> pd.DataFrame:
    """``bias_variance.csv``: per estimator and N, the bias, bias^2, variance over trials
    (ddof 1) and MSE = mean error^2 = bias^2 + variance (T - 1) / T, each with a
    percentile bootstrap interval over trials (``n_boot`` resamples, ``level``), the
    standard error of the bias, whether it is resolved (|bias| > 2 se: below that,
    bias^2 is noise of size se^2 = variance / T), and the theory: for snis the
    delta-method bias and variance (``bias_theory, variance_theory``), for density the
    exact binomial mean and variance of i.i.d. samples and the leading bias term."""
    rng = np.random.default_rng(seed)
    by_name = {e.name: e for e in estimators}
    rows = []
    q = ((1 - level) / 2 * 100, (1 + level) / 2 * 100)
    for name, grp in trials.groupby("estimator", sort=False):
        est = by_name[name]
        ns = sorted(grp.n.unique())
        theory = density_theory(est, ns).set_index("n") if est.type == "density" else None
        for n in ns:
            err = grp[grp.n == n].sort_values("trial").error.to_numpy()
            T = len(err)
            b2, var, mse = _components(err)
            idx = rng.integers(0, T, size=(n_boot, T))
            bb2, bvar, bmse = _components(err[idx])
            bbias = err[idx].mean(axis=1)
            se = math.sqrt(var / T)
            row = {"estimator": name, "type": est.type, "d": est.d,
                   "alpha": est.alpha, "n": int(n), "trials": T, "exact": est.exact,
                   "mean": float(np.mean(err) + est.exact), "bias": float(np.mean(err)),
                   "bias_se": se,
                   "bias_ci_low": np.percentile(bbias, q[0]),
                   "bias_ci_high": np.percentile(bbias, q[1]),
                   "bias_resolved": bool(abs(np.mean(err)) > 2 * se),
                   "bias2": b2, "bias2_ci_low": np.percentile(bb2, q[0]),
                   "bias2_ci_high": np.percentile(bb2, q[1]),
                   "variance": var, "variance_ci_low": np.percentile(bvar, q[0]),
                   "variance_ci_high": np.percentile(bvar, q[1]),
                   "mse": mse, "mse_ci_low": np.percentile(bmse, q[0]),
                   "mse_ci_high": np.percentile(bmse, q[1]),
                   "seconds_per_trial": float(grp[grp.n == n].seconds.mean())}
            if est.type == "snis":
                c = est.constants
                row.update(radius=np.nan, bias_theory=c["bias_n"] / n,
                           variance_theory=c["variance_n"] / n, bias_leading=c["bias_n"] / n)
            else:
                t = theory.loc[n]
                row.update(radius=t.radius, bias_theory=t.bias_exact,
                           variance_theory=t.variance_exact, bias_leading=t.bias_leading)
            row["mse_theory"] = row["bias_theory"] ** 2 + row["variance_theory"]
            rows.append(row)
    return pd.DataFrame(rows)


def _window(est: ConsistentEstimator, ns, fit: dict) -> np.ndarray:
    lo = est.fit.get("n_min", fit.get("n_min", 0))
    hi = est.fit.get("n_max", fit.get("n_max", np.inf))
    ns = np.asarray(ns)
    return (ns >= lo) & (ns <= hi)


def _slope(x, y) -> float:
    ok = np.isfinite(y) & (y > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def fit_components(trials: pd.DataFrame, estimators: list[ConsistentEstimator],
                   table: pd.DataFrame, *, sampler: str, randomize: str,
                   fit: dict | None = None, n_boot: int = 1000, seed: int = 0,
                   level: float = 0.95) -> pd.DataFrame:
    """The slopes table: per estimator and component (bias2, variance, mse) the
    least-squares slope of log component on log N over the fit window, its percentile
    bootstrap interval (trials resampled at every N, the line refitted), the asymptotic
    ``theory_slope`` and the ``window_slope`` of the theory curves of
    :func:`decompose` over the same N (where the asymptotic rate is not yet reached, this
    is the rate to compare with). The bias^2 fit uses only the N where the bias is
    resolved (:func:`decompose`); with fewer than 3 such N its slope is NaN and
    ``status`` says ``unresolved``. Key columns ``sampler, randomize, integrand`` (the
    estimator's type), ``d, estimator, component, alpha`` make it a slopes.csv that
    :func:`mcqcl.analysis.check_expectations` and ``mcqcl check`` read."""
    fit = fit or {}
    rng = np.random.default_rng(seed)
    q = ((1 - level) / 2 * 100, (1 + level) / 2 * 100)
    rows = []
    for est in estimators:
        grp = trials[trials.estimator == est.name]
        tab = table[table.estimator == est.name].sort_values("n")
        ns = tab.n.to_numpy()
        win = _window(est, ns, fit)
        errs = np.stack([grp[grp.n == n].sort_values("trial").error.to_numpy() for n in ns])
        T = errs.shape[1]
        boot = np.empty((3, n_boot, len(ns)))                  # component, resample, N
        for b0 in range(0, n_boot, 64):   # in batches: (N, 64, T) at a time
            idx = rng.integers(0, T, size=(min(64, n_boot - b0), T))
            for k, c in enumerate(_components(errs[:, idx])):
                boot[k, b0:b0 + len(idx)] = c.T
        theory = theory_slopes(est)
        for k, comp in enumerate(COMPONENTS):
            use = win & (tab.bias_resolved.to_numpy() if comp == "bias2" else True)
            x = ns[use].astype(float)
            status, note = "ok", ""
            if use.sum() < 3:
                slope = lo = hi = float("nan")
                status = "unresolved" if comp == "bias2" else "insufficient"
                note = (f"the bias is resolved (|bias| > 2 se) at {int(use.sum())} N of the "
                        "window; more trials resolve it" if comp == "bias2"
                        else "fewer than 3 N in the fit window")
            else:
                slope = _slope(x, tab[comp].to_numpy()[use])
                bs = np.array([_slope(x, b[use]) for b in boot[k]])
                bs = bs[np.isfinite(bs)]
                lo, hi = (np.percentile(bs, q[0]), np.percentile(bs, q[1])) if len(bs) \
                    else (np.nan, np.nan)
            exact_curve = (tab.bias_theory.to_numpy() ** 2 if comp == "bias2" else
                           tab[f"{comp}_theory"].to_numpy())
            rows.append({"sampler": sampler, "randomize": randomize, "integrand": est.type,
                         "d": est.d, "estimator": est.name, "component": comp,
                         "alpha": est.alpha, "slope": slope, "ci_low": lo, "ci_high": hi,
                         "n_lo": int(x.min()) if len(x) else np.nan,
                         "n_hi": int(x.max()) if len(x) else np.nan,
                         "n_points": int(use.sum()), "status": status, "note": note,
                         "theory_slope": theory[comp],
                         "window_slope": _slope(x, exact_curve[use]) if len(x) >= 2
                         else np.nan})
    return pd.DataFrame(rows)


# ---- plots -------------------------------------------------------------------------------
def write_plots(table: pd.DataFrame, slopes: pd.DataFrame, estimators, out_dir) -> list:
    """``plots/bias_variance_<estimator>.png`` (bias^2, variance and MSE against N with
    their intervals, the theory curves dashed) and, with two or more density estimators
    of one d, ``plots/bias_variance_alpha_d<d>.png`` (the fitted slopes of the three
    components against alpha beside -4 alpha, -(1 - d alpha) and their minimum)."""
    # The object-oriented API on an Agg canvas: no pyplot, no global backend switch.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    def subplots():
        fig = Figure(figsize=(6.4, 4.6))
        FigureCanvasAgg(fig)
        return fig, fig.subplots()
    from pathlib import Path

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    colors = {"bias2": "tab:red", "variance": "tab:blue", "mse": "black"}
    names = {"bias2": "bias²", "variance": "variance", "mse": "MSE"}
    for est in estimators:
        tab = table[table.estimator == est.name].sort_values("n")
        fig, ax = subplots()
        for comp in COMPONENTS:
            y = tab[comp].to_numpy()
            s = slopes[(slopes.estimator == est.name) & (slopes.component == comp)].iloc[0]
            lab = (f"{names[comp]}: slope {s.slope:.2f} [{s.ci_low:.2f}, {s.ci_high:.2f}], "
                   f"theory {s.theory_slope:.2f}" if np.isfinite(s.slope)
                   else f"{names[comp]}: {s.status}")
            lo, hi = tab[f"{comp}_ci_low"].to_numpy(), tab[f"{comp}_ci_high"].to_numpy()
            ax.errorbar(tab.n, y, yerr=[np.maximum(y - lo, 0), np.maximum(hi - y, 0)],
                        fmt="o-" if comp != "bias2" else "o", ms=3, lw=1,
                        color=colors[comp], label=lab, capsize=2)
            th = (tab.bias_theory ** 2 if comp == "bias2" else tab[f"{comp}_theory"])
            ax.plot(tab.n, th, "--", color=colors[comp], lw=1, alpha=0.7)
        if est.type == "snis":
            res = tab[~tab.bias_resolved]
            ax.plot(res.n, res.bias2, "x", color="tab:red", ms=6,
                    label="bias not resolved (|bias| < 2 se)")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("N")
        ax.set_ylabel("squared error")
        title = (f"{est.name}: self-normalized IS, d = {est.d}" if est.type == "snis" else
                 f"{est.name}: density in a ball, r = {est.radius:g} N^-{est.alpha:g}, "
                 f"d = {est.d}")
        ax.set_title(title + f"\n{int(tab.trials.iloc[0])} trials; dashed: theory",
                     fontsize=10)
        ax.legend(fontsize=7, loc="lower left")
        ax.grid(True, which="both", alpha=0.25)
        fig.tight_layout()
        path = out_dir / f"bias_variance_{est.name}.png"
        fig.savefig(path, dpi=110)
        written.append(path)
    dens = [e for e in estimators if e.type == "density"]
    for d in sorted({e.d for e in dens}):
        group = [e for e in dens if e.d == d]
        if len(group) < 2:
            continue
        fig, ax = subplots()
        a = np.linspace(1e-3, 1 / d - 1e-3, 200)
        ax.plot(a, -4 * a, color="tab:red", lw=1, label="bias²: -4α")
        ax.plot(a, -(1 - d * a), color="tab:blue", lw=1, label=f"variance: -(1 - {d}α)")
        ax.plot(a, -np.minimum(4 * a, 1 - d * a), color="black", lw=2,
                label="MSE: -min(4α, 1 - dα)")
        ax.axvline(1 / (d + 4), color="gray", ls=":", label=f"α = 1/(d+4) = {1 / (d + 4):.3g}")
        for comp, mk in (("bias2", "s"), ("variance", "^"), ("mse", "o")):
            s = slopes[(slopes.component == comp) & slopes.estimator.isin(
                [e.name for e in group])].sort_values("alpha")
            ax.errorbar(s.alpha, s.slope, yerr=[s.slope - s.ci_low, s.ci_high - s.slope],
                        fmt=mk, color=colors[comp], ms=6, capsize=3,
                        label=f"measured {names[comp]}")
            ax.plot(s.alpha, s.window_slope, mk, mfc="none", color=colors[comp], ms=10,
                    alpha=0.6)
        ax.set_xlabel("radius exponent α (r = r₀ N^-α)")
        ax.set_ylabel("fitted log-log slope")
        ax.set_title(f"density estimate in a ball, d = {d}: the optimal α\n"
                     "filled: measured (95% CI); open: exact curves over the same N",
                     fontsize=10)
        ax.legend(fontsize=7, loc="lower left")
        ax.grid(True, alpha=0.25)
        fig.tight_layout()
        path = out_dir / f"bias_variance_alpha_d{d}.png"
        fig.savefig(path, dpi=110)
        written.append(path)
    return written
