"""What accuracy costs: the samples and seconds to reach each target, and
where one sampler overtakes another (crossover)."""
from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np
import pandas as pd

from .summary import cell_key_columns, key_tuple

_ACCURACY_COLUMNS = [
    "target_rmse", "n_needed", "seconds_needed", "extrapolated", "note",
    # added; earlier columns unchanged
    "target_kind", "target", "upper_bound",
]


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
    keys = [k for k in cell_key_columns(summary, cell_keys)]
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
        key = key_tuple(key) if keys else ()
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
    keys = cell_key_columns(summary, cell_keys)
    rows = []
    group_keys = [k for k in keys if k not in ("sampler", "randomize")]
    for gkey, grp in summary.groupby(group_keys, sort=True):
        gkey = key_tuple(gkey)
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
