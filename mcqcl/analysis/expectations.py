"""A study's ``expect`` list, validated and evaluated against slopes.csv."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .slopes import FIT_STATUSES, SLOPE_COLUMNS
from .summary import CELL_KEYS, HEAVY_TAIL_MIN_TRIALS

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
    stat_cols = set(SLOPE_COLUMNS)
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
