"""Per-cell summaries of the trials table: RMSE, bias, standard deviation,
kurtosis and the heavy-tail test, efficiency."""
from __future__ import annotations

import zlib
from typing import Sequence

import numpy as np
import pandas as pd
from scipy import special

from ..catalog.metropolis import COLUMNS as CHAIN_COLUMNS
from ..catalog.weights import COLUMNS as WEIGHT_COLUMNS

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


# ----------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------
def cell_key_columns(frame: pd.DataFrame, cell_keys: Sequence[str] | None) -> list[str]:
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


def group_kurtosis(x: np.ndarray, codes: np.ndarray, counts: np.ndarray) -> np.ndarray:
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


def kurtosis_z(b2, n):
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


def tail_z_threshold(tests: int = 1) -> float:
    """One-sided normal quantile of the heavy-tail test at level HEAVY_TAIL_ALPHA / tests."""
    # scipy.stats.norm.isf(q) is -ndtri(q): the same number without importing scipy.stats
    # (0.4 s of every study's start; tests/test_analysis.py checks it)
    return float(-special.ndtri(HEAVY_TAIL_ALPHA / max(int(tests), 1)))


def cell_rng(seed: int, key: tuple) -> np.random.Generator:
    """Generator for one cell, depending only on `seed` and the cell key.

    This makes a cell's bootstrap interval independent of which other cells
    happen to be in the frame.
    """
    h = zlib.crc32(repr(tuple(str(v) for v in key)).encode())
    return np.random.default_rng(np.random.SeedSequence([int(seed), h]))


def key_tuple(key) -> tuple:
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
    keys = cell_key_columns(trials, cell_keys)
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
    kurt = group_kurtosis(err, codes, counts)
    tail_z = kurtosis_z(kurt, counts)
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
    flag = pd.array(tail_z > tail_z_threshold(), dtype="boolean")
    flag[~testable] = pd.NA
    out["heavy_tail"] = flag
    for col in (*WEIGHT_COLUMNS, "acceptance_rate", *CHAIN_COLUMNS):
        vals = df[col].to_numpy(dtype=float) if col in df else np.full(len(df), np.nan)
        out[col] = (pd.Series(vals, index=df.index).groupby(codes).median()
                    .reindex(range(counts.size)).to_numpy(dtype=float))
    return out[out_cols]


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
