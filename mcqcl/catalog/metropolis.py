"""Metropolis-Hastings chains: the estimator's options, its generated code, and the chain
diagnostics computed on the host from a chain's trace.

The estimate of ``{type: metropolis, target: pi, proposal: ..., burn_in: b}`` on an
integrand g is the chain average (1/N) sum_k g(X_{b+k}) of a Metropolis-Hastings chain
whose stationary density is pi / Z (``target``, an unnormalized density given in mcqcl's
expression language, mcqcl/catalog/expr.py). One chain is one trial; chains run one per lane
(kernels/metropolis.cl), so a cell's trials are independent chains and the spread of
their averages around E_pi[g] (the integrand's ``exact``) is the estimator's RMSE.

Data flow: :func:`parse` validates the YAML options (mcqcl.catalog.estimators builds the
estimator with it and :func:`code`), the engine runs the chains
(:func:`mcqcl.engine.run_blocks`: block sums of g and of the accepted moves, and the
trace of g, which comes back whole), and :meth:`Chain.columns` turns a trace into the
per-trial columns ``acceptance_rate``, ``chain_iat``, ``chain_ess`` and ``chain_batch_se``.

Memory: the block sums take 2 channels x 16 bytes per 4096 samples of a chain; the trace
8 bytes per sample and chain (trials x N_max x 8 bytes per pass: 32 MiB for 64 chains of
2^16 samples), which is what the autocorrelation time and the batch means need at every
N of the ladder. ``diagnostics: false`` drops the trace (the three columns are then NaN).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from . import expr as expr_lang
from ..errors import McqclError

PROPOSALS = ("random_walk", "independence")
KEYS = ("name", "target", "proposal", "burn_in", "thin", "start", "diagnostics")
SOKAL_C = 5.0
"""Sokal's window constant: the window M is the smallest with M >= c tau(M)."""
RELIABLE_LENGTH = 50.0
"""A chain of fewer than this many autocorrelation times gives no IAT (NaN): emcee's
``tol``, below which its estimate is reported unreliable."""

RANDOM_WALK_DOMAINS = ("cube", "real_line", "half_line", "disk")
"""Flat domains, where x + step z stays a point of the space (the target is 0 outside
the domain: such a proposal is rejected). Directions (hemisphere, sphere) take an
independence proposal."""

_INSIDE = {
    "cube": "for (uint j = 0; j < MCQ_XD; ++j) in = in & (mcq_mask)(y[j] >= 0.0) & "
            "(mcq_mask)(y[j] <= 1.0);",
    "real_line": "in = (mcq_mask)(y[0] == y[0]);",
    "half_line": "in = (mcq_mask)(y[0] >= 0.0);",
    "disk": "in = (mcq_mask)(y[0] * y[0] + y[1] * y[1] <= 1.0);",
    "hemisphere": "in = (mcq_mask)(y[2] >= 0.0);",
    "sphere": "in = (mcq_mask)(y[0] == y[0]);",
}
_START = {"cube": 0.5, "real_line": 0.0, "half_line": 1.0, "disk": 0.0}


@dataclass(frozen=True)
class Options:
    """A validated metropolis estimator: what :func:`code` and the engine need."""

    target: str | Mapping
    proposal: str            # random_walk or independence
    step: float              # random walk: the standard deviation of a step
    warp: dict | None        # independence: the warp's spec (warp and its parameters)
    burn_in: int
    thin: int
    start: tuple[float, ...]
    diagnostics: bool


def _bad(path: str, msg: str) -> McqclError:
    return McqclError(f"{path}: {msg}")


def parse(spec: Mapping, domain: str, xd: int, path: str) -> Options:
    """The options of a ``{type: metropolis, ...}`` estimator on ``domain`` (xd
    coordinates); errors name the YAML key and the allowed values."""
    if "target" not in spec:
        raise _bad(f"{path}.target", "required: the target density pi (unnormalized), an "
                   "expression in x[..] (docs/expressions.md), e.g. \"exp(-0.5 * x[0] * x[0])\"")
    prop = spec.get("proposal", {"type": "random_walk"})
    if isinstance(prop, str):
        prop = {"type": prop}
    if not isinstance(prop, Mapping) or prop.get("type", "random_walk") not in PROPOSALS:
        shown = prop.get("type") if isinstance(prop, Mapping) else prop
        raise _bad(f"{path}.proposal", f"expected {{type: random_walk, step: s}} or "
                   f"{{type: independence, warp: w, ...}}; type {str(shown)[:40]!r} is not "
                   f"one of {', '.join(PROPOSALS)}")
    kind = prop.get("type", "random_walk")
    step, warp = 1.0, None
    if kind == "random_walk":
        unknown = set(prop) - {"type", "step"}
        if unknown:
            raise _bad(f"{path}.proposal", f"unknown key(s) {sorted(unknown)} for a "
                       f"random_walk proposal; allowed: type, step")
        if domain not in RANDOM_WALK_DOMAINS:
            raise _bad(f"{path}.proposal", f"a random walk needs a flat domain ("
                       f"{', '.join(RANDOM_WALK_DOMAINS)}); on the {domain} use "
                       f"{{type: independence, warp: ...}}")
        s = prop.get("step", 1.0)
        if isinstance(s, bool) or not isinstance(s, numbers.Real) or not (
                math.isfinite(s) and s > 0):
            raise _bad(f"{path}.proposal.step", f"expected a finite number > 0 (the "
                       f"standard deviation of a step), got {str(s)[:40]!r}")
        step = float(s)
    else:
        if "warp" not in prop:
            raise _bad(f"{path}.proposal.warp", "required for an independence proposal: "
                       "a warp of the domain (docs/estimators.md)")
        warp = {k: v for k, v in prop.items() if k != "type"}
    b = spec.get("burn_in", 0)
    if isinstance(b, bool) or not isinstance(b, numbers.Integral) or not 0 <= b < 1 << 40:
        raise _bad(f"{path}.burn_in", f"expected an integer >= 0 (steps discarded before "
                   f"the first sample), got {str(b)[:40]!r}")
    thin = spec.get("thin", 1)
    if isinstance(thin, bool) or not isinstance(thin, numbers.Integral) or not 1 <= thin <= 1 << 20:
        raise _bad(f"{path}.thin", f"expected an integer >= 1 (steps per sample; 1, the "
                   f"default, keeps every state), got {str(thin)[:40]!r}")
    start = spec.get("start", None)
    if start is None:
        if domain in _START:
            start = [_START[domain]] * xd
        else:   # directions: the pole
            start = [0.0, 0.0, 1.0]
    if isinstance(start, numbers.Real) and not isinstance(start, bool):
        start = [start]
    if not (isinstance(start, list) and len(start) == xd and all(
            isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
            for v in start)):
        raise _bad(f"{path}.start", f"expected {xd} finite number(s), a point of the "
                   f"{domain} domain, got {str(start)[:60]!r}")
    diag = spec.get("diagnostics", True)
    if not isinstance(diag, bool):
        raise _bad(f"{path}.diagnostics", f"expected true or false (the chain's trace for "
                   f"chain_iat, chain_ess and chain_batch_se), got {str(diag)[:40]!r}")
    return Options(spec["target"], kind, step, warp, int(b), int(thin),
                   tuple(float(v) for v in start), diag)


def check_start(opts: Options, domain: str, xd: int, path: str) -> None:
    """The start must be inside the domain and, for an expression target, have a density
    0 < pi < inf (an ``opencl:`` target is checked by the kernel)."""
    x = np.asarray(opts.start, dtype=np.float64)
    r2 = float(np.dot(x, x))
    inside = {"cube": lambda: bool(np.all((x >= 0) & (x <= 1))),
              "half_line": lambda: bool(x[0] >= 0), "disk": lambda: r2 <= 1,
              "hemisphere": lambda: abs(r2 - 1) < 1e-12 and x[2] >= 0,
              "sphere": lambda: abs(r2 - 1) < 1e-12}.get(domain, lambda: True)()
    if not inside:
        raise _bad(f"{path}.start", f"{list(opts.start)} is not a point of the {domain} "
                   f"domain")
    if isinstance(opts.target, str):
        p = float(expr_lang.evaluate(opts.target, f"{path}.target",
                                     expr_lang.point_scope(xd), {"x": x}))
        if not (p > 0 and math.isfinite(p)):
            raise _bad(f"{path}.target", f"the density at the start {list(opts.start)} is "
                       f"{p!r}; a chain must start where 0 < pi < inf (set start)")


def code(domain: str, uniforms: int, prm_offset: int, density_c: str, *,
         independence: bool) -> str:
    """The generated definitions kernels/metropolis.cl needs (after the integrand g, as
    ``mcq_target_``, and for ``independence`` the warp's ``mcq_est_sample_0`` /
    ``mcq_est_pdf_0``); ``density_c`` is the C of the target density in x."""
    if independence:
        propose = ("    (void)x; (void)step;\n"
                   "    return mcq_est_sample_0(u, y, prm);\n")
        q = "    return mcq_est_pdf_0(x, prm);\n"
    else:
        # no contraction of x + step z into an fma: the NumPy reference chain of the
        # tests rounds the product and the sum apart, as here
        propose = ("    #pragma OPENCL FP_CONTRACT OFF\n"
                   "    for (uint j = 0; j < MCQ_XD; ++j) {\n"
                   "        const mcq_real z = mcq_sample_normal(u[j]);\n"
                   "        const mcq_real dz = step * z;\n"
                   "        y[j] = x[j] + dz;\n    }\n    (void)prm;\n"
                   "    return (mcq_real)1.0;\n")
        q = "    (void)x; (void)prm;\n    return (mcq_real)1.0;\n"
    return "\n".join([
        f"#define MCQ_MH_U {uniforms}",
        f"#define MCQ_MH_PRM {prm_offset}",
        "/* the target density pi (unnormalized): the estimator's 'target' */",
        "MCQ_INLINE mcq_real mcq_mh_density(const mcq_real *x, __global const double *prm)",
        "{", "    const int d = MCQ_XD;", "    (void)d; (void)prm;",
        f"    return (mcq_real)({density_c});", "}",
        f"/* the {domain} domain */",
        "MCQ_INLINE mcq_mask mcq_mh_inside(const mcq_real *y)",
        "{", "    mcq_mask in = (mcq_mask)(y[0] == y[0]);", f"    {_INSIDE[domain]}",
        "    return in;", "}",
        "MCQ_INLINE mcq_real mcq_mh_propose(const mcq_real *x, const mcq_real *u, "
        "const double step, mcq_real *y, __global const double *prm)",
        "{", propose + "}",
        "MCQ_INLINE mcq_real mcq_mh_q(const mcq_real *x, __global const double *prm)",
        "{", q + "}", ""])


# ---- diagnostics on the host ----------------------------------------------------------
def autocorrelation(trace: np.ndarray) -> np.ndarray:
    """The normalized autocorrelation rho_k, k = 0 .. n-1, of each row of ``trace``
    (chains x n): rho_k = gamma_k / gamma_0 with gamma_k = (1/n) sum_{i < n-k}
    (x_i - mean)(x_{i+k} - mean), by FFT (zero padding to 2n: no wrap-around). A
    constant row has gamma_0 = 0: NaN."""
    x = np.atleast_2d(np.asarray(trace, dtype=np.float64))
    n = x.shape[1]
    y = x - x.mean(axis=1, keepdims=True)
    size = 1 << max(1, (2 * n - 1).bit_length())
    f = np.fft.rfft(y, n=size, axis=1)
    acov = np.fft.irfft(f * np.conj(f), n=size, axis=1)[:, :n] / n
    with np.errstate(invalid="ignore", divide="ignore"):
        return acov / acov[:, :1]


def integrated_time(trace: np.ndarray, c: float = SOKAL_C,
                    reliable: float = RELIABLE_LENGTH) -> tuple[np.ndarray, np.ndarray]:
    """Sokal's adaptive-window estimate of the integrated autocorrelation time of each
    row of ``trace``: tau(M) = 1 + 2 sum_{k=1}^{M} rho_k with the smallest window M such
    that M >= c tau(M) (c = 5; Sokal, *Monte Carlo methods in statistical mechanics*,
    1997, sec. 3; the rule of emcee's ``integrated_time``). A window always exists
    (with the sample mean, tau(n - 1) = 0), but a chain shorter than ``reliable`` x tau
    (50, emcee's ``tol``) cannot estimate its own correlation: tau is NaN there, and
    where a row is constant. Returns (tau, M) per row.

    Each row is transformed on its own, so a chain's value does not depend on which
    other chains share the call (NumPy's FFT of a batch of rows may round differently
    from one row's), and trial ranges or Dask units give the same numbers."""
    x = np.atleast_2d(np.asarray(trace, dtype=np.float64))
    n = x.shape[1]
    tau = np.full(len(x), np.nan)
    window = np.zeros(len(x), dtype=np.int64)
    lags = np.arange(n)
    for i, row in enumerate(x):
        taus = 2.0 * np.cumsum(autocorrelation(row[None, :])[0]) - 1.0
        window[i] = int(np.argmax(lags >= c * taus))
        t = taus[window[i]]
        if n >= reliable * t:
            tau[i] = t
    return tau, window


def batch_means_se(trace: np.ndarray) -> np.ndarray:
    """The batch-means standard error of each row's mean: a = floor(n / b) batches of
    b = floor(sqrt(n)) consecutive samples (the first a b samples), SE = sqrt(s^2 / a)
    with s^2 the sample variance of the batch means. NaN below two batches."""
    x = np.atleast_2d(np.asarray(trace, dtype=np.float64))
    n = x.shape[1]
    b = max(1, math.isqrt(n))
    a = n // b
    if a < 2:
        return np.full(len(x), np.nan)
    # row by row, as integrated_time: a chain's value is the same whatever the batch
    return np.array([math.sqrt(row[:a * b].reshape(a, b).mean(axis=1).var(ddof=1) / a)
                     for row in x])


COLUMNS = ("chain_iat", "chain_ess", "chain_batch_se")
TRACE_HOST_BYTES = 24
"""Host bytes per sample and chain while a pass's trace is read back and analysed: the
read-back buffer and the chain-ordered copy (8 each) and the columns' working arrays
(one chain's FFT at a time on top)."""


def trace_host_bytes(estimator) -> int:
    """:data:`TRACE_HOST_BYTES` for a metropolis estimator spec with its trace on, else 0
    (the memory limits of mcqcl.limits)."""
    if isinstance(estimator, Mapping) and estimator.get("type") == "metropolis" and \
            estimator.get("diagnostics", True) is not False:
        return TRACE_HOST_BYTES
    return 0


@dataclass(frozen=True)
class Chain:
    """What the engine and the host need of a metropolis cell beyond its code."""

    burn_in: int
    thin: int              # steps per sample
    trace: bool            # record the trace (the diagnostics)
    path: str              # the estimator's YAML key, for messages
    channels: int = 2      # g and the accepted moves (kernels/metropolis.cl MCQ_MH_K)

    def columns(self, sums: np.ndarray, n: int, traces=None) -> dict:
        """Per-trial columns at N = n: ``acceptance_rate`` from the sums, and from the
        trace's first n samples ``chain_iat`` (Sokal), ``chain_ess`` = n / chain_iat and
        ``chain_batch_se`` (NaN without a trace)."""
        sums = np.asarray(sums, dtype=np.float64)
        out = {"acceptance_rate": sums[:, 1] / (n * self.thin)}
        if traces is None or not self.trace:
            return out
        tr = np.asarray(traces, dtype=np.float64)[:, :n]
        tau, _ = integrated_time(tr)
        with np.errstate(invalid="ignore", divide="ignore"):
            out.update(chain_iat=tau, chain_ess=n / tau, chain_batch_se=batch_means_se(tr))
        return out
