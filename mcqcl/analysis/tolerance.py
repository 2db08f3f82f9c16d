"""tolerance.csv's columns and its summary (coverage with a Clopper-Pearson interval,
median n and seconds per criterion and tolerance) and the tolerance expectations."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

KEYS = ["sampler", "randomize", "integrand", "d", "estimator"]

GROUP = KEYS + ["criterion", "tolerance_kind", "tolerance"]

COLUMNS = GROUP[:-1] + ["tolerance", "run", "estimate", "exact", "bound", "target", "error",
                        "covered", "n", "seconds", "stopped_by", "alpha"]

SUMMARY_COLUMNS = GROUP + ["runs", "covered", "coverage", "coverage_low", "coverage_high",
                           "nominal", "below_nominal", "median_n", "median_seconds",
                           "median_bound", "stopped_by_n_max"]

SKIP_COLUMNS = KEYS + ["criterion", "tolerance_kind", "reason"]


def coverage_interval(covered: int, runs: int, level: float = 0.95) -> tuple[float, float]:
    """Clopper-Pearson interval of a binomial proportion."""
    from scipy import stats   # deferred: scipy.stats is slow to import (0.4 s)

    a = (1 - level) / 2
    lo = 0.0 if covered == 0 else float(stats.beta.ppf(a, covered, runs - covered + 1))
    hi = 1.0 if covered == runs else float(stats.beta.ppf(1 - a, covered + 1, runs - covered))
    return lo, hi


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """tolerance_summary.csv from tolerance.csv's rows."""
    out = []
    for key, g in df.groupby(GROUP, sort=False):
        runs, cov = len(g), int(g["covered"].sum())
        lo, hi = coverage_interval(cov, runs)
        nominal = 1 - float(g["alpha"].iloc[0])
        out.append(list(key) + [runs, cov, cov / runs, lo, hi, nominal, hi < nominal,
                                float(np.median(g["n"])), float(np.median(g["seconds"])),
                                float(np.median(g["bound"])),
                                int((g["stopped_by"] == "n_max").sum())])
    return pd.DataFrame(out, columns=SUMMARY_COLUMNS)


# ---- expectations on the tolerance runs (expect: coverage_at_least, ...) --------------
CONDITIONS = ("coverage_at_least", "coverage_below", "seconds_below")
"""config.EXPECT_TOLERANCE_CONDITIONS (a test keeps them equal)."""

SELECTORS = ("sampler", "randomize", "integrand", "d", "estimator", "criterion",
             "tolerance_kind", "tolerance")

CHECK_COLUMNS = ["expectation", "selector"] + KEYS + [
    "criterion", "tolerance_kind", "tolerance", "slope", "ci_low", "ci_high", "coverage",
    "coverage_low", "coverage_high", "median_seconds", "median_n", "condition", "passed",
    "note"]


def is_tolerance_expectation(e: dict) -> bool:
    """Whether an ``expect`` entry is a condition on tolerance_summary.csv."""
    return any(c in e for c in CONDITIONS)


def _condition_text(cond: str, v: float, use_ci: bool) -> str:
    if cond == "seconds_below":
        return f"median seconds < {v:g}"
    text = f"coverage >= {v:g}" if cond == "coverage_at_least" else f"coverage < {v:g}"
    return text + (" (whole CI)" if use_ci else "")


def check_tolerance_expectations(summary: pd.DataFrame, expect: list[dict]) -> pd.DataFrame:
    """The verdict of the tolerance expectations among ``expect`` (the others are
    :func:`mcqcl.analysis.check_expectations`'): one row per (expectation, matched
    summary row, i.e. cell x criterion x tolerance), ``expectation`` its index in
    ``expect``. Conditions: ``coverage_at_least: p`` (coverage >= p; ``use: ci``: the
    whole Clopper-Pearson interval, coverage_low >= p), ``coverage_below: p`` (coverage
    < p; ``use: ci``: coverage_high < p, an under-coverage the runs establish) and
    ``seconds_below: s`` (median seconds < s). An expectation that matches no row fails
    with the note "matches no cell"."""
    rows = []
    for i, e in enumerate(expect):
        if not is_tolerance_expectation(e):
            continue
        cond = next(c for c in CONDITIONS if c in e)
        v, use_ci = float(e[cond]), e.get("use") == "ci"
        sel = {k: e[k] for k in SELECTORS if k in e}
        sel_desc = ", ".join(f"{k}={x}" for k, x in sel.items()) or "all cells"
        cdesc = _condition_text(cond, v, use_ci)
        mask = np.ones(len(summary), dtype=bool)
        for k, x in sel.items():
            col = summary[k] if k in summary else pd.Series([None] * len(summary))
            if k in ("d", "tolerance"):
                mask &= (pd.to_numeric(col, errors="coerce") == float(x)).to_numpy()
            else:
                mask &= (col.astype(str) == str(x)).to_numpy()
        matched = summary[mask]
        base = {"expectation": i, "selector": sel_desc, "slope": math.nan,
                "ci_low": math.nan, "ci_high": math.nan, "condition": cdesc}
        if matched.empty:
            rows.append({**base, **{k: sel.get(k) for k in KEYS + ["criterion",
                                                                     "tolerance_kind",
                                                                     "tolerance"]},
                         "passed": False, "note": "matches no cell"})
            continue
        for _, r in matched.iterrows():
            cov = float(r["coverage"])
            lo, hi = float(r["coverage_low"]), float(r["coverage_high"])
            sec = float(r["median_seconds"])
            if cond == "coverage_at_least":
                passed = (lo if use_ci else cov) >= v
            elif cond == "coverage_below":
                passed = (hi if use_ci else cov) < v
            else:
                passed = sec < v
            kind = "abs" if r["tolerance_kind"] == "absolute" else "rel"
            note = (f"{r['criterion']} at {r['tolerance']:g} {kind}: coverage {cov:.3f} "
                    f"[{lo:.3f}, {hi:.3f}] of {int(r['runs'])} runs, median "
                    f"{sec:.3g} s, n {r['median_n']:.0f}")
            rows.append({**base, **{k: r[k] for k in KEYS + ["criterion", "tolerance_kind",
                                                              "tolerance"]},
                         "coverage": cov, "coverage_low": lo, "coverage_high": hi,
                         "median_seconds": sec, "median_n": float(r["median_n"]),
                         "passed": bool(passed), "note": note})
    return pd.DataFrame(rows, columns=CHECK_COLUMNS)
