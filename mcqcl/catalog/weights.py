"""Importance-weight diagnostics: Kish's effective sample size, the largest weight's
share, and the Pareto k-hat of the upper weight tail.

The weights of a weighting estimator are the magnitudes of its samples, w = |f / p| (for
MIS the whole sample of a point): the ratio of the zero-variance proposal |f| / int |f|
to the proposal actually used, up to a constant that none of the diagnostics depends on.
The device sums them (``kernels/estimate.cl``: sum w, sum w^2, a scaled sum of squares,
max w) and returns the largest weights of every trial (:func:`mcqcl.engine.run_blocks`);
this module turns those into per-trial columns of ``trials.csv``. NumPy only: it sits
below the registry and the engine.

k-hat is the shape of a generalized Pareto distribution fitted to the M largest weights
over the (M + 1)-th (M = ceil(min(N / 5, 3 sqrt N))) by the empirical-Bayes estimate of
Zhang & Stephens (2009), with the weakly informative prior on k of Vehtari et al. that
PSIS uses. k-hat > 0.7: the weights' distribution has so heavy a tail that the estimate
is not reliable at any practical N (the variance is infinite for k >= 1/2 and the mean
itself for k >= 1); 0.5 < k-hat <= 0.7: convergence is slow.

``smooth: psis`` (:func:`psis_estimates`) replaces the largest weights of a trial by the
fitted GPD's quantiles (Pareto-smoothed importance sampling): biased, but consistent.

References
----------
Kish, L. (1965). Survey Sampling. Wiley.
Zhang, J. and Stephens, M. A. (2009). A new and efficient estimation method for the
generalized Pareto distribution. Technometrics 51(3), 316-325.
Vehtari, A., Simpson, D., Gelman, A., Yao, Y. and Gabry, J. (2024). Pareto smoothed
importance sampling. Journal of Machine Learning Research 25(72), 1-58.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import McqclValueError
from ..host import cpus

COLUMNS = ("weight_ess", "weight_max_share", "weight_khat")
"""The trials.csv columns, NaN for estimators that do not weight their samples."""

KHAT_UNRELIABLE = 0.7
"""k-hat above this: the estimate cannot be trusted (Vehtari et al.)."""
KHAT_SLOW = 0.5
"""k-hat above this (up to :data:`KHAT_UNRELIABLE`): slow, pre-asymptotic convergence."""
MIN_TAIL = 5
"""Fewest tail weights for a fit (ArviZ's bound): below it k-hat is NaN."""

DEFINE = ("/* weight diagnostics: sum w, sum w^2, max w and the largest weights "
          "(estimate.cl, mcqcl/catalog/weights.py) */\n#define MCQ_WEIGHT_DIAG 1\n")
"""What a generated integrand's code starts with to turn the diagnostics on."""
CHANNELS = 4
"""Diagnostic channels after an integrand's own: sum w, sum w^2, sum (w 2^-600)^2, max w."""
SQUARE_SCALE = 2.0 ** -600
"""The device's second sum of squares sums (w SQUARE_SCALE)^2 (see estimate.cl)."""
MAX_SUB_BLOCKS = 1 << 18
"""Sub-blocks a pass keeps per trial at most: sub-blocks of 2^3 .. 2^12 samples."""
COST_STORE, COST_SCAN, COST_AGAIN = 1.8, 3.0, 4.0
"""The costs :func:`log2_sub_block` weighs, in samples of the pass (measured on a CPU
device, IS with the normal warp, the cheapest estimate): the lanes' stores of a sub-block's
two largest weights, the cutoff's look at one sub-block maximum for one N (mcq_wtau),
and one sample evaluated again (mcq_weights and the host's look at it)."""
DEPENDENT = 1 / 8
"""The share of trials whose weights are strongly dependent within a sub-block (every
sub-block above the cutoff evaluated again): 2 of 16 in bench_weights.py's cases, whose
Sobol sub-blocks hold one point per 1/S of each axis."""


def tail_count(n: int) -> int:
    """The largest weights a k-hat at N = n needs: the tail (ceil(min(n/5, 3 sqrt n)))
    and the cutoff below it."""
    return int(math.ceil(min(0.2 * n, 3.0 * math.sqrt(n)))) + 1


def log2_sub_block(n_total: int, ns=None) -> int:
    """log2 of the sub-block S a pass of n_total points records its two largest weights
    for, when the tails are wanted at the N in ``ns`` (default: n_total and every power
    of two below it, the ladder).

    The lanes store two numbers every S samples, and the host looks at every sub-block
    maximum below each N: both cost ~n_total / S. The host evaluates again the sub-blocks
    that hold two of the M largest weights of an N, about (S - 1) M^2 / (2 N) ~ 4.5 (S - 1)
    of them per N for weights that are not too dependent within a sub-block, all M of them
    where they are (:data:`DEPENDENT`), and everything below N <= ~9 S^2: that grows as
    S^2, or S. S is the power of two (8 .. 4096, at most :data:`MAX_SUB_BLOCKS` per trial)
    that minimizes the sum (:data:`COST_STORE`, ...): 32 for one N = 2^20 and for its
    ladder, 8 for a ladder up to 2^12. Only the cost depends on S, never the tails."""
    n_total = int(n_total)
    if ns is None:
        ns = [n_total] + [1 << p for p in range(64) if (1 << p) < n_total]
    ns = [int(n) for n in ns if 0 < int(n) <= n_total]
    best, best_cost = None, math.inf
    for log2 in range(3, 13):
        S = 1 << log2
        if -(-n_total // S) > MAX_SUB_BLOCKS and log2 < 12:
            continue
        scan = sum(n for n in ns if n // S > tail_count(n)) / S
        small = max((n for n in ns if n // S <= tail_count(n)), default=0)
        again = small + sum(((1 - DEPENDENT) * (S - 1) * tail_count(n) ** 2 / (2 * n)
                             + DEPENDENT * tail_count(n)) * S
                            for n in ns if n // S > tail_count(n))
        cost = COST_STORE * n_total / S + COST_SCAN * scan + COST_AGAIN * again
        if cost < best_cost:
            best, best_cost = log2, cost
    return best


FIT_THREADS_FROM = 1 << 20
"""Evaluations of log1p in a fit (rows x grid x weights) from which its rows are split
over the host's cores."""
_POOL = []


def _pool():
    """One thread per core for the fits, started on first use."""
    if not _POOL:
        from concurrent.futures import ThreadPoolExecutor
        _POOL.append(ThreadPoolExecutor(max_workers=cpus(),
                                        thread_name_prefix="mcqcl-gpd"))
    return _POOL[0]


def gpd_fit(x: np.ndarray) -> tuple[float, float]:
    """Shape k and scale sigma of a generalized Pareto distribution (location 0) fitted to
    the exceedances ``x`` > 0 by Zhang & Stephens' empirical-Bayes estimate, with PSIS's
    prior on k (k = (n k + 5) / (n + 10)).

    k > 0 is a heavy (Pareto) tail of index 1/k; k < 0 a bounded one."""
    k, sigma = gpd_fit_rows(np.asarray(x, dtype=np.float64)[None, :])
    return float(k[0]), float(sigma[0])


def gpd_fit_rows(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`gpd_fit` of every row of ``x`` (rows of the same length), at once."""
    x = np.sort(np.asarray(x, dtype=np.float64), axis=1)
    n = x.shape[1]
    m = 30 + int(math.sqrt(n))
    # The profile over theta = -k / sigma on the grid of Zhang & Stephens.
    grid = 1.0 - np.sqrt(m / (np.arange(1, m + 1) - 0.5))
    theta = grid / (3.0 * x[:, int(n / 4 + 0.5) - 1:int(n / 4 + 0.5)]) + 1.0 / x[:, -1:]
    # k(theta) = mean log1p(-theta x) at every grid point, a row at a time in one buffer
    # (m x n stays in cache: 3x faster than the (rows, m, n) temporaries; same values),
    # then the posterior over the grid, for the rows [a, b) at once
    rows = x.shape[0]
    k_hat, sigma = np.empty(rows), np.empty(rows)
    err = np.geterr()   # the caller's floating-point error handling, in every thread

    def fit(a: int, b: int) -> None:
        with np.errstate(**err):
            th, xs = theta[a:b], x[a:b]
            k = np.empty(th.shape)
            buf = np.empty((m, n))
            for r in range(b - a):
                np.multiply(-th[r][:, None], xs[r][None, :], out=buf)
                np.log1p(buf, out=buf)
                k[r] = buf.mean(axis=1)
            log_lik = n * (np.log(-th / k) - k - 1.0)
            post = 1.0 / np.exp(log_lik[:, None, :] - log_lik[:, :, None]).sum(axis=2)
            post = np.where(post >= 10 * np.finfo(float).eps, post, 0.0)
            post /= post.sum(axis=1, keepdims=True)
            theta_hat = np.sum(th * post, axis=1)
            kh = np.log1p(-theta_hat[:, None] * xs).mean(axis=1)
            k_hat[a:b] = kh
            sigma[a:b] = np.where(theta_hat != 0,
                                  -kh / np.where(theta_hat != 0, theta_hat, 1.0), np.nan)

    # the rows over the host's cores (NumPy's loops release the GIL; a row's values do
    # not depend on the others in its chunk, so not on the split)
    parts = min(cpus(), rows) if rows * m * n >= FIT_THREADS_FROM else 1
    step = -(-rows // max(parts, 1))
    if parts > 1:
        list(_pool().map(lambda a: fit(a, min(a + step, rows)), range(0, rows, step)))
    else:
        fit(0, rows)
    return (n * k_hat + 10 * 0.5) / (n + 10), sigma


def _excess(top: np.ndarray, n: int) -> np.ndarray | None:
    """The excesses over the cutoff of the largest weights (scale-free), or None."""
    w = np.sort(np.asarray(top, dtype=np.float64))[::-1][:tail_count(n)]
    if w.size < 2 or not np.isfinite(w).all() or not w[0] > 0:
        return None
    w = w / w[0]                         # scale-free; as ArviZ, exponentials of log w - max
    cutoff = max(w[-1], np.finfo(float).tiny)
    excess = w[w > cutoff] - cutoff
    return excess if excess.size >= MIN_TAIL else None


def pareto_khat(top: np.ndarray, n: int) -> float:
    """k-hat of the weights of N = n samples from their largest ``tail_count(n)``
    (``top``, any order): the fit to the excesses over the cutoff (the smallest of them)
    of the weights above it, as PSIS does. NaN when fewer than :data:`MIN_TAIL` weights
    exceed the cutoff (small N, or weights that are nearly all equal)."""
    return float(pareto_khats([top], n)[0])


def pareto_khats(tops: list[np.ndarray], n: int) -> np.ndarray:
    """:func:`pareto_khat` of every trial's largest weights, trials of the same tail
    length fitted together."""
    out = np.full(len(tops), np.nan)
    excess = [_excess(t, n) for t in tops]
    by_len: dict[int, list[int]] = {}
    for i, e in enumerate(excess):
        if e is not None:
            by_len.setdefault(e.size, []).append(i)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        for idx in by_len.values():
            out[idx] = gpd_fit_rows(np.stack([excess[i] for i in idx]))[0]
    return out


def kish_ess(s1: np.ndarray, s2: np.ndarray, s2_scaled: np.ndarray) -> np.ndarray:
    """(sum w)^2 / sum w^2 from the device's sums; where sum w^2 overflowed, from the
    scaled sum of squares. NaN where every weight is 0."""
    s1, s2, s2s = (np.asarray(a, dtype=np.float64) for a in (s1, s2, s2_scaled))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        plain = (s1 / np.sqrt(s2)) ** 2
        scaled = (s1 * SQUARE_SCALE / np.sqrt(s2s)) ** 2
    return np.where(np.isfinite(s2), np.where(s2 > 0, plain, np.nan), scaled)


def columns(diag: np.ndarray, n: int, tails: list[np.ndarray] | None) -> dict:
    """The per-trial columns at N = n from the diagnostic channels ``diag`` (trials, 4):
    sum w, sum w^2, sum (w 2^-600)^2, max w; ``tails`` the largest weights per trial."""
    diag = np.asarray(diag, dtype=np.float64)
    s1, s2, s2s, wmax = (diag[:, i] for i in range(4))
    with np.errstate(divide="ignore", invalid="ignore"):
        ess = kish_ess(s1, s2, s2s) / float(n)
        share = np.where(s1 > 0, wmax / s1, np.nan)
    khat = np.full(len(s1), np.nan)
    if tails is not None:
        # NaN where a weight is NaN (sum w is then; the tails see a NaN weight only if
        # its sub-block was evaluated again)
        khat = np.where(np.isnan(s1), np.nan, pareto_khats(tails, n))
    return {"weight_ess": ess, "weight_max_share": share, "weight_khat": khat}


def unreliable(khat) -> bool:
    """Whether most trials' k-hat exceed :data:`KHAT_UNRELIABLE` (NaN counts as not)."""
    k = np.asarray(khat, dtype=np.float64)
    return k.size > 0 and int(np.sum(k > KHAT_UNRELIABLE)) * 2 > k.size


ADVICE = ("use a proposal with heavier tails than the integrand (a wider normal, or a "
          "Cauchy by change_of_variables), or a defensive mixture: defensive: 0.1 in the "
          "is estimator (or mis with mode: one_sample and a uniform or wider second "
          "strategy)")


# ---- Pareto-smoothed importance sampling (an opt-in estimator variant) ------------------
SMOOTHERS = ("psis",)
"""The values of an estimator's ``smooth`` key."""
SIGN_RTOL = 1e-9
"""PSIS needs samples of one sign: |sum f/p| and sum |f/p| may differ by this much."""


def gpd_quantile(p: np.ndarray, k: float, sigma: float) -> np.ndarray:
    """The quantiles at probabilities ``p`` of the generalized Pareto distribution of
    shape k and scale sigma (location 0): sigma ((1 - p)^-k - 1) / k, -sigma log(1 - p)
    at k = 0. NaN where sigma <= 0."""
    p = np.asarray(p, dtype=np.float64)
    if not sigma > 0:
        return np.full(p.shape, np.nan)
    if abs(k) < np.finfo(float).eps:
        return -np.log1p(-p) * sigma
    return np.expm1(-k * np.log1p(-p)) / k * sigma


def psis_tail(top: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Pareto smoothing of the weights of N = n samples, from their largest
    ``tail_count(n)`` (``top``, any order): the weights above the cutoff (the smallest of
    them), ascending, and what replaces them: the cutoff plus the quantiles at
    (z - 1/2) / M, z = 1 .. M, of the GPD fitted to their excesses (:func:`gpd_fit`, as
    k-hat), truncated at the largest raw weight (Vehtari et al. 2024; ArviZ's psislw).
    Both empty where there is no fit (fewer than :data:`MIN_TAIL` weights above the
    cutoff, a k that is not finite): the weights stay raw, as in PSIS."""
    none = np.zeros(0), np.zeros(0)
    w = np.sort(np.asarray(top, dtype=np.float64))[::-1][:tail_count(n)]
    if w.size < 2 or not np.isfinite(w).all() or not w[0] > 0:
        return none
    w0 = float(w[0])
    x = w / w0                           # as _excess: scale-free
    cutoff = max(float(x[-1]), float(np.finfo(float).tiny))
    above = x > cutoff
    if int(above.sum()) < MIN_TAIL:
        return none
    raw = np.sort(w[above])              # ascending, the weights themselves
    tail = np.sort(x[above])
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        k, sigma = gpd_fit(tail - cutoff)
        if not np.isfinite(k):
            return none
        q = gpd_quantile((np.arange(tail.size) + 0.5) / tail.size, k, sigma)
    if np.isnan(q).any():
        return none
    # truncated at the largest raw weight (1 here; inf too)
    return raw, w0 * np.minimum(cutoff + q, 1.0)


def psis_estimates(total: np.ndarray, residual: np.ndarray, s1: np.ndarray, n: int,
                   tails) -> np.ndarray:
    """Per-trial PSIS estimates at N = n: the sum of the samples f/p, ``total`` (+
    ``residual``, what the double sum misses), with the tail's weights replaced by their
    smoothed values (:func:`psis_tail`), over n. The sum is exact enough even where
    one weight is 2^53 times the rest (math.fsum of the double-double sum and the
    weights). The weights are |f/p|, so the samples must have one sign: a trial whose
    |sum f/p| and sum |f/p| (``s1``, the first diagnostic channel) differ by more than
    :data:`SIGN_RTOL` (relative) raises McqclValueError; one without its tail or with a
    sum that is not finite has estimate NaN."""
    total = np.asarray(total, dtype=np.float64)
    out = np.full(total.shape, np.nan)
    for t in range(len(total)):
        if tails is None or not np.isfinite(total[t]):
            continue
        if not abs(abs(total[t]) - s1[t]) <= SIGN_RTOL * s1[t]:
            raise McqclValueError(
                f"smooth: psis needs samples f/p of one sign (it smooths the weights "
                f"|f/p|), but at N = {n} trial {t} has sum f/p = {total[t]:.6g} and sum "
                f"|f/p| = {s1[t]:.6g}; drop smooth: psis for a signed integrand")
        raw, smoothed = psis_tail(tails[t], n)
        sign = 1.0 if total[t] >= 0 else -1.0
        out[t] = math.fsum([float(total[t]), float(residual[t]), *(-sign * raw),
                            *(sign * smoothed)]) / n
    return out
