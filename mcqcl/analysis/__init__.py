"""Statistics on the trials table.

This module has one responsibility: turning the raw *trials* table into
statistics -- per-cell summaries, convergence slopes with confidence
intervals, accuracy-versus-time estimates and checks of stated
expectations.  It is pure pandas / numpy / scipy and knows nothing about
OpenCL.

Data flow
---------
The trials table is produced by the engine / runner (one row per
cell x N x trial, columns ``sampler, randomize, integrand, d, n, trial,
estimate, exact, error, seconds``).  The frames returned here are consumed
by the report (tables and plots) and by the check step (pass / fail of
expected convergence rates).

A *cell* is identified by :data:`CELL_KEYS`; every public function accepts
``cell_keys`` to add columns (e.g. ``CELL_KEYS + ["estimator"]``).  Only the
keys actually present in the frame are used.
"""

from __future__ import annotations

import math
import zlib
from typing import Iterable, Sequence

import numpy as np
import pandas as pd
from scipy import stats

from .. import weights
from ..metropolis import COLUMNS as CHAIN_COLUMNS
from ..weights import COLUMNS as WEIGHT_COLUMNS
from .theory import theory_rate

__all__ = [
    "CELL_KEYS",
    "summarize",
    "fit_slopes",
    "theory_rate",
    "efficiency",
    "accuracy_vs_time",
    "check_expectations",
    "crossover",
]

#: Columns identifying a cell of the convergence study.
CELL_KEYS: list[str] = ["sampler", "randomize", "integrand", "d"]

ROUNDING_FLOOR = 32 * np.finfo(float).eps
"""Relative error below which an estimate is at double rounding: excluded from fits."""

HEAVY_TAIL_MIN_TRIALS = 16
"""Fewest trials at an N for the heavy-tail test (below it ``heavy_tail`` is NA: with
8 Gaussian-calibrated trials the kurtosis test has almost no power)."""

HEAVY_TAIL_ALPHA = 1e-3
"""False-alarm level of the heavy-tail test under Gaussian errors: per (cell, N) in
:func:`summarize`, per fitted window (Bonferroni over its N) in :func:`fit_slopes`."""

MIN_FIT_POINTS = 3
"""Fewest usable N for a slope: a line through two points tests nothing."""

SHAPE_TOL = 0.25
"""Change of the log-log slope between the lower and upper halves of a fit window
that counts as curvature (pre-asymptotic window or plateau), when also significant."""

SHAPE_LEVEL = 0.99
"""Confidence at which that change must be significant (bootstrap or quadratic t test)."""

PLATEAU_SLOPE = -0.1
"""An upper-half slope above this is a plateau: the error has stopped decreasing."""

#: ``status`` values of :func:`fit_slopes`; only ``ok``, ``pre_asymptotic`` and
#: ``heavy_tail`` come with a slope.
FIT_STATUSES = ("ok", "heavy_tail", "pre_asymptotic", "plateau", "zero_error",
                "rounding_floor", "non_finite", "nan_error", "insufficient", "below_theory",
                "unreliable_weights")
"""``below_theory`` (set by :func:`flag_below_theory` once the theory rate is known, also
with a slope): a straight-line fit whose whole interval is slower than theory.
``unreliable_weights``: most trials' Pareto k-hat above 0.7 (over any other status)."""

_SUMMARY_COLUMNS = [
    "n", "trials", "exact", "mean", "bias", "std", "rmse", "rmse_se",
    "rel_rmse", "abs_error_median", "seconds_per_trial", "samples_per_second",
    # robust statistics and the heavy-tail test (added; earlier columns unchanged)
    "abs_error_q25", "abs_error_q75", "abs_error_q90", "abs_error_max",
    "error_kurtosis", "tail_z", "heavy_tail",
    # importance-weight diagnostics (medians over the trials; NaN if unweighted)
    *WEIGHT_COLUMNS,
    # Metropolis chains (medians over the trials; NaN for other estimators, and the
    # acceptance rate of a rejection warp)
    "acceptance_rate", *CHAIN_COLUMNS,
]
_SLOPE_COLUMNS = [
    "slope", "intercept", "ci_low", "ci_high", "r2", "n_lo", "n_hi",
    "n_points", "method", "note",
    # added; earlier columns unchanged
    "status", "heavy_tail", "slope_median",
    # Metropolis chains: medians over the trials at the window's largest N (else NaN)
    "acceptance_rate", "chain_iat",
]
_ACCURACY_COLUMNS = [
    "target_rmse", "n_needed", "seconds_needed", "extrapolated", "note",
    # added; earlier columns unchanged
    "target_kind", "target", "upper_bound",
]


# ----------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------
def _keys(frame: pd.DataFrame, cell_keys: Sequence[str] | None) -> list[str]:
    """Cell key columns requested (default :data:`CELL_KEYS`) present in `frame`."""
    wanted = CELL_KEYS if cell_keys is None else list(cell_keys)
    seen: list[str] = []
    for k in wanted:
        if k in frame.columns and k not in seen:
            seen.append(k)
    return seen


def _group_moments(x: np.ndarray, codes: np.ndarray, counts: np.ndarray):
    """Per-group mean and sample variance (ddof=1) by the corrected two-pass method.

    The mean is subtracted first; the (tiny) residual sum of deviations
    corrects for rounding in the mean (Chan, Golub & LeVeque).  The variance
    is NaN for groups of one element.
    """
    ng = counts.size
    cnt = counts.astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.bincount(codes, weights=x, minlength=ng) / cnt
        dev = x - mean[codes]
        s1 = np.bincount(codes, weights=dev, minlength=ng)
        s2 = np.bincount(codes, weights=dev * dev, minlength=ng)
        var = (s2 - s1 * s1 / cnt) / (cnt - 1.0)
    var = np.where(counts > 1, np.maximum(var, 0.0), np.nan)
    return mean, var


def _group_kurtosis(x: np.ndarray, codes: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Per-group sample kurtosis b2 = m4 / m2^2 about the group mean (3 for a Gaussian).

    Central moments from deviations about the two-pass mean, never from raw power
    sums (E x^4 - 4 E x E x^3 + ... cancels catastrophically under a large offset).
    NaN for groups under 4 elements, a zero second moment or non-finite values.
    """
    ng = counts.size
    cnt = counts.astype(float)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        mean = np.bincount(codes, weights=x, minlength=ng) / cnt
        dev = x - mean[codes]
        mean_dev = np.bincount(codes, weights=dev, minlength=ng) / cnt
        dev = dev - mean_dev[codes]                     # corrected two-pass
        d2 = dev * dev
        m2 = np.bincount(codes, weights=d2, minlength=ng) / cnt
        m4 = np.bincount(codes, weights=d2 * d2, minlength=ng) / cnt
        b2 = m4 / (m2 * m2)
    return np.where((counts >= 4) & np.isfinite(b2) & (m2 > 0), b2, np.nan)


def _kurtosis_z(b2, n):
    """Anscombe & Glynn (1983) normal score of the sample kurtosis b2 of n Gaussian
    values (the transformation of ``scipy.stats.kurtosistest``), vectorized; large
    positive z means heavier tails than a Gaussian. NaN where n < 5 or b2 is NaN."""
    b2 = np.asarray(b2, dtype=float)
    n = np.asarray(n, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        e = 3.0 * (n - 1) / (n + 1)
        var_b2 = 24.0 * n * (n - 2) * (n - 3) / ((n + 1) ** 2 * (n + 3) * (n + 5))
        x = (b2 - e) / np.sqrt(var_b2)
        sb1 = (6.0 * (n * n - 5 * n + 2) / ((n + 7) * (n + 9))
               * np.sqrt(6.0 * (n + 3) * (n + 5) / (n * (n - 2) * (n - 3))))
        a = 6.0 + 8.0 / sb1 * (2.0 / sb1 + np.sqrt(1.0 + 4.0 / sb1 ** 2))
        t1 = 1.0 - 2.0 / (9.0 * a)
        den = 1.0 + x * np.sqrt(2.0 / (a - 4.0))
        t2 = np.sign(den) * np.cbrt((1.0 - 2.0 / a) / np.abs(den))
        z = (t1 - t2) / np.sqrt(2.0 / (9.0 * a))
    return np.where((n >= 5) & np.isfinite(z), z, np.nan)


def _tail_z_threshold(tests: int = 1) -> float:
    """One-sided normal quantile of the heavy-tail test at level HEAVY_TAIL_ALPHA / tests."""
    return float(stats.norm.isf(HEAVY_TAIL_ALPHA / max(int(tests), 1)))


def _cell_seed(seed: int, key: tuple) -> np.random.Generator:
    """Generator for one cell, depending only on `seed` and the cell key.

    This makes a cell's bootstrap interval independent of which other cells
    happen to be in the frame.
    """
    h = zlib.crc32(repr(tuple(str(v) for v in key)).encode())
    return np.random.default_rng(np.random.SeedSequence([int(seed), h]))


def _as_tuple(key) -> tuple:
    return key if isinstance(key, tuple) else (key,)


# ----------------------------------------------------------------------------
# summarize
# ----------------------------------------------------------------------------
def summarize(trials: pd.DataFrame, cell_keys: Sequence[str] | None = None) -> pd.DataFrame:
    """Per cell x N statistics of the trials table.

    Parameters
    ----------
    trials : pandas.DataFrame
        Trials table with at least ``n, estimate`` and ``exact`` or
        ``error`` (``error`` is computed as ``estimate - exact`` when
        missing).  ``seconds`` is optional (NaN timings when missing).
    cell_keys : sequence of str, optional
        Cell key columns (default :data:`CELL_KEYS`); only those present
        are used.

    Returns
    -------
    pandas.DataFrame
        One row per cell x ``n`` with the key columns and ``n, trials,
        exact, mean, bias, std, rmse, rmse_se, rel_rmse, abs_error_median,
        seconds_per_trial, samples_per_second, abs_error_q25, abs_error_q75,
        abs_error_q90, abs_error_max, error_kurtosis, tail_z, heavy_tail``.

    Notes
    -----
    * ``std`` is the sample standard deviation (ddof=1) of the estimates,
      computed by a (corrected) two-pass algorithm, so values like
      ``1e9 + small noise`` do not cancel.  NaN for a single trial.
    * ``rmse = sqrt(mean(error**2))``; ``rmse_se`` is its delta-method
      standard error ``se(MSE) / (2 RMSE)`` with
      ``se(MSE) = std(error**2, ddof=1) / sqrt(T)`` (NaN for T = 1).
    * ``rel_rmse = rmse / |exact|`` (NaN where exact is 0 or NaN).
    * Robust statistics: ``abs_error_q25, abs_error_q75, abs_error_q90`` (quantiles of
      |error|, linear interpolation as ``numpy.quantile``), ``abs_error_max``.
    * Heavy tails: ``error_kurtosis`` is the sample kurtosis m4/m2^2 of the errors about
      their mean (two-pass; 3 for Gaussian errors), ``tail_z`` its Anscombe-Glynn
      normal score, and ``heavy_tail`` is True when ``tail_z`` exceeds the one-sided
      normal quantile at :data:`HEAVY_TAIL_ALPHA` (3.09): a false alarm rate of 0.1%
      per (cell, N) under Gaussian errors. NA (not tested) with fewer than
      :data:`HEAVY_TAIL_MIN_TRIALS` trials, zero spread, non-finite errors or an RMSE
      at the rounding floor. Heavy tails (infinite-variance integrands, linearly
      scrambled nets with rare bad replicates) make the RMSE and its slope follow a
      few replicates: read the median and quantiles instead.
    """
    keys = _keys(trials, cell_keys)
    out_cols = keys + _SUMMARY_COLUMNS
    if len(trials) == 0:
        return pd.DataFrame(columns=out_cols)
    df = trials
    est = df["estimate"].to_numpy(dtype=float)
    exact_col = df["exact"].to_numpy(dtype=float) if "exact" in df else np.full(len(df), np.nan)
    if "error" in df:
        err = df["error"].to_numpy(dtype=float)
    else:
        err = est - exact_col
    secs = df["seconds"].to_numpy(dtype=float) if "seconds" in df else np.full(len(df), np.nan)

    by = keys + ["n"]
    g = df.groupby(by, sort=True, dropna=False)
    codes = g.ngroup().to_numpy()
    size = g.size()
    counts = size.to_numpy()
    out = size.reset_index()[by]

    mean, var = _group_moments(est, codes, counts)
    with np.errstate(over="ignore"):   # an infinite square is the right answer
        sq = err * err
    mse, var_sq = _group_moments(sq, codes, counts)
    # exact: first non-NaN value of the group
    exact = (
        pd.Series(exact_col, index=df.index).groupby(codes).first()
        .reindex(range(counts.size)).to_numpy(dtype=float)
    )
    abs_g = pd.Series(np.abs(err), index=df.index).groupby(codes)
    abs_med = abs_g.median().reindex(range(counts.size)).to_numpy(dtype=float)
    abs_q = {q: abs_g.quantile(q).reindex(range(counts.size)).to_numpy(dtype=float)
             for q in (0.25, 0.75, 0.90)}
    abs_max = abs_g.max().reindex(range(counts.size)).to_numpy(dtype=float)
    kurt = _group_kurtosis(err, codes, counts)
    tail_z = _kurtosis_z(kurt, counts)
    sec_mean = (
        pd.Series(secs, index=df.index).groupby(codes).mean()
        .reindex(range(counts.size)).to_numpy(dtype=float)
    )
    n = out["n"].to_numpy(dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        rmse = np.sqrt(mse)
        se_mse = np.sqrt(var_sq) / np.sqrt(counts)
        rmse_se = np.where(rmse > 0, se_mse / (2.0 * rmse), np.nan)
        rmse_se = np.where(counts > 1, rmse_se, np.nan)
        aex = np.abs(exact)
        rel = np.where((aex > 0) & np.isfinite(aex), rmse / aex, np.nan)
        sps = n / sec_mean

    out["trials"] = counts.astype(int)
    out["exact"] = exact
    out["mean"] = mean
    out["bias"] = mean - exact
    out["std"] = np.sqrt(var)
    out["rmse"] = rmse
    out["rmse_se"] = rmse_se
    out["rel_rmse"] = rel
    out["abs_error_median"] = abs_med
    out["seconds_per_trial"] = sec_mean
    out["samples_per_second"] = sps
    out["abs_error_q25"] = abs_q[0.25]
    out["abs_error_q75"] = abs_q[0.75]
    out["abs_error_q90"] = abs_q[0.90]
    out["abs_error_max"] = abs_max
    out["error_kurtosis"] = kurt
    with np.errstate(invalid="ignore"):
        at_floor = rmse <= ROUNDING_FLOOR * np.where(np.isfinite(aex), aex, 0.0)
    testable = (counts >= HEAVY_TAIL_MIN_TRIALS) & np.isfinite(tail_z) & ~at_floor
    out["tail_z"] = np.where(testable, tail_z, np.nan)
    flag = pd.array(tail_z > _tail_z_threshold(), dtype="boolean")
    flag[~testable] = pd.NA
    out["heavy_tail"] = flag
    for col in (*WEIGHT_COLUMNS, "acceptance_rate", *CHAIN_COLUMNS):
        vals = df[col].to_numpy(dtype=float) if col in df else np.full(len(df), np.nan)
        out[col] = (pd.Series(vals, index=df.index).groupby(codes).median()
                    .reindex(range(counts.size)).to_numpy(dtype=float))
    return out[out_cols]


# ----------------------------------------------------------------------------
# fit_slopes
# ----------------------------------------------------------------------------
def _ols(x: np.ndarray, y: np.ndarray):
    """Slope, intercept and r^2 of y on x (own closed form, no warnings)."""
    xm, ym = x.mean(), y.mean()
    xc, yc = x - xm, y - ym
    sxx = float(xc @ xc)
    slope = float(xc @ yc) / sxx
    intercept = ym - slope * xm
    res = yc - slope * xc
    ss_res, ss_tot = float(res @ res), float(yc @ yc)
    if ss_tot > 0:
        r2 = 1.0 - ss_res / ss_tot
    else:
        r2 = 1.0 if ss_res == 0 else math.nan
    return slope, intercept, r2


def fit_slopes(
    trials: pd.DataFrame,
    *,
    n_min: float | None = None,
    n_max: float | None = None,
    cell_keys: Sequence[str] | None = None,
    n_boot: int = 1000,
    seed: int = 0,
    confidence: float = 0.95,
    on_cell=None,
) -> pd.DataFrame:
    """Convergence slope of log(RMSE) on log(N) per cell, with a confidence interval.

    Parameters
    ----------
    trials : pandas.DataFrame
        Trials table (needs ``n`` and ``error``).
    n_min, n_max : float, optional
        Fit window ``n_min <= N <= n_max`` (unbounded when None).
    cell_keys : sequence of str, optional
        Cell key columns (default :data:`CELL_KEYS`).
    n_boot : int
        Bootstrap replicates.
    seed : int
        Seed of the numpy Generator used for the bootstrap.  Each cell gets
        its own stream derived from ``seed`` and the cell key, so results
        are reproducible and do not depend on the other cells present.
    confidence : float
        Confidence level of the interval, in (0, 1).
    on_cell : callable, optional
        Called as ``on_cell(done, total)`` before each cell's fit and once at the end
        (a progress line); the results do not depend on it.

    Returns
    -------
    pandas.DataFrame
        One row per cell: key columns and ``slope, intercept, ci_low,
        ci_high, r2, n_lo, n_hi, n_points, method, note, status, heavy_tail,
        slope_median``.  ``intercept``
        and ``r2`` refer to the fit in natural logs; ``n_lo``/``n_hi`` are
        the smallest/largest N used.

    Notes
    -----
    ``method`` is

    * ``"bootstrap"`` -- some N has >= 2 trials: trial indices are
      resampled with replacement independently at each N, the RMSE is
      recomputed at every N and the line refitted (all replicates at once);
      the interval is the percentile interval.  If some N hold a single
      trial they contribute no resampling variability (said in ``note``).
    * ``"ols"`` -- every N has exactly one trial (deterministic cell):
      log|error| is fitted and the interval is the t interval of the OLS
      slope (``scipy.stats.linregress`` stderr, n_points - 2 dof).
    * ``"insufficient"`` -- fewer than :data:`MIN_FIT_POINTS` usable N in the
      window (NaN slope).

    N where the RMSE is 0 (exact hits), at the rounding floor, infinite (a
    singular point was sampled) or NaN (unknown exact value) are dropped and
    listed in ``note``.

    ``status`` says whether the number can be trusted (one of
    :data:`FIT_STATUSES`):

    * ``"ok"``; ``"heavy_tail"`` -- the fit is a line, but the replicate errors at
      some N of the window are heavy-tailed (below); ``"pre_asymptotic"`` -- the
      local slope changes across the window: the slopes of its lower and upper
      halves differ by at least :data:`SHAPE_TOL`, significantly at
      :data:`SHAPE_LEVEL` (share of bootstrap replicates on the same side; for a
      deterministic cell the t test of the quadratic term of a quadratic fit, >= 4
      points).  These three keep their slope; the note gives the two half slopes.
    * ``"plateau"`` -- the upper half's slope is above :data:`PLATEAU_SLOPE` and
      the whole window's slope too, or the flattening is significant as above: the
      error has stopped decreasing (a bias, a wrong exact value, a precision
      floor).  The slope is refused (NaN): a line through a plateau is a number
      that lies.
    * No slope (NaN, method ``"insufficient"``): ``"zero_error"`` -- the error is
      exactly zero at every N (an exact estimate: there is no rate to fit);
      ``"rounding_floor"`` -- zero or at the rounding floor everywhere;
      ``"non_finite"`` -- infinite errors leave too few N; ``"nan_error"`` -- NaN
      errors do; ``"insufficient"`` -- too few N otherwise.

    ``heavy_tail`` (NA when no N of the window has :data:`HEAVY_TAIL_MIN_TRIALS`
    trials) is True when the Anscombe-Glynn kurtosis score of some usable N exceeds
    the one-sided normal quantile at ``HEAVY_TAIL_ALPHA / k`` (Bonferroni over the k
    tested N): at most a 0.1% false alarm per window under Gaussian errors.
    ``slope_median`` is the OLS slope of log(median |error|) on log N over the same
    N (where the median is positive), the robust rate: under heavy tails the RMSE
    follows a few replicates and its slope can be far from the typical error's.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if int(n_boot) < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot!r}")
    n_boot = int(n_boot)
    keys = _keys(trials, cell_keys)
    out_cols = keys + _SLOPE_COLUMNS
    df = trials
    if n_min is not None:
        df = df[df["n"] >= n_min]
    if n_max is not None:
        df = df[df["n"] <= n_max]
    alpha = 1.0 - confidence
    q_lo, q_hi = alpha / 2.0, 1.0 - alpha / 2.0

    rows = []
    if len(trials) == 0:
        return pd.DataFrame(columns=out_cols)
    # iterate over all cells of the *unfiltered* table so cells with no N in
    # the window still get an "insufficient" row
    all_cells = trials.groupby(keys, sort=True, dropna=False).size().index if keys else [()]
    if keys:
        groups = {(_as_tuple(k)): sub for k, sub in df.groupby(keys, sort=True, dropna=False)}
    else:
        groups = {(): df}
    # groupby on NaN keys: match by string form to be robust to NaN != NaN
    groups_by_str = {tuple(map(str, k)): v for k, v in groups.items()}

    for done, key in enumerate(all_cells):
        if on_cell is not None:
            on_cell(done, len(all_cells))
        key = _as_tuple(key) if keys else ()
        sub = groups_by_str.get(tuple(map(str, key)))
        row = dict(zip(keys, key))
        row.update(slope=np.nan, intercept=np.nan, ci_low=np.nan, ci_high=np.nan,
                   r2=np.nan, n_lo=np.nan, n_hi=np.nan, n_points=0,
                   method="insufficient", note="", status="insufficient",
                   heavy_tail=pd.NA, slope_median=np.nan, acceptance_rate=np.nan,
                   chain_iat=np.nan)
        rows.append(_fit_cell(row, sub, key, n_boot=n_boot, seed=seed, q_lo=q_lo,
                              q_hi=q_hi))

    if on_cell is not None:
        on_cell(len(all_cells), len(all_cells))
    out = pd.DataFrame(rows, columns=out_cols)
    out["heavy_tail"] = out["heavy_tail"].astype("boolean")
    return out



def _fit_cell(row: dict, sub, key: tuple, *, n_boot: int, seed: int, q_lo: float,
              q_hi: float) -> dict:
    """One cell's row of :func:`fit_slopes`: ``row`` holds its keys and the defaults of
    a cell without a fit; ``sub`` its trials in the fit window (None: none)."""
    notes: list[str] = []
    if sub is None or len(sub) == 0:
        row["note"] = "no N in window"
        return row
    top = sub[sub["n"] == sub["n"].max()]
    for col in ("acceptance_rate", "chain_iat"):
        if col in top:
            v = top[col].to_numpy(dtype=float)
            row[col] = float(np.nanmedian(v)) if np.isfinite(v).any() else np.nan
    nn = sub["n"].to_numpy()
    err = sub["error"].to_numpy(dtype=float)
    order = np.argsort(nn, kind="stable")
    nn, err = nn[order], err[order]
    uniq, start, cnt = np.unique(nn, return_index=True, return_counts=True)
    err_list = [err[s:s + c] for s, c in zip(start, cnt)]
    with np.errstate(over="ignore", invalid="ignore"):
        sq_list = [e * e for e in err_list]
        mse = np.array([q.mean() for q in sq_list])
    nan_n = [int(u) for u, m in zip(uniq, mse) if np.isnan(m)]
    inf_n = [int(u) for u, m in zip(uniq, mse) if np.isinf(m)]
    zero_n = [int(u) for u, m in zip(uniq, mse) if m == 0]
    # Errors at the level of double rounding measure arithmetic, not convergence
    # (spectral rules and exact designs reach them): a fit through them would lie.
    exact_abs = float(np.nanmax(np.abs(sub["exact"].to_numpy(dtype=float)))) \
        if "exact" in sub and np.isfinite(sub["exact"].to_numpy(dtype=float)).any() else 0.0
    floor = ROUNDING_FLOOR * exact_abs
    floor_n = [int(u) for u, m in zip(uniq, mse)
               if 0 < m < np.inf and np.sqrt(m) <= floor]
    use = np.isfinite(mse) & (mse > 0) & (np.sqrt(mse) > floor)
    if zero_n:
        notes.append(f"dropped N with zero RMSE: {zero_n}")
    if floor_n:
        notes.append(f"dropped N at the rounding floor (RMSE <= {ROUNDING_FLOOR:.0e} |I|): "
                     f"{floor_n}")
    if inf_n:
        notes.append(f"dropped N with infinite error (a singular point sampled?): {inf_n}")
    if nan_n:
        notes.append(f"dropped N with NaN error (exact unknown?): {nan_n}")
    k_use = int(use.sum())
    row["n_points"] = k_use
    if k_use < MIN_FIT_POINTS:
        n_win = uniq.size
        if len(zero_n) == n_win:
            row["status"] = "zero_error"
            notes.append("the error is exactly zero at every N: the estimate is exact, "
                         "there is no rate to fit")
        elif len(zero_n) + len(floor_n) == n_win:
            row["status"] = "rounding_floor"
            notes.append("the error is at the rounding floor at every N: exact to "
                         "rounding, there is no rate to fit")
        elif inf_n:
            row["status"] = "non_finite"
        elif nan_n:
            row["status"] = "nan_error"
        notes.append(f"fewer than {MIN_FIT_POINTS} usable N: no slope")
        _weights_status(row, sub, notes)
        row["note"] = "; ".join(notes)
        return row
    n_used = uniq[use]
    x = np.log(n_used.astype(float))
    y = 0.5 * np.log(mse[use])
    cnt_use = cnt[use]
    sq_use = [q for q, u in zip(sq_list, use) if u]
    err_use = [e for e, u in zip(err_list, use) if u]
    slope, intercept, r2 = _ols(x, y)
    row.update(slope=slope, intercept=intercept, r2=r2,
               n_lo=n_used.min(), n_hi=n_used.max())

    # the robust rate: median |error|
    med = np.array([np.median(np.abs(e)) for e in err_use])
    pos = med > 0
    if int(pos.sum()) >= MIN_FIT_POINTS:
        row["slope_median"] = _ols(x[pos], np.log(med[pos]))[0]
    if not pos.all():
        notes.append(f"slope_median: dropped N with zero median |error|: "
                     f"{[int(u) for u in n_used[~pos]]}")

    # heavy tails: kurtosis of the errors at each usable N
    codes = np.repeat(np.arange(k_use), cnt_use)
    z = _kurtosis_z(_group_kurtosis(np.concatenate(err_use), codes, cnt_use), cnt_use)
    testable = (cnt_use >= HEAVY_TAIL_MIN_TRIALS) & np.isfinite(z)
    heavy = False
    if testable.any():
        thr = _tail_z_threshold(int(testable.sum()))
        flagged = testable & (np.nan_to_num(z, nan=-np.inf) > thr)
        heavy = bool(flagged.any())
        row["heavy_tail"] = heavy
        if heavy:
            notes.append(
                f"heavy-tailed errors at N = {[int(u) for u in n_used[flagged]]} "
                f"(kurtosis z > {thr:.2f}): the RMSE follows a few trials; "
                f"slope_median = {row['slope_median']:.3f}")

    # the two halves of the window, for curvature and plateaus
    h = (k_use + 1) // 2
    lo_half, hi_half = slice(0, h), slice(k_use - h, k_use)

    def half_slopes(yy):
        out = []
        for part in (lo_half, hi_half):
            xc = x[part] - x[part].mean()
            yc = yy[..., part] - yy[..., part].mean(axis=-1, keepdims=True)
            out.append(yc @ xc / float(xc @ xc))
        return out

    # the curve whose shape is judged: log RMSE, or log median |error| under heavy
    # tails (where the RMSE follows a few trials)
    robust_shape = heavy and bool(pos.all())
    curve = np.log(med) if robust_shape else y
    curve_slope = row["slope_median"] if robust_shape else slope
    s_lo, s_hi = (float(v) for v in half_slopes(curve))
    change = s_hi - s_lo
    shape_sig: bool | None = None          # None: not testable

    if cnt_use.max() == 1:
        # deterministic cell: log|error| (== log RMSE for one trial)
        row["method"] = "ols"
        lr = stats.linregress(x, y)
        t = stats.t.ppf(q_hi, k_use - 2)
        row["ci_low"] = slope - t * lr.stderr
        row["ci_high"] = slope + t * lr.stderr
        if k_use >= 4:
            xc = x - x.mean()
            design = np.column_stack([np.ones_like(xc), xc, xc * xc])
            coef, *_ = np.linalg.lstsq(design, y, rcond=None)
            res = y - design @ coef
            dof = k_use - 3
            s2 = float(res @ res) / dof
            cov = s2 * np.linalg.inv(design.T @ design)
            se_c = math.sqrt(max(cov[2, 2], 0.0))
            if se_c > 0:
                p = 2.0 * stats.t.sf(abs(coef[2]) / se_c, dof)
                shape_sig = bool(p < 1.0 - SHAPE_LEVEL)
            else:
                shape_sig = bool(abs(coef[2]) > 1e-9)   # exact data: any curvature
    else:
        row["method"] = "bootstrap"
        if cnt_use.min() == 1:
            notes.append("some N have a single trial (no resampling variability)")
        rng = _cell_seed(seed, key)
        yb = np.empty((n_boot, k_use))
        mb = np.empty((n_boot, k_use)) if heavy else None
        for j, q in enumerate(sq_use):
            t_j = q.size
            if t_j == 1:
                yb[:, j] = q[0]
                if heavy:
                    mb[:, j] = med[j]
            else:
                idx = rng.integers(0, t_j, size=(n_boot, t_j))
                yb[:, j] = q[idx].mean(axis=1)
                if heavy:
                    mb[:, j] = np.median(np.abs(err_use[j])[idx], axis=1)
        with np.errstate(divide="ignore"):
            yb = 0.5 * np.log(yb)
        ok = np.all(np.isfinite(yb), axis=1)
        n_ok = int(ok.sum())
        if n_ok < n_boot:
            notes.append(f"{n_boot - n_ok} bootstrap replicates with zero RMSE dropped")
        if n_ok >= 2:
            xc = x - x.mean()
            sb = (yb[ok] - yb[ok].mean(axis=1, keepdims=True)) @ xc / float(xc @ xc)
            lo, hi = np.quantile(sb, [q_lo, q_hi])
            row["ci_low"], row["ci_high"] = float(lo), float(hi)
        # Under heavy tails the RMSE curve follows a few trials, so the shape of the
        # window is judged on the median |error| curve (bootstrapped alike).
        if robust_shape:
            with np.errstate(divide="ignore"):
                reps = np.log(mb)
            reps = reps[np.all(np.isfinite(reps), axis=1)]
        else:
            reps = yb[ok]
        if len(reps) >= 2:
            b_lo, b_hi = half_slopes(reps)
            if change != 0:
                shape_sig = bool(np.mean((b_hi - b_lo) * np.sign(change) > 0)
                                 >= SHAPE_LEVEL)
            else:
                shape_sig = False

    curved = bool(shape_sig) and abs(change) >= SHAPE_TOL
    halves = (f"{'median |error|' if robust_shape else 'RMSE'} slope {s_lo:+.2f} over "
              f"N = {int(n_used[lo_half][0])}..{int(n_used[lo_half][-1])}, {s_hi:+.2f} "
              f"over N = {int(n_used[hi_half][0])}..{int(n_used[hi_half][-1])}")
    if s_hi > PLATEAU_SLOPE and (curve_slope > PLATEAU_SLOPE or (curved and change > 0)):
        row["status"] = "plateau"
        notes.append(f"plateau: the error stops decreasing ({halves}): a bias, a wrong "
                     "exact value or a precision floor; slope refused")
        row.update(slope=np.nan, intercept=np.nan, ci_low=np.nan, ci_high=np.nan,
                   r2=np.nan)
    elif curved:
        row["status"] = "pre_asymptotic"
        notes.append(f"pre-asymptotic window: the local slope changes ({halves}); "
                     "a larger fit.n_min may reach the asymptotic rate")
    elif heavy:
        row["status"] = "heavy_tail"
    else:
        row["status"] = "ok"
    if shape_sig is None and row["method"] == "ols":
        notes.append("window shape not tested (fewer than 4 points, one trial)")
    _weights_status(row, sub, notes)
    row["note"] = "; ".join(notes)
    return row


def _weights_status(row: dict, sub: pd.DataFrame, notes: list[str]) -> None:
    """Status ``unreliable_weights`` (over any other; the slope, if any, is kept) when
    most trials at the window's largest N have a Pareto k-hat above 0.7."""
    if "weight_khat" not in sub:
        return
    top = sub[sub["n"] == sub["n"].max()]
    k = top["weight_khat"].to_numpy(dtype=float)
    if not weights.unreliable(k):
        return
    notes.append(f"unreliable importance weights (was {row['status']}): Pareto k-hat "
                 f"{float(np.nanmedian(k)):.2f} > {weights.KHAT_UNRELIABLE} in "
                 f"{int(np.sum(k > weights.KHAT_UNRELIABLE))} of {k.size} trials at "
                 f"N = {int(top['n'].iloc[0])}; {weights.ADVICE}")
    row["status"] = "unreliable_weights"


# ----------------------------------------------------------------------------
# where theory and measurement part
# ----------------------------------------------------------------------------
THEORY_TOL = 0.1
"""The least gap between a measured slope and its theory rate that counts as
``below_theory`` (besides the interval excluding the rate): the rates are asymptotic, and
their log factors ((log N)^d of QMC, (log N)^((d-1)/2) of scrambled nets) make a
measured slope a few hundredths shallower over any finite window."""


def flag_below_theory(slopes: pd.DataFrame, tol: float = THEORY_TOL) -> pd.DataFrame:
    """Where theory and measurement part: add ``theory_gap`` (measured slope minus the
    rate it is compared with; > 0 is slower than theory) and set ``status`` to
    ``below_theory`` for an ``ok`` or ``heavy_tail`` fit whose 95% interval lies entirely
    on the slow side of that rate (``ci_low`` above it) by at least ``tol`` in the slope
    (:data:`THEORY_TOL`). The rate is ``window_slope``
    where a tensor rule's model gives one for the fit window, else ``theory_slope``. A
    ``pre_asymptotic`` fit keeps its status (the data show the curvature; a larger
    ``fit.n_min`` may reach the rate) and gets the gap too. The note says the gap."""
    out = slopes.copy()
    if out.empty or "theory_slope" not in out.columns:
        out["theory_gap"] = pd.Series(dtype=float)
        return out
    ref = out["theory_slope"].to_numpy(dtype=float)
    if "window_slope" in out.columns:
        ws = out["window_slope"].to_numpy(dtype=float)
        ref = np.where(np.isfinite(ws), ws, ref)
    slope = out["slope"].to_numpy(dtype=float)
    lo = out["ci_low"].to_numpy(dtype=float)
    with np.errstate(invalid="ignore"):
        gap = slope - ref
        slow = np.isfinite(lo) & np.isfinite(ref) & (lo > ref) & (gap >= tol)
    out["theory_gap"] = np.where(np.isfinite(gap), gap, np.nan)
    for i in np.nonzero(slow)[0]:
        idx = out.index[i]
        status = out.at[idx, "status"]
        if status in ("ok", "heavy_tail", "pre_asymptotic"):
            note = out.at[idx, "note"]
            note = note if isinstance(note, str) else ""
            text = (f"below theory: slope {slope[i]:+.2f} (95% CI from {lo[i]:+.2f}) "
                    f"against {ref[i]:+.2f}, gap {gap[i]:+.2f}")
            out.at[idx, "note"] = "; ".join(x for x in (note, text) if x)
            if status != "pre_asymptotic":
                out.at[idx, "status"] = "below_theory"
    return out


# ----------------------------------------------------------------------------
# efficiency and accuracy vs time
# ----------------------------------------------------------------------------
def efficiency(summary: pd.DataFrame) -> pd.DataFrame:
    """Add an ``efficiency`` column, 1 / (MSE x seconds_per_trial).

    Parameters
    ----------
    summary : pandas.DataFrame
        Output of :func:`summarize` (needs ``rmse, seconds_per_trial``).

    Returns
    -------
    pandas.DataFrame
        A copy of `summary` with ``efficiency`` (inf where MSE x time is 0).
    """
    out = summary.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        out["efficiency"] = 1.0 / (
            out["rmse"].to_numpy(dtype=float) ** 2 * out["seconds_per_trial"].to_numpy(dtype=float)
        )
    return out


def _loglog_at(x0, x1, y0, y1, x):
    """Interpolate y at x on the log-log segment (x0,y0)-(x1,y1)."""
    lx0, lx1 = math.log(x0), math.log(x1)
    w = (math.log(x) - lx0) / (lx1 - lx0)
    return math.exp(math.log(y0) + w * (math.log(y1) - math.log(y0)))


def _seconds_at(n, s, x) -> float:
    """seconds_per_trial at N = x: log-log interpolation, end-segment extrapolation.

    Beyond the largest measured N the end segment's log-log slope is used
    but at least 1: every further sample costs at least what it costs now
    (an end slope near 0, where launch overhead still dominates, would make
    a million times more samples free). Below the smallest, the first
    segment's slope, floored at 0 so time never decreases with N. With a
    single timing point time is taken proportional to N.
    """
    ok = np.isfinite(s) & (s > 0)
    n, s = n[ok], s[ok]
    if n.size == 0:
        return math.nan
    if n.size == 1:
        return float(s[0] * x / n[0])
    if x <= n[0]:
        i = 0
    elif x >= n[-1]:
        i = n.size - 2
    else:
        i = int(np.searchsorted(n, x, side="right")) - 1
        i = min(i, n.size - 2)
        return _loglog_at(n[i], n[i + 1], s[i], s[i + 1], x)
    b = (math.log(s[i + 1]) - math.log(s[i])) / (math.log(n[i + 1]) - math.log(n[i]))
    b = max(b, 0.0) if x <= n[0] else max(b, 1.0)
    j = 0 if x <= n[0] else n.size - 1
    return float(s[j] * (x / n[j]) ** b)


def accuracy_vs_time(
    summary: pd.DataFrame,
    slopes: pd.DataFrame,
    targets: Iterable[float] = (1e-2, 1e-3, 1e-4),
    cell_keys: Sequence[str] | None = None,
    relative_targets: Iterable[float] = (),
) -> pd.DataFrame:
    """Samples and seconds per trial needed to reach target RMSEs.

    Parameters
    ----------
    summary : pandas.DataFrame
        Output of :func:`summarize`.
    slopes : pandas.DataFrame
        Output of :func:`fit_slopes`; its ``slope`` is used to extrapolate.
    targets : iterable of float
        Target RMSE values (absolute).
    cell_keys : sequence of str, optional
        Cell key columns (default :data:`CELL_KEYS`).
    relative_targets : iterable of float
        Targets of the relative RMSE, RMSE / |exact| (a cell whose exact value is 0 or
        not finite gets a note instead).

    Returns
    -------
    pandas.DataFrame
        One row per cell x target: key columns, ``target_rmse, n_needed,
        seconds_needed, extrapolated, note, target_kind, target, upper_bound``:
        ``target_kind`` is ``absolute`` or ``relative``, ``target`` the value as given,
        ``target_rmse`` the RMSE it means for the cell (target x |exact| when relative).

    Notes
    -----
    ``n_needed`` is the first (smallest-N) crossing of the target by the
    measured RMSE curve, interpolated linearly in log N - log RMSE.  A target
    the smallest measured N already meets reads ``n_needed`` = that N and
    ``seconds_needed`` its seconds, with ``upper_bound`` True (what is known is
    "at most this"; fewer samples may do). A target below the RMSE at the
    largest N is extrapolated from that end point with the fitted slope, and
    ``extrapolated`` is True (NaN when the slope is missing or not negative).
    ``seconds_needed`` interpolates ``seconds_per_trial`` in log-log at
    ``n_needed`` (see :func:`_seconds_at` for the extrapolation rule).
    """
    keys = [k for k in _keys(summary, cell_keys)]
    out_cols = keys + _ACCURACY_COLUMNS
    wanted = [("absolute", float(t)) for t in targets] + \
        [("relative", float(t)) for t in relative_targets]
    if len(summary) == 0:
        return pd.DataFrame(columns=out_cols)
    skeys = [k for k in keys if k in slopes.columns]
    if "slope" in slopes.columns and len(slopes):
        merged = summary.merge(slopes[skeys + ["slope"]].drop_duplicates(skeys),
                               on=skeys, how="left") if skeys else summary.assign(
                                   slope=float(slopes["slope"].iloc[0]))
    else:
        merged = summary.assign(slope=np.nan)
    rows = []
    groups = merged.groupby(keys, sort=True, dropna=False) if keys else [((), merged)]
    for key, sub in groups:
        key = _as_tuple(key) if keys else ()
        sub = sub.sort_values("n")
        n_all = sub["n"].to_numpy(dtype=float)
        s_all = sub["seconds_per_trial"].to_numpy(dtype=float)
        r_all = sub["rmse"].to_numpy(dtype=float)
        slope = float(sub["slope"].iloc[0]) if "slope" in sub else math.nan
        exact = float(sub["exact"].iloc[0]) if "exact" in sub else math.nan
        ok = np.isfinite(r_all) & (r_all > 0)
        n, r = n_all[ok], r_all[ok]
        for kind, target in wanted:
            t = target if kind == "absolute" else target * abs(exact)
            row = dict(zip(keys, key))
            row.update(target_rmse=t, n_needed=np.nan, seconds_needed=np.nan,
                       extrapolated=False, note="", target_kind=kind, target=target,
                       upper_bound=False)
            if kind == "relative" and not (math.isfinite(t) and t > 0):
                row["target_rmse"] = np.nan
                row["note"] = "relative target needs a finite nonzero exact value"
                rows.append(row)
                continue
            zero = np.isfinite(r_all) & (r_all == 0)
            if n.size == 0 or (zero.any() and n_all[zero][0] <= (n[0] if n.size else np.inf)):
                if zero.any():   # zero error at the smallest N that has an RMSE
                    row.update(n_needed=n_all[zero][0], upper_bound=True,
                               note="zero error at the smallest N")
                    row["seconds_needed"] = _seconds_at(n_all, s_all, row["n_needed"])
                else:
                    row["note"] = "no positive finite RMSE"
                rows.append(row)
                continue
            hit = np.nonzero(r <= t)[0]
            if hit.size == 0:                # more accurate than measured
                row["extrapolated"] = True
                if np.isfinite(slope) and slope < 0:
                    row["n_needed"] = float(n[-1] * (t / r[-1]) ** (1.0 / slope))
                else:
                    row["note"] = "cannot extrapolate: slope missing or not negative"
            elif hit[0] == 0:                # met at the smallest N already
                row["n_needed"] = n[0]
                row["upper_bound"] = bool(r[0] < t)
                if row["upper_bound"]:
                    row["note"] = "met at the smallest measured N: at most this"
            else:
                i = hit[0]
                row["n_needed"] = _loglog_at(r[i - 1], r[i], n[i - 1], n[i], t) \
                    if r[i - 1] != r[i] else n[i]
            if np.isfinite(row["n_needed"]):
                row["seconds_needed"] = _seconds_at(n_all, s_all, row["n_needed"])
                nt = n_all[np.isfinite(s_all) & (s_all > 0)]
                if nt.size and not (nt[0] <= row["n_needed"] <= nt[-1]):
                    row["extrapolated"] = True
            rows.append(row)
    out = pd.DataFrame(rows, columns=out_cols)
    out["extrapolated"] = out["extrapolated"].astype(bool)
    out["upper_bound"] = out["upper_bound"].astype(bool)
    return out


# ----------------------------------------------------------------------------
# check_expectations
# ----------------------------------------------------------------------------
_CONDITIONS = ("slope", "slope_below", "slope_above", "heavy_tail", "status", "acceptance",
               "iat", "iat_inflation")
_RANGES = ("slope", "acceptance", "iat", "iat_inflation")
"""Conditions given as [lo, hi]."""
_CHAIN_VALUE = {"acceptance": "acceptance_rate", "iat": "chain_iat"}
"""Metropolis conditions on a slopes column (the median at the window's largest N)."""
_SELECTORS = tuple(CELL_KEYS)


def as_flag(v) -> bool | None:
    """A heavy_tail value as read from a frame or a CSV: True, False or None (NA)."""
    if v is None or v is pd.NA:
        return None
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, str):
        return {"true": True, "false": False}.get(v.strip().lower())
    try:
        return None if math.isnan(float(v)) else bool(v)
    except (TypeError, ValueError):
        return None


def _validate_expectation(i: int, e: dict, allowed_selectors: set[str]) -> tuple[str, object, bool]:
    if not isinstance(e, dict):
        raise ValueError(f"expectation {i}: must be a dict, got {type(e).__name__}")
    for k in e:
        if (k not in allowed_selectors and k not in _CONDITIONS and k != "use"
                and not (k == "baseline" and "iat_inflation" in e)):
            raise ValueError(f"expectation {i}: unknown key {k!r}")
    conds = [k for k in _CONDITIONS if k in e]
    if len(conds) == 0:
        raise ValueError(f"expectation {i}: needs exactly one condition of "
                         f"{', '.join(_CONDITIONS)}; none given")
    if len(conds) > 1:
        raise ValueError(f"expectation {i}: needs exactly one condition; got "
                         f"{', '.join(repr(c) for c in conds)}")
    c = conds[0]
    v = e[c]
    if c in _RANGES:
        try:
            lo, hi = (float(x) for x in v)
        except (TypeError, ValueError):
            raise ValueError(f"expectation {i}: {c!r} must be [lo, hi], got {v!r}") from None
        if not lo <= hi:
            raise ValueError(f"expectation {i}: {c!r} needs lo <= hi, got {v!r}")
        v = (lo, hi)
        if c == "iat_inflation" and not (isinstance(e.get("baseline"), dict) and e[
                "baseline"] and set(e["baseline"]) <= allowed_selectors):
            raise ValueError(f"expectation {i}: 'iat_inflation' needs 'baseline', a "
                             f"mapping of selectors ({', '.join(sorted(allowed_selectors))}) "
                             f"naming the one cell of independent sampling to compare with")
    elif c == "heavy_tail":
        if not isinstance(v, (bool, np.bool_)):
            raise ValueError(f"expectation {i}: 'heavy_tail' must be true or false, got {v!r}")
        v = bool(v)
    elif c == "status":
        v = [v] if isinstance(v, str) else v
        if not (isinstance(v, (list, tuple)) and v and all(isinstance(x, str) for x in v)):
            raise ValueError(f"expectation {i}: 'status' must be a status or a list of them, "
                             f"got {e[c]!r}")
        bad = [x for x in v if x not in FIT_STATUSES]
        if bad:
            raise ValueError(f"expectation {i}: 'status' {bad[0]!r} is not a fit status; "
                             f"choose from {', '.join(FIT_STATUSES)}")
        v = tuple(v)
    else:
        try:
            v = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"expectation {i}: {c!r} must be a number, got {v!r}") from None
    use = e.get("use", "point")
    if use not in ("ci", "point"):
        raise ValueError(f"expectation {i}: 'use' must be 'ci' or 'point', got {use!r}")
    return c, v, use == "ci"


def _fmt(x: float) -> str:
    return f"{x:g}"


def _matching(slopes: pd.DataFrame, sel: dict) -> np.ndarray:
    """The rows of ``slopes`` equal to every selector of ``sel``."""
    mask = np.ones(len(slopes), dtype=bool)
    for k, v in sel.items():
        if k not in slopes.columns:
            mask[:] = False
            break
        col = slopes[k]
        if pd.api.types.is_numeric_dtype(col) and not isinstance(v, (int, float)):
            try:
                v = float(v)
            except (TypeError, ValueError):
                pass
        elif not pd.api.types.is_numeric_dtype(col):
            col, v = col.astype(str), str(v)
        mask &= (col == v).to_numpy()
    return mask


def _iat_inflation(cell, slopes: pd.DataFrame, baseline: dict) -> tuple[float, str]:
    """(RMSE_cell / RMSE_baseline)^2 / chain_iat at the cell's largest fitted N, each
    RMSE from its cell's fitted line: 1 when a chain's error is that of independent
    sampling (the baseline: direct draws from the target) inflated by sqrt(IAT)."""
    base = slopes[_matching(slopes, baseline)]
    if len(base) != 1:
        return np.nan, f"baseline matches {len(base)} cells, expected one"
    b = base.iloc[0]
    n = float(cell.get("n_hi", np.nan))
    iat = float(cell.get("chain_iat", np.nan))

    def rmse(r):
        return math.exp(float(r["intercept"]) + float(r["slope"]) * math.log(n))
    if not (np.isfinite(n) and np.isfinite(iat) and np.isfinite(float(b["slope"]))
            and np.isfinite(float(cell.get("slope", np.nan)))):
        return np.nan, "no fitted RMSE or chain_iat (not a fitted metropolis cell?)"
    ratio = rmse(cell) / rmse(b)
    got = ratio * ratio / iat
    return got, (f"RMSE {rmse(cell):.4g} vs baseline {rmse(b):.4g} at N = {int(n)}, "
                 f"ratio^2 {ratio * ratio:.4g}, chain_iat {iat:.4g}: {got:.4g}")


def check_expectations(slopes: pd.DataFrame, expect: list[dict]) -> pd.DataFrame:
    """Check expected convergence slopes against fitted ones.

    Parameters
    ----------
    slopes : pandas.DataFrame
        Output of :func:`fit_slopes`.
    expect : list of dict
        Each dict has optional selector keys (``sampler, randomize,
        integrand, d``, plus any extra cell-key column present in
        `slopes`); a cell matches when equal on all given selectors.
        Exactly one condition: ``slope: [lo, hi]`` (lo <= slope <= hi),
        ``slope_below: x`` (slope < x), ``slope_above: x`` (slope > x),
        ``heavy_tail: true|false`` (the window's heavy-tail flag; NA, not
        tested, fails either way) or ``status: s`` / ``status: [s, ...]`` (the
        fit status is one of them, :data:`FIT_STATUSES`).
        Optional ``use: "ci"`` requires the whole confidence interval to
        satisfy a slope condition (default ``"point"``: the point estimate).

    Returns
    -------
    pandas.DataFrame
        One row per (expectation, matched cell): ``expectation`` (index),
        ``selector``, key columns, ``slope, ci_low, ci_high, condition,
        passed, note``.  An expectation matching no cell gives one row with
        ``passed`` False and note "matches no cell".  A NaN slope (or CI,
        with ``use: ci``) fails.

    Raises
    ------
    ValueError
        For an unknown key, no or several conditions, or a malformed value;
        the message names the key.
    """
    stat_cols = set(_SLOPE_COLUMNS)
    keys = [c for c in slopes.columns if c not in stat_cols]
    allowed = set(_SELECTORS) | set(keys)
    parsed = [_validate_expectation(i, e, allowed) for i, e in enumerate(expect)]

    rows = []
    for i, (e, (cond, val, use_ci)) in enumerate(zip(expect, parsed)):
        sel = {k: v for k, v in e.items() if k in allowed}
        sel_desc = ", ".join(f"{k}={v}" for k, v in sel.items()) or "all cells"
        if cond == "slope":
            cdesc = f"slope in [{_fmt(val[0])}, {_fmt(val[1])}]"
        elif cond == "slope_below":
            cdesc = f"slope < {_fmt(val)}"
        elif cond == "slope_above":
            cdesc = f"slope > {_fmt(val)}"
        elif cond == "heavy_tail":
            cdesc = f"heavy_tail is {str(val).lower()}"
        elif cond in _CHAIN_VALUE:
            cdesc = f"{_CHAIN_VALUE[cond]} in [{_fmt(val[0])}, {_fmt(val[1])}]"
        elif cond == "iat_inflation":
            cdesc = (f"(RMSE / baseline RMSE)^2 / chain_iat in [{_fmt(val[0])}, "
                     f"{_fmt(val[1])}]")
        else:
            cdesc = f"status {' or '.join(val)}"
        if use_ci and cond not in ("heavy_tail", "status", "acceptance", "iat",
                                   "iat_inflation"):
            cdesc += " (whole CI)"
        matched = slopes[_matching(slopes, sel)]
        if len(matched) == 0:
            row = {"expectation": i, "selector": sel_desc}
            row.update({k: (sel.get(k, np.nan)) for k in keys})
            row.update(slope=np.nan, ci_low=np.nan, ci_high=np.nan,
                       condition=cdesc, passed=False, note="matches no cell")
            rows.append(row)
            continue
        for _, cell in matched.iterrows():
            s = float(cell.get("slope", np.nan))
            lo_ci = float(cell.get("ci_low", np.nan))
            hi_ci = float(cell.get("ci_high", np.nan))
            note = ""
            if cond == "heavy_tail":
                flag = as_flag(cell.get("heavy_tail"))
                if flag is None:
                    note = (f"heavy tails not tested (fewer than {HEAVY_TAIL_MIN_TRIALS} "
                            "trials at every usable N)")
                passed = flag is not None and flag == val
            elif cond == "status":
                got = cell.get("status")
                passed = isinstance(got, str) and got in val
                if not passed:
                    note = f"status is {got}"
            elif cond in _CHAIN_VALUE or cond == "iat_inflation":
                got, note = ((float(cell.get(_CHAIN_VALUE[cond], np.nan)), "")
                             if cond in _CHAIN_VALUE else
                             _iat_inflation(cell, slopes, e["baseline"]))
                passed = bool(np.isfinite(got) and val[0] <= got <= val[1])
                if not note:
                    note = (f"{_CHAIN_VALUE.get(cond, 'inflation')} = {got:.4g}"
                            if np.isfinite(got) else "not a metropolis cell")
            elif use_ci:
                a, b = lo_ci, hi_ci
                if not (np.isfinite(a) and np.isfinite(b)):
                    note = "no confidence interval"
            else:
                a = b = s
                if not np.isfinite(s):
                    note = "slope is NaN"
            if cond in ("heavy_tail", "status", "acceptance", "iat", "iat_inflation"):
                pass
            elif note:
                passed = False
            elif cond == "slope":
                passed = bool(val[0] <= a and b <= val[1])
            elif cond == "slope_below":
                passed = bool(b < val)
            else:
                passed = bool(a > val)
            row = {"expectation": i, "selector": sel_desc}
            row.update({k: cell[k] for k in keys})
            row.update(slope=s, ci_low=lo_ci, ci_high=hi_ci, condition=cdesc,
                       passed=passed, note=note)
            rows.append(row)
    cols = ["expectation", "selector"] + keys + [
        "slope", "ci_low", "ci_high", "condition", "passed", "note"]
    out = pd.DataFrame(rows, columns=cols)
    out["passed"] = out["passed"].astype(bool)
    return out


# ----------------------------------------------------------------------------
# where a baseline (Monte Carlo) overtakes another sampler
# ----------------------------------------------------------------------------
def crossover(summary: pd.DataFrame, slopes: pd.DataFrame, *, baseline: str = "random",
              cell_keys: Sequence[str] | None = None) -> pd.DataFrame:
    """The N at which the baseline sampler's RMSE crosses each other sampler's.

    For every (integrand, d) holding the baseline and another cell, the two error curves
    are interpolated in log-log on their common N range and the last crossing is
    reported (``extrapolated`` False: above it the winner stays the same up to the
    largest measured N); without a crossing inside the measured range the
    fitted power laws are intersected instead (``extrapolated`` True), when their slopes
    differ. ``baseline_wins_above`` says which side of the crossing the baseline is the
    more accurate: True for a flatter sampler (a tensor rule in high dimension), which
    Monte Carlo overtakes as N grows.

    Returns one row per (integrand, d, sampler, randomize) other than the baseline, with
    ``n_crossover``, ``baseline_slope``, ``slope``, ``extrapolated``, ``baseline_wins_above``.
    """
    keys = _keys(summary, cell_keys)
    rows = []
    group_keys = [k for k in keys if k not in ("sampler", "randomize")]
    for gkey, grp in summary.groupby(group_keys, sort=True):
        gkey = _as_tuple(gkey)
        base = grp[grp["sampler"] == baseline]
        if base.empty:
            continue
        base = base.sort_values("n")
        sel = dict(zip(group_keys, gkey))
        bsl = slopes
        for k, v in sel.items():
            bsl = bsl[bsl[k] == v]
        b_fit = bsl[bsl["sampler"] == baseline]
        for (smp, rnd), other in grp[grp["sampler"] != baseline].groupby(["sampler", "randomize"]):
            other = other.sort_values("n")
            o_fit = bsl[(bsl["sampler"] == smp) & (bsl["randomize"] == rnd)]
            row = dict(sel, sampler=smp, randomize=rnd, n_crossover=math.nan,
                       baseline_slope=float(b_fit["slope"].iloc[0]) if len(b_fit) else math.nan,
                       slope=float(o_fit["slope"].iloc[0]) if len(o_fit) else math.nan,
                       extrapolated=False, baseline_wins_above=None, note="")
            bx, by = np.log(base["n"].to_numpy(float)), base["rmse"].to_numpy(float)
            ox, oy = np.log(other["n"].to_numpy(float)), other["rmse"].to_numpy(float)
            ok_b, ok_o = by > 0, oy > 0
            bx, by, ox, oy = bx[ok_b], np.log(by[ok_b]), ox[ok_o], np.log(oy[ok_o])
            lo, hi = max(bx.min(initial=np.inf), ox.min(initial=np.inf)), \
                min(bx.max(initial=-np.inf), ox.max(initial=-np.inf))
            found = False
            better_everywhere = None
            if len(bx) >= 2 and len(ox) >= 2 and lo < hi:
                grid = np.linspace(lo, hi, 512)
                diff = np.interp(grid, bx, by) - np.interp(grid, ox, oy)
                sign = np.sign(diff)
                change = np.nonzero(sign[1:] * sign[:-1] < 0)[0]
                if len(change):
                    # The last crossing: above it one curve stays below the other up to
                    # the largest measured N (noisy small-N curves may cross first).
                    i = change[-1]
                    t = diff[i] / (diff[i] - diff[i + 1])
                    row["n_crossover"] = float(np.exp(grid[i] + t * (grid[i + 1] - grid[i])))
                    row["baseline_wins_above"] = bool(diff[i + 1] < 0)
                    winner = baseline if diff[i + 1] < 0 else smp
                    row["note"] = f"{winner} more accurate above the crossover"
                    if len(change) > 1:
                        row["note"] += (f" (the curves cross {len(change)} times; the "
                                        "last crossing is reported)")
                    found = True
                else:
                    better_everywhere = baseline if diff[0] < 0 else smp
                    row["note"] = f"{better_everywhere} more accurate at every measured N"
            if not found and len(b_fit) and len(o_fit):
                bs, bi = float(b_fit["slope"].iloc[0]), float(b_fit["intercept"].iloc[0])
                os_, oi = float(o_fit["slope"].iloc[0]), float(o_fit["intercept"].iloc[0])
                if np.isfinite([bs, bi, os_, oi]).all() and abs(bs - os_) > 1e-9:
                    x = (oi - bi) / (bs - os_)
                    # Only a crossing ahead of the measured range is a prediction worth
                    # reporting; one behind it contradicts nothing measured.
                    if not np.isfinite(hi) or x > hi:
                        row["n_crossover"] = float(np.exp(x))
                        row["extrapolated"] = True
                        row["baseline_wins_above"] = bool(bs < os_)
                        winner = baseline if bs < os_ else smp
                        row["note"] = (row.get("note", "") + "; " if row.get("note") else "") + \
                            f"fitted slopes predict {winner} more accurate above the crossover"
            rows.append(row)
    cols = group_keys + ["sampler", "randomize", "n_crossover", "baseline_slope", "slope",
                         "extrapolated", "baseline_wins_above", "note"]
    return pd.DataFrame(rows, columns=cols)
