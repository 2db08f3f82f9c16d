"""Convergence slopes: log-log fits with bootstrap intervals, their status
(ok, heavy_tail, pre_asymptotic, plateau, ...), theory and the gap to it."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pandas as pd
from scipy import special

from ..catalog import weights
from .summary import (
    HEAVY_TAIL_MIN_TRIALS,
    ROUNDING_FLOOR,
    cell_key_columns,
    cell_rng,
    group_kurtosis,
    key_tuple,
    kurtosis_z,
    tail_z_threshold,
)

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

SLOPE_COLUMNS = [
    "slope", "intercept", "ci_low", "ci_high", "r2", "n_lo", "n_hi",
    "n_points", "method", "note",
    # added; earlier columns unchanged
    "status", "heavy_tail", "slope_median",
    # Metropolis chains: medians over the trials at the window's largest N (else NaN)
    "acceptance_rate", "chain_iat",
]


# ----------------------------------------------------------------------------
# fit_slopes
# ----------------------------------------------------------------------------
def slope_stderr(x, y) -> float:
    """The standard error of the least-squares slope of y on x, as
    ``scipy.stats.linregress(x, y).stderr`` computes it, operation for operation (the
    same bits, tested; scipy.stats costs 0.4-0.8 s to import, and a study's deterministic
    cells needed nothing else from it)."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    n = len(x)
    if n == 2:
        return 0.0
    ssxm, ssxym, _, ssym = np.cov(x, y, bias=1).flat
    if ssxm == 0.0 or ssym == 0.0:
        r = np.asarray(np.nan if ssxym == 0 else 0.0)[()]
    else:
        r = ssxym / np.sqrt(ssxm * ssym)
        if r > 1.0:
            r = 1.0
        elif r < -1.0:
            r = -1.0
    return float(np.sqrt((1 - r**2) * ssym / ssxm / (n - 2)))


def t_ppf(q: float, df: float) -> float:
    """Student's t quantile: scipy.stats.t.ppf(q, df) for 0 < q < 1, df > 0, which is
    scipy.special.stdtrit(df, q), without importing scipy.stats (0.4 s of a study's start)."""
    return float(special.stdtrit(df, q))


def t_sf(x: float, df: float) -> float:
    """Student's t survival function: scipy.stats.t.sf(x, df) = stdtr(df, -x)."""
    return float(special.stdtr(df, -x))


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
    keys = cell_key_columns(trials, cell_keys)
    out_cols = keys + SLOPE_COLUMNS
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
        groups = {(key_tuple(k)): sub for k, sub in df.groupby(keys, sort=True, dropna=False)}
    else:
        groups = {(): df}
    # groupby on NaN keys: match by string form to be robust to NaN != NaN
    groups_by_str = {tuple(map(str, k)): v for k, v in groups.items()}

    for done, key in enumerate(all_cells):
        if on_cell is not None:
            on_cell(done, len(all_cells))
        key = key_tuple(key) if keys else ()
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
    z = kurtosis_z(group_kurtosis(np.concatenate(err_use), codes, cnt_use), cnt_use)
    testable = (cnt_use >= HEAVY_TAIL_MIN_TRIALS) & np.isfinite(z)
    heavy = False
    if testable.any():
        thr = tail_z_threshold(int(testable.sum()))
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
        stderr = slope_stderr(x, y)
        t = t_ppf(q_hi, k_use - 2)
        row["ci_low"] = slope - t * stderr
        row["ci_high"] = slope + t * stderr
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
                p = 2.0 * t_sf(abs(coef[2]) / se_c, dof)
                shape_sig = bool(p < 1.0 - SHAPE_LEVEL)
            else:
                shape_sig = bool(abs(coef[2]) > 1e-9)   # exact data: any curvature
    else:
        row["method"] = "bootstrap"
        if cnt_use.min() == 1:
            notes.append("some N have a single trial (no resampling variability)")
        rng = cell_rng(seed, key)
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
