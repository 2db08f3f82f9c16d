"""``mcqcl check``: re-evaluate a finished study's expectations against its slopes.csv,
and write the verdict for people (a table and a summary line) and for CI systems (JUnit
XML, JSON).

Expectations are numbered from 1 in everything a person or a CI system reads (the
table's ``#``, the summary, JUnit test names, JSON ``number``), the way report.md numbers
them; the :func:`check_results` frame keeps the 0-based ``expectation`` index of
:func:`mcqcl.analysis.check_expectations` (the position in the study's ``expect`` list).
"""
from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd

from .. import analysis
from ..errors import IncompleteRunError, McqclError, short

NAME_COLUMNS = ("sampler", "randomize", "integrand", "estimator")


def check_results(out: str | Path) -> pd.DataFrame:
    """One row per (expectation, matched cell) with a ``passed`` column.

    IncompleteRunError (exit code 4) when run.json does not say ``complete`` (a run that
    failed, was interrupted or is still running leaves stale or partial tables);
    McqclError (exit code 2) for a directory that is not a readable mcqcl run."""
    from ..results.store import OutputError, read_run

    out = Path(out)
    try:
        run = read_run(out)
    except OutputError as exc:
        raise McqclError(str(exc)) from None
    if run is None:
        raise McqclError(f"{out}: not a finished mcqcl run (run.json missing); run "
                         "'mcqcl run STUDY.yaml' first")
    status = run.get("status")
    if status != "complete":
        if isinstance(status, str):
            status = short(status, 40).strip("'")
        raise IncompleteRunError(
            f"{out}: the run did not complete (run.json status: "
            f"{status if isinstance(status, str) else short(status)})"
            + (f", {short(run['error'], 200)}" if run.get("error") else "")
            + f"; its slopes are missing or stale. Finish it with 'mcqcl run STUDY.yaml "
            f"--out {short(str(out))} --resume'")
    study = run.get("study")
    expect = (study.get("expect") if isinstance(study, dict) else None) or []
    if not isinstance(expect, list):
        raise McqclError(f"{out / 'run.json'}: study.expect is not a list; the results "
                         "directory is damaged")
    try:
        slopes = pd.read_csv(out / "slopes.csv", keep_default_na=False,
                             na_values=["", "NaN", "nan"],
                             dtype={k: str for k in NAME_COLUMNS})
    except FileNotFoundError:
        raise McqclError(f"{out}: not a finished mcqcl run (slopes.csv missing); run "
                         "'mcqcl run STUDY.yaml' first") from None
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError,
            pd.errors.EmptyDataError) as exc:
        raise McqclError(f"{out / 'slopes.csv'}: unreadable ({short(str(exc), 200)}); the "
                         "results directory is damaged") from None
    if not expect:
        return pd.DataFrame(columns=["expectation", "condition", "passed"])
    missing = [c for c in analysis.CELL_KEYS + ["slope", "ci_low", "ci_high"]
               if c not in slopes.columns]
    if missing:
        raise McqclError(f"{out / 'slopes.csv'}: no column {missing[0]!r}; the results "
                         "directory is damaged")
    try:
        stored = read_checks(out)
    except (OSError, ValueError, KeyError, UnicodeDecodeError, pd.errors.ParserError,
            pd.errors.EmptyDataError) as exc:
        raise McqclError(f"{out / CHECKS_FILE}: unreadable ({short(str(exc), 200)}); the "
                         "results directory is damaged") from None
    if stored is not None:
        return stored
    # A directory written before checks.csv existed: evaluate its expectations here.
    slopes["randomize"] = slopes["randomize"].astype(str)
    # The verdict columns the runner added are recomputed here, not read back.
    slopes = slopes.drop(columns=["expectation", "passed"], errors="ignore")
    try:
        return analysis.check_expectations(slopes, expect)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise McqclError(f"{out}: the expectations of run.json do not apply to its "
                         f"slopes.csv ({short(str(exc), 200)}); the results directory is "
                         "damaged") from None


CHECKS_FILE = "checks.csv"
"""The expectations' verdict, one row per (expectation, matched cell), written once by
the runner; ``mcqcl check`` and the reports read it instead of evaluating again."""

_CHECK_TEXT = ("selector", "sampler", "randomize", "integrand", "estimator", "theory",
               "exact_kind", "condition", "note", "criterion", "tolerance_kind")


def read_checks(out: str | Path) -> pd.DataFrame | None:
    """``checks.csv`` of a results directory as written (names as text, never guessed
    as numbers or NA; an expectation that matched no cell has NaN selectors), or None
    when the directory has none."""
    path = Path(out) / CHECKS_FILE
    if not path.exists():
        return None
    frame = pd.read_csv(path, keep_default_na=False, na_values=["", "NaN", "nan"],
                        dtype={c: str for c in _CHECK_TEXT})
    for c in _CHECK_TEXT:
        if c in frame:
            frame[c] = frame[c].where(frame[c] != "", None)
    missing = [c for c in ("expectation", "condition", "passed") if c not in frame]
    if missing:
        raise KeyError(f"no column {missing[0]!r}")
    frame["passed"] = frame["passed"].map(lambda v: str(v) == "True")
    return frame


def format_checks(checks: pd.DataFrame) -> str:
    """The per-cell table (``#`` is the 1-based expectation number), then the summary
    line of :func:`summary_line`."""
    if checks.empty:
        return "no expectations in this study"
    shown = ["#", "sampler", "randomize", "integrand", "d", "estimator", "slope",
             "ci_low", "ci_high", "theory_slope", "condition", "passed", "note"]
    if "coverage" in checks and checks["coverage"].notna().any():
        # expectations on tolerance runs: their note says criterion, coverage, seconds
        if checks["slope"].isna().all():
            shown = [c for c in shown if c not in ("slope", "ci_low", "ci_high",
                                                   "theory_slope")]
    if "estimator" in checks and set(checks["estimator"].dropna().astype(str)) <= {"mc"}:
        shown.remove("estimator")   # a study of plain MC only: the column says nothing
    view = checks.copy()
    view["#"] = view["expectation"].astype(int) + 1
    cols = [c for c in shown if c in view]
    view = view[cols].rename(columns={"theory_slope": "theory"})
    for c in ("slope", "ci_low", "ci_high", "theory"):
        if c in view:
            view[c] = view[c].map(lambda v: _num_text(v, 3))
    view["passed"] = view["passed"].map(lambda p: "PASS" if p else "FAIL")
    if "note" in view:
        view["note"] = view["note"].map(lambda v: "" if _missing(v) else str(v))
    return view.to_string(index=False) + "\n" + summary_line(verdicts(checks))


# ---- one verdict per expectation ------------------------------------------------------
def _missing(v) -> bool:
    return v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v))


def _num(v) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _num_text(v, decimals: int = 2) -> str:
    x = _num(v)
    return "nan" if x is None else f"{x:.{decimals}f}"


def _cell_name(row) -> str:
    sampler = "" if _missing(row.get("sampler")) else str(row.get("sampler"))
    randomize = "" if _missing(row.get("randomize")) else str(row.get("randomize"))
    name = sampler if randomize in ("", "none", "nan") else f"{sampler}/{randomize}"
    est = row.get("estimator")
    if not _missing(est) and str(est) not in ("", "mc"):
        name += f" · {est}"
    integrand = "" if _missing(row.get("integrand")) else str(row.get("integrand"))
    d = _num(row.get("d"))
    d_text = str(int(d)) if d is not None and d == int(d) else str(row.get("d"))
    return f"{name} {integrand} d={d_text}".strip()


def _cell_detail(row) -> dict:
    text = "" if _missing(row.get("theory")) else str(row.get("theory"))
    return {
        "cell": _cell_name(row),
        "sampler": None if _missing(row.get("sampler")) else str(row.get("sampler")),
        "randomize": None if _missing(row.get("randomize")) else str(row.get("randomize")),
        "integrand": None if _missing(row.get("integrand")) else str(row.get("integrand")),
        "d": None if _num(row.get("d")) is None else int(_num(row.get("d"))),
        "estimator": None if _missing(row.get("estimator")) else str(row.get("estimator")),
        "slope": _num(row.get("slope")),
        "ci_low": _num(row.get("ci_low")),
        "ci_high": _num(row.get("ci_high")),
        "theory_slope": _num(row.get("theory_slope")),
        "theory": text,
        "status": None if _missing(row.get("status")) else str(row.get("status")),
        "passed": bool(row.get("passed")),
        "note": "" if _missing(row.get("note")) else str(row.get("note")),
        "criterion": None if _missing(row.get("criterion")) else str(row.get("criterion")),
        "coverage": _num(row.get("coverage")),
        "median_seconds": _num(row.get("median_seconds")),
    }


def describe_cell(c: dict) -> str:
    """``"sobol/owen f d=2: slope -1.21 [95% CI -1.30, -1.12]; theory -1.50 (...)"``."""
    if c.get("note") == "matches no cell":
        return "matches no cell"
    if c.get("criterion"):   # a tolerance expectation: the note says it all
        return f"{c['cell']}: {c['note']}"
    text = c["cell"] + ": slope " + _num_text(c["slope"])
    if c["ci_low"] is not None and c["ci_high"] is not None:
        text += f" [95% CI {c['ci_low']:.2f}, {c['ci_high']:.2f}]"
    theory = []
    if c["theory_slope"] is not None:
        theory.append(f"{c['theory_slope']:.2f}")
    if c["theory"]:
        theory.append(f"({c['theory']})" if theory else c["theory"])
    if theory:
        text += "; theory " + " ".join(theory)
    if c.get("status"):
        text += f"; status {c['status']}"
    if c.get("note"):
        text += f"; {c['note']}"
    return text


def verdicts(checks: pd.DataFrame) -> list[dict]:
    """One dict per expectation, in study order: ``number`` (1-based), ``index``
    (0-based), ``selector, condition, passed, cells, cells_passed`` and ``results`` (one
    dict per matched cell: ``cell, slope, ci_low, ci_high, theory_slope, theory, status,
    passed, note``)."""
    out = []
    if checks is None or checks.empty:
        return out
    for i, grp in checks.groupby("expectation", sort=True):
        results = [_cell_detail(r) for _, r in grp.iterrows()]
        matched = [c for c in results if c["note"] != "matches no cell"]
        out.append({
            "number": int(i) + 1, "index": int(i),
            "selector": str(grp["selector"].iloc[0]) if "selector" in grp else "",
            "condition": str(grp["condition"].iloc[0]),
            "passed": bool(grp["passed"].astype(bool).all()),
            "cells": len(matched),
            "cells_passed": sum(c["passed"] for c in matched),
            "results": results,
        })
    return out


def summary_line(vs: list[dict]) -> str:
    """``"3 of 4 expectations hold; failing: #2"`` (or the no-expectation sentence)."""
    if not vs:
        return "no expectations in this study"
    n_ok = sum(v["passed"] for v in vs)
    text = f"{n_ok} of {len(vs)} expectation{'s' if len(vs) != 1 else ''} hold"
    failing = [f"#{v['number']}" for v in vs if not v["passed"]]
    if failing:
        text += "; failing: " + ", ".join(failing)
    return text


def verdict_json(out: str | Path, checks: pd.DataFrame) -> dict:
    """The JSON document of ``mcqcl check --json``."""
    vs = verdicts(checks)
    study = ""
    try:
        study = json.loads((Path(out) / "run.json").read_text()).get("study", {}).get(
            "name", "")
    except (OSError, ValueError, AttributeError):
        pass
    return {"study": study, "results": str(out), "passed": all(v["passed"] for v in vs),
            "expectations": len(vs), "holding": sum(v["passed"] for v in vs),
            "summary": summary_line(vs), "verdicts": vs}


def junit_xml(doc: dict) -> str:
    """JUnit XML of a :func:`verdict_json` document: one ``testsuite`` for the study,
    one ``testcase`` per expectation (``expectation N: selector: condition``), a
    ``failure`` per failing expectation whose message names each failing cell's slope,
    95% interval and theory."""
    name = f"mcqcl.{doc['study'] or 'study'}"
    vs = doc["verdicts"]
    failures = sum(not v["passed"] for v in vs)
    suites = ET.Element("testsuites", name="mcqcl check", tests=str(len(vs)),
                        failures=str(failures), errors="0")
    suite = ET.SubElement(suites, "testsuite", name=name, tests=str(len(vs)),
                          failures=str(failures), errors="0", skipped="0", time="0")
    props = ET.SubElement(suite, "properties")
    ET.SubElement(props, "property", name="results", value=doc["results"])
    for v in vs:
        case = ET.SubElement(suite, "testcase", classname=name, time="0",
                             name=f"expectation {v['number']}: {v['selector']}: "
                                  f"{v['condition']}")
        lines = [describe_cell(c) for c in v["results"]]
        if not v["passed"]:
            bad = [describe_cell(c) for c in v["results"] if not c["passed"]]
            msg = (f"expectation {v['number']} ({v['condition']}) fails on "
                   f"{len(bad)} of {max(v['cells'], 1)} cells: " + "; ".join(bad[:3])
                   + (" ..." if len(bad) > 3 else ""))
            fail = ET.SubElement(case, "failure", message=msg, type="ExpectationFailed")
            fail.text = "\n".join(("FAIL " if not c["passed"] else "PASS ") + t
                                  for c, t in zip(v["results"], lines))
        else:
            out = ET.SubElement(case, "system-out")
            out.text = "\n".join("PASS " + t for t in lines)
    ET.indent(suites)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(
        suites, encoding="unicode") + "\n"


__all__ = ["check_results", "format_checks", "verdicts", "summary_line", "verdict_json",
           "junit_xml", "describe_cell"]
