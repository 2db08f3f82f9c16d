"""``mcqcl check``: re-evaluate a finished study's expectations against its slopes.csv."""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from . import analysis
from .errors import McqclError


def check_results(out: str | Path) -> pd.DataFrame:
    """One row per (expectation, matched cell) with a ``passed`` column."""
    out = Path(out)
    try:
        run = json.loads((out / "run.json").read_text())
        slopes = pd.read_csv(out / "slopes.csv", keep_default_na=False,
                             na_values=["", "NaN", "nan"])
    except FileNotFoundError as exc:
        raise McqclError(f"{out}: not a finished mcqcl run ({Path(exc.filename).name} "
                         "missing); run 'mcqcl run STUDY.yaml' first") from None
    expect = run.get("study", {}).get("expect") or []
    if not expect:
        return pd.DataFrame(columns=["expectation", "condition", "passed"])
    slopes["randomize"] = slopes["randomize"].astype(str)
    # The verdict columns the runner added are recomputed here, not read back.
    slopes = slopes.drop(columns=["expectation", "passed"], errors="ignore")
    return analysis.check_expectations(slopes, expect)


def format_checks(checks: pd.DataFrame) -> str:
    if checks.empty:
        return "no expectations in this study"
    shown = ["expectation", "sampler", "randomize", "integrand", "d", "estimator", "slope",
             "ci_low", "ci_high", "condition", "passed", "note"]
    if "estimator" in checks and set(checks["estimator"].dropna().astype(str)) <= {"mc"}:
        shown.remove("estimator")   # a study of plain MC only: the column says nothing
    cols = [c for c in shown if c in checks]
    view = checks[cols].copy()
    for c in ("slope", "ci_low", "ci_high"):
        if c in view:
            view[c] = view[c].map(lambda v: f"{v:.3f}")
    view["passed"] = view["passed"].map(lambda p: "PASS" if p else "FAIL")
    return view.to_string(index=False)
