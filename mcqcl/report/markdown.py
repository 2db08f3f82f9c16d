"""``report.md``: a study's results for a person, in Markdown.

:func:`build_report` reads a results directory -- ``run.json``, ``study.yaml`` and the
CSVs the runner wrote -- and nothing else (no device, no recomputation beyond
re-checking the expectations as ``mcqcl check`` does), so ``mcqcl report DIR`` rewrites
the very file the runner wrote at the end of the study. Every table is optional: a
missing CSV or column leaves its section (or column) out, so results of older mcqcl
versions and interrupted runs still report.

Sections: the run (study, version, device, seed, time, cells, status); the verdict (the
study's ``expect`` entries, PASS/FAIL); convergence per (integrand, d) (fitted slope with
its 95% interval beside the theory, status and flags, the relative RMSE at the largest
N, the plots); accuracy vs time (seconds per RMSE target, the fastest cell in bold);
variance reduction (``variance.csv``); point-set quality (``quality_slopes.csv``); and
the crossover N (``crossover.csv``); integration to a tolerance
(``tolerance_summary.csv``, :mod:`mcqcl.execute.tolerance`). Numbers have 3 significant digits, slopes 2
decimals.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pandas as pd

from .. import analysis
from ..results import schema as results_schema
from ..analysis import as_flag
from ..analysis.check import read_checks
from ..results.store import atomic_write_text
from ..errors import McqclError
from .tolerance import report_section as tolerance_report_section

REPORT_NAME = "report.md"
NOTE_CHARS = 90
"""Notes longer than this are cut (the whole note is in slopes.csv)."""
THEORY_CHARS = 60
"""The same for the theory text."""

_NA = ["", "NaN", "nan", "<NA>"]
_NAME_COLUMNS = ("sampler", "randomize", "integrand", "estimator")
_DASH = "—"


# ---- formatting ---------------------------------------------------------------------
def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _g(v, digits: int = 3) -> str:
    """3 significant digits; NaN as a dash, infinities as ±∞."""
    x = _num(v)
    if math.isnan(x):
        return _DASH
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    text = f"{x:.{digits}g}"
    if "e" in text:  # 4.8e+04 -> 4.8e4, 5.6e-05 -> 5.6e-5
        mant, exp = text.split("e")
        text = f"{mant}e{int(exp)}"
    return text


def _slope(v) -> str:
    x = _num(v)
    return _DASH if not math.isfinite(x) else f"{x:.2f}"


def _slope_ci(s, lo, hi) -> str:
    text = _slope(s)
    if text != _DASH and math.isfinite(_num(lo)) and math.isfinite(_num(hi)):
        text += f" [{_slope(lo)}, {_slope(hi)}]"
    return text


def _n(v, ceil: bool = False) -> str:
    """A sample size: the integer below 10^7 (``ceil``: rounded up), else 3 significant
    digits."""
    x = _num(v)
    if ceil:  # an N needed: a few digits are all it has
        if not (math.isfinite(x) and 1 <= x < 1000):
            return _g(x)
        x = float(math.ceil(x - 1e-9))
    if math.isfinite(x) and x >= 1 and x == round(x) and x < 1e7:
        return str(int(x))
    return _g(x)


def _seconds(v) -> str:
    x = _num(v)
    if not math.isfinite(x):
        return _g(x)
    for scale, unit in ((1e-6, "ns"), (1e-3, "µs"), (1.0, "ms")):
        if abs(x) < scale:
            return f"{x / scale * 1e3:.3g} {unit}"
    if x < 3600:
        return f"{_g(x)} s"
    if x < 86400 * 365:
        return f"{_g(x / 3600)} h"
    return f"{_g(x / (86400 * 365.25))} years"


def _text(v) -> str:
    if v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v)):
        return ""
    return str(v)


def _md(v) -> str:
    """Text safe inside a Markdown table cell."""
    return _text(v).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def _short(v, limit: int = NOTE_CHARS) -> str:
    """One line of at most ``limit`` characters; lists of N become ``[64, 128, …, 16384]``."""
    t = " ".join(_text(v).split())
    t = re.sub(r"\[(\d+), (\d+)(?:, \d+){2,}, (\d+)\]", r"[\1, \2, …, \3]", t)
    return t if len(t) <= limit else t[: limit - 1].rstrip() + "…"


def fmt_d(d) -> str:
    x = _num(d)
    return str(int(x)) if math.isfinite(x) and x == round(x) else str(d)


def safe_name(name) -> str:
    from .plots import safe_name as safe  # the plots' own file names

    return safe(name)


def _table(header: list[str], rows: list[list[str]], align: list[str] | None = None) -> str:
    align = align or ["l"] * len(header)
    sep = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


# ---- reading ------------------------------------------------------------------------
def _read_csv(out: Path, name: str) -> pd.DataFrame | None:
    path = out / name
    if not path.is_file():
        return None
    try:
        # names stay text: an integrand called "007" or "NA" is not a number or missing
        frame = pd.read_csv(path, keep_default_na=False, na_values=_NA,
                            dtype={c: str for c in _NAME_COLUMNS})
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError):
        return None
    for col in ("sampler", "randomize", "integrand", "estimator"):
        if col in frame.columns:
            frame[col] = frame[col].map(_text)
    # An empty cell of a string column reads as the schema's default (none, mc).
    for col in ("randomize", "estimator"):
        if col in frame.columns:
            frame[col] = frame[col].replace("", results_schema.BY_NAME[col].default)
    return frame


def _read_run(out: Path) -> dict:
    try:
        run = json.loads((out / "run.json").read_text())
        return run if isinstance(run, dict) else {}
    except (OSError, ValueError):
        return {}


def _read_study_file(out: Path) -> dict:
    try:
        from ..safeyaml import load_yaml_file

        data = load_yaml_file(out / "study.yaml")
        return data if isinstance(data, dict) else {}
    except Exception:  # a missing or unreadable copy: the report goes on without it
        return {}


def _cell_key(row) -> tuple:
    get = row.get if hasattr(row, "get") else (lambda k, default=None: getattr(row, k, default))
    return (_text(get("sampler", "")), _text(get("randomize", "none")) or "none",
            _text(get("integrand", "")), fmt_d(get("d", "")),
            _text(get("estimator", "mc")) or "mc")


class _Study:
    """What the report needs from run.json / study.yaml: names and order."""

    def __init__(self, run: dict, source: dict):
        study = run.get("study") if isinstance(run.get("study"), dict) else {}
        self.data = study or source
        self.name = _text(self.data.get("name") or source.get("name"))
        self.description = _text(self.data.get("description") or source.get("description"))
        self.expect = self.data.get("expect") or []

        def names(key):
            seen = []
            for e in self.data.get(key) or []:
                nm = e.get("name") if isinstance(e, dict) else e
                if isinstance(nm, str) and nm not in seen:
                    seen.append(nm)
            return seen

        self.integrands = names("integrands")
        self.samplers = names("samplers")

    def integrand_order(self, name) -> tuple:
        return ((self.integrands.index(name), "") if name in self.integrands
                else (len(self.integrands), str(name)))

    def sampler_order(self, name) -> tuple:
        return ((self.samplers.index(name), "") if name in self.samplers
                else (len(self.samplers), str(name)))


def _groups(frames: list[pd.DataFrame | None], study: _Study) -> list[tuple[str, str]]:
    """(integrand, d) pairs of the tables, in study order."""
    seen: set[tuple[str, str]] = set()
    for f in frames:
        if f is not None and {"integrand", "d"} <= set(f.columns):
            seen.update((_text(i), fmt_d(d)) for i, d in zip(f["integrand"], f["d"]))
    return sorted(seen, key=lambda g: (study.integrand_order(g[0]), _num(g[1]), g[1]))


_GROUP_ROWS: list = []
"""[(frame, {(integrand, d): row positions})] of the tables of the report being built
(:func:`read_results` starts a report with it empty)."""


def _in_group(frame: pd.DataFrame, integrand: str, d: str) -> pd.DataFrame:
    """The rows of (integrand, d), in frame order. A report asks this of each table for
    every group: the rows' (integrand, d) texts are computed once per table (the
    mapping per call was most of a large study's report time)."""
    rows = next((r for f, r in _GROUP_ROWS if f is frame), None)
    if rows is None:
        rows = {}
        for i, key in enumerate(zip(frame["integrand"].map(_text), frame["d"].map(fmt_d))):
            rows.setdefault(key, []).append(i)
        _GROUP_ROWS.insert(0, (frame, rows))
        del _GROUP_ROWS[8:]
    return frame.iloc[rows.get((integrand, d), [])]


def _ordered(frame: pd.DataFrame, study: _Study) -> pd.DataFrame:
    """Rows in the study's sampler order (stable within a sampler)."""
    if "sampler" not in frame.columns or frame.empty:
        return frame
    order = frame["sampler"].map(lambda s: study.sampler_order(s))
    idx = sorted(range(len(frame)), key=lambda i: order.iloc[i])
    return frame.iloc[idx]


def _label(row, with_estimator: bool, estimated: set | None = None) -> str:
    k = _cell_key(row)
    text = k[0] if k[1] == "none" else f"{k[0]}/{k[1]}"
    if with_estimator:
        text += f" · {k[4]}"
    quantity = _text(row.get("quantity")) if hasattr(row, "get") else ""
    if quantity:   # a kind study's slopes: one row per cell and quantity (docs/lecture.md)
        text += f" · {quantity}"
    if estimated and k in estimated:
        text += " †"
    return _md(text)


# ---- sections -----------------------------------------------------------------------
def _header(out: Path, run: dict, study: _Study, slopes) -> list[str]:
    name = study.name or out.name
    lines = [f"# Report: {name}", ""]
    if study.description:
        lines += [study.description.strip(), ""]
    facts = []
    version = _text(run.get("mcqcl_version"))
    if version:
        kernels = _text(run.get("kernels_version"))
        facts.append(f"mcqcl {version}" + (f" (kernels {kernels})" if kernels else ""))
    devices = run.get("devices") or ([run["device"]] if run.get("device") else [])
    for dev in devices[:4]:
        if isinstance(dev, dict):
            extra = ", ".join(x for x in [
                _text(dev.get("platform")),
                f"driver {dev['driver']}" if dev.get("driver") else "",
                f"{dev['compute_units']} compute units" if dev.get("compute_units") else ""]
                if x)
            facts.append(f"device: {_text(dev.get('device')) or '?'}"
                         + (f" ({extra})" if extra else ""))
        else:
            facts.append(f"device: {dev}")
    if len(devices) > 4:
        facts.append(f"... and {len(devices) - 4} more devices")
    executor = run.get("executor")
    if isinstance(executor, dict) and executor.get("type") not in (None, "local"):
        facts.append(f"executor: {executor.get('type')} {_text(executor.get('address'))}".strip())
    seed = run.get("seed", study.data.get("seed"))
    if seed is not None:
        facts.append(f"seed: {seed}")
    start, end = _text(run.get("start")), _text(run.get("end"))
    if start or end:
        when = f"{start or '?'} to {end or '?'}"
        if run.get("seconds") is not None:
            when += f" ({_g(run['seconds'])} s)"
        facts.append(f"run: {when}")
    cells = run.get("cells")
    if cells is None and slopes is not None:
        # a kind study's slopes.csv has a row per cell and quantity (bound, error, ...)
        keys = [c for c in ("sampler", "randomize", "integrand", "d", "estimator")
                if c in slopes.columns]
        cells = (len(slopes.drop_duplicates(subset=keys)) if "quantity" in slopes.columns
                 and keys else len(slopes))
    if cells is not None:
        facts.append(f"cells: {cells}")
    build = run.get("build")
    if isinstance(build, dict) and build.get("programs") is not None:
        facts.append(f"kernel builds: {build['programs']} programs, "
                     f"{_g(build.get('seconds', float('nan')))} s before the cells ran "
                     "(not in any cell's seconds; per cell: build_seconds in trials.csv "
                     "and summary.csv)")
    status = _text(run.get("status")) or "unknown (no run.json)"
    facts.append(f"status: **{status}**" + (" (resumed)" if run.get("resumed") else ""))
    lines += [f"- {f}" for f in facts]
    if status != "complete":
        lines += ["", f"> The run's status is `{status}`: the tables below may be "
                      "incomplete."]
    return lines + [""]


def _checks(out: Path, study: _Study, slopes) -> pd.DataFrame | None:
    """The expectations' verdict: checks.csv as the runner wrote it; for a directory
    written before that file, evaluated as ``mcqcl check`` does, else slopes.csv's."""
    if not study.expect or slopes is None or slopes.empty:
        return None
    stored = read_checks(out)
    if stored is not None:
        return stored
    try:
        view = slopes.drop(columns=["expectation", "passed"], errors="ignore")
        return analysis.check_expectations(view, study.expect)
    except Exception:  # an expectation this version cannot parse: use the stored verdict
        return None


def _verdict(study: _Study, slopes, checks) -> list[str]:
    lines = ["## Verdict", ""]
    if not study.expect:
        return lines + ["No expectations in this study (`expect:`).", ""]
    if checks is None:
        if slopes is None or "passed" not in slopes.columns:
            return lines + ["Expectations could not be checked (no slopes.csv).", ""]
        flags = [as_flag(v) for v in slopes["passed"]]
        npass, nfail = sum(f is True for f in flags), sum(f is False for f in flags)
        head = "PASS" if nfail == 0 and npass else "FAIL"
        return lines + [f"**{head}**: {npass} cells PASS, {nfail} FAIL (slopes.csv's "
                        "stored verdict).", ""]
    rows, n_fail_exp = [], 0
    for i, grp in checks.groupby("expectation", sort=True):
        passed = grp["passed"].astype(bool)
        ok = bool(passed.all())
        n_fail_exp += not ok
        slopes_txt = [s for s in (_slope(v) for v in grp["slope"]) if s != _DASH]
        covs = ([_num(v) for v in grp["coverage"] if math.isfinite(_num(v))]
                if "coverage" in grp else [])
        if covs:   # an expectation on tolerance runs
            seen = (f"coverage {min(covs):.3f} .. {max(covs):.3f}" if len(covs) > 1
                    else f"coverage {covs[0]:.3f} [{_num(grp['coverage_low'].iloc[0]):.3f}, "
                         f"{_num(grp['coverage_high'].iloc[0]):.3f}]")
            secs = [_num(v) for v in grp["median_seconds"] if math.isfinite(_num(v))]
            seen += f"; median {min(secs):.3g} .. {max(secs):.3g} s" if len(secs) > 1 \
                else f"; median {secs[0]:.3g} s"
        elif len(slopes_txt) > 1:
            vals = [_num(v) for v in grp["slope"] if math.isfinite(_num(v))]
            seen = f"slopes {min(vals):.2f} .. {max(vals):.2f}"
        elif len(grp) == 1:
            r = grp.iloc[0]
            if not math.isfinite(_num(r.get("slope"))) and _text(r.get("note")):
                seen = _text(r.get("note"))   # a condition on ratios or bounds says what
            else:
                seen = "slope " + _slope_ci(r.get("slope"), r.get("ci_low"),
                                            r.get("ci_high"))
        else:
            seen = ""
        fails = []
        for _, r in grp[~passed].iterrows():
            if _text(r.get("note")) == "matches no cell":
                fails.append("matches no cell")
                continue
            what = _label(r, "estimator" in r and _text(r.get("estimator")) not in ("", "mc"))
            what += f" d={fmt_d(r.get('d'))}: "
            what += _md(r.get("note")) or _slope_ci(r.get("slope"), r.get("ci_low"),
                                                      r.get("ci_high"))
            fails.append(what)
        result = "PASS" if ok else "FAIL"
        count = f"{int(passed.sum())}/{len(grp)}"
        rows.append([str(int(i) + 1), _md(grp["selector"].iloc[0]),
                     _md(grp["condition"].iloc[0]), count, f"**{result}**",
                     _md(seen), "; ".join(fails[:6]) + (" ..." if len(fails) > 6 else "")])
    n_exp = len(rows)
    n_pass_cells = int(checks["passed"].astype(bool).sum())
    n_fail_cells = len(checks) - n_pass_cells
    head = "PASS" if n_fail_exp == 0 else "FAIL"
    lines.append(f"**{head}**: {n_exp - n_fail_exp} of {n_exp} expectations hold "
                 f"({n_pass_cells} PASS, {n_fail_cells} FAIL over the matched cells).")
    lines += ["", _table(["#", "selector", "condition", "passed", "result", "observed",
                          "failing"], rows, ["r", "l", "l", "r", "l", "l", "l"]), ""]
    return lines


def _cell_verdicts(checks, slopes) -> dict:
    """Per cell key: True (its expectations hold), False, or missing."""
    out: dict = {}
    if checks is not None and not checks.empty:
        for _, r in checks.iterrows():
            if _text(r.get("note")) == "matches no cell":
                continue
            k = _cell_key(r)
            out[k] = out.get(k, True) and bool(r["passed"])
    elif slopes is not None and "passed" in slopes.columns:
        for _, r in slopes.iterrows():
            f = as_flag(r.get("passed"))
            if f is not None:
                out[_cell_key(r)] = f
    return out


def _status_text(r) -> str:
    status = _text(r.get("status"))
    heavy = as_flag(r.get("heavy_tail"))
    parts = [status] if status else []
    if heavy and status != "heavy_tail":
        parts.append("heavy_tail")
    if heavy and math.isfinite(_num(r.get("slope_median"))):
        parts.append(f"median-error slope {_slope(r.get('slope_median'))}")
    return ", ".join(parts) or _DASH


def _theory_text(r) -> str:
    ts, text = _num(r.get("theory_slope")), _text(r.get("theory"))
    parts = []
    if math.isfinite(ts):
        parts.append(f"{ts:.2f}")
    if text:
        text = _short(text, THEORY_CHARS)
        parts.append(f"({text})" if parts else text)
    text = " ".join(parts)
    ws = _num(r.get("window_slope"))
    if math.isfinite(ws):
        text += f"; {ws:.2f} over the window"
    return _md(text) or _DASH


def _convergence(out: Path, study: _Study, slopes, summary, verdicts,
                 with_estimator: bool, estimated: set) -> list[str]:
    lines = ["## Convergence", ""]
    if slopes is None and summary is None:
        return lines + ["No slopes.csv or summary.csv in this directory.", ""]
    lines += ["Slope of log RMSE on log N over the fit window, with its 95% interval; "
              "theory is the rate expected for the cell (RMSE ~ N^p). "
              "`rel. RMSE` is at the largest N of the cell.", ""]
    last: dict = {}
    if summary is not None and {"n"} <= set(summary.columns):
        for _, r in summary.iterrows():
            k = _cell_key(r)
            if k not in last or _num(r["n"]) > _num(last[k]["n"]):
                last[k] = r
    any_estimated = False
    for integrand, d in _groups([slopes, summary], study):
        lines += [f"### {_md(integrand)}, d = {d}", ""]
        rows = []
        keys_done = set()
        frame = _ordered(_in_group(slopes, integrand, d), study) if slopes is not None else None
        if frame is not None:
            for _, r in frame.iterrows():
                k = _cell_key(r)
                keys_done.add(k)
                any_estimated |= k in estimated
                lr = last.get(k)
                rel = _DASH
                nmax = _DASH
                if lr is not None:
                    nmax = _n(lr.get("n"))
                    rel = _g(lr.get("rel_rmse")) if "rel_rmse" in lr else _DASH
                    if rel in (_DASH, "∞") and "rmse" in lr:
                        rel = f"{_g(lr.get('rmse'))} (abs.)"
                v = verdicts.get(k)
                rows.append([_label(r, with_estimator, estimated),
                             _slope_ci(r.get("slope"), r.get("ci_low"), r.get("ci_high")),
                             _theory_text(r), _md(_status_text(r)),
                             {True: "PASS", False: "**FAIL**"}.get(v, ""),
                             nmax, rel, _md(_short(r.get("note")))])
        for k, lr in last.items():   # cells with a summary but no slope row
            if k[2] == integrand and k[3] == d and k not in keys_done:
                rows.append([_label(lr, with_estimator, estimated), _DASH, _DASH, _DASH, "",
                             _n(lr.get("n")), _g(lr.get("rel_rmse")), "no slope row"])
        if rows:
            lines += [_table(["cell", "slope [95% CI]", "theory", "status", "expect",
                              "N max", "rel. RMSE", "note"], rows,
                             ["l", "l", "l", "l", "l", "r", "r", "l"]), ""]
        stem = f"{safe_name(integrand)}_d{safe_name(d)}"
        for kind, alt in (("convergence", "RMSE vs N"), ("work_precision", "RMSE vs seconds"),
                          ("chains", "IAT vs acceptance rate")):
            rel_path = f"plots/{kind}_{stem}.png"
            if (out / rel_path).is_file():
                lines.append(f"![{_md(integrand)}, d = {d}: {alt}]({rel_path})")
        if lines[-1] != "":
            lines.append("")
    lines += _below_theory(slopes, study, with_estimator)
    if any_estimated:
        lines += ["† error against an *estimated* reference (a long reference run; its "
                  "standard error is `exact_se` in summary.csv), not a closed form.", ""]
    return lines


def _below_theory(slopes, study: _Study, with_estimator: bool) -> list[str]:
    """One line per cell whose measured slope is slower than theory (status
    below_theory, or pre_asymptotic with a gap on the slow side)."""
    if slopes is None or "theory_gap" not in slopes.columns:
        return []
    rows = []
    for _, r in _ordered(slopes, study).iterrows():
        gap, lo = _num(r.get("theory_gap")), _num(r.get("ci_low"))
        ref = _num(r.get("slope")) - gap
        status = _text(r.get("status"))
        if status == "below_theory" or (
                status == "pre_asymptotic" and math.isfinite(lo) and math.isfinite(ref)
                and lo > ref and gap >= analysis.THEORY_TOL):
            why = ("the window still curves: a larger fit.n_min may reach it"
                   if status == "pre_asymptotic" else "a straight line, slower than theory")
            rows.append(f"- {_label(r, with_estimator)}, {_md(_text(r.get('integrand')))} "
                        f"d = {fmt_d(r.get('d'))}: slope {_slope(r.get('slope'))} "
                        f"[{_slope(r.get('ci_low'))}, {_slope(r.get('ci_high'))}] against "
                        f"theory {ref:+.2f} (gap {gap:+.2f}; {why})")
    if not rows:
        return []
    return [f"**Below theory**: the measured slope's 95% interval excludes the theory "
            f"rate on the slow side, by at least {analysis.THEORY_TOL:g} in the slope.",
            ""] + rows + [""]


def _target_of(r) -> tuple[str, float]:
    """(kind, value) of an accuracy_time row: older files have only target_rmse."""
    kind = _text(r.get("target_kind")) or "absolute"
    value = _num(r.get("target")) if kind == "relative" else _num(r["target_rmse"])
    if kind != "relative" and not math.isfinite(value):
        value = _num(r["target_rmse"])
    return kind, value
def _weights(study: _Study, summary, slopes) -> list[str]:
    """One line on the importance weights: which weighting cells have unreliable weights
    (Pareto k-hat > 0.7 at their largest N), or that none has."""
    if summary is None or "weight_khat" not in summary.columns:
        return []
    last: dict = {}
    for _, r in summary.iterrows():
        k = _cell_key(r)
        if math.isfinite(_num(r.get("weight_khat"))) and (
                k not in last or _num(r["n"]) > _num(last[k]["n"])):
            last[k] = r
    if not last:
        return []
    status = {}
    if slopes is not None and "status" in slopes.columns:
        status = {_cell_key(r): _text(r.get("status")) for _, r in slopes.iterrows()}
    bad = [(k, r) for k, r in last.items() if status.get(k) == "unreliable_weights"]
    head = (f"**Importance weights** ({len(last)} weighting cells; summary.csv "
            "`weight_ess`, `weight_max_share`, `weight_khat`, medians over trials at the "
            "largest N): ")
    if not bad:
        line = head + "Pareto k-hat <= 0.7 in most trials of every cell."
    else:
        cells = "; ".join(
            f"{_label(r, True)} (k-hat {_g(r.get('weight_khat'))}, ESS "
            f"{_g(_num(r.get('weight_ess')) * 100)}% of N, largest weight "
            f"{_g(r.get('weight_max_share'))} of the sum)" for k, r in bad)
        line = (head + f"**unreliable** (k-hat > 0.7, status `unreliable_weights`) in "
                f"{cells}: those estimates cannot be trusted whatever their error bars; use "
                "a proposal with heavier tails or a defensive mixture (docs/estimators.md).")
    smoothed = sorted({k[4] for k in last if k[4] in _psis_labels(study) or
                       k[4].endswith("+psis")})
    if smoothed:
        line += (" Pareto-smoothed (`smooth: psis`: biased but consistent; k-hat is the raw "
                 f"weights'): {', '.join(_md(e) for e in smoothed)}.")
    return [line, ""]


def _psis_labels(study: _Study) -> set:
    """The names the study gives to estimators with ``smooth: psis``."""
    specs = []
    for holder in [study.data, *(study.data.get("integrands") or [])]:
        if isinstance(holder, dict):
            for key in ("estimators", "estimator"):
                v = holder.get(key)
                specs += v if isinstance(v, list) else [v]
    return {e["name"] for e in specs if isinstance(e, dict) and e.get("smooth") == "psis"
            and isinstance(e.get("name"), str)}


def _chains(study: _Study, summary) -> list[str]:
    """One line on the Metropolis chains: per chain cell at its largest N the acceptance
    rate, the integrated autocorrelation time, the ESS and the batch-means SE beside the
    RMSE over chains (summary.csv medians over trials)."""
    if summary is None or "chain_iat" not in summary.columns:
        return []
    last: dict = {}
    for _, r in summary.iterrows():
        k = _cell_key(r)
        if math.isfinite(_num(r.get("acceptance_rate"))) and math.isfinite(
                _num(r.get("chain_iat"))) and (k not in last or _num(r["n"]) > _num(last[k]["n"])):
            last[k] = r
    if not last:
        return []
    cells = "; ".join(
        f"{_label(r, True)}: acceptance {_g(r.get('acceptance_rate'))}, IAT "
        f"{_g(r.get('chain_iat'))}, ESS {_g(r.get('chain_ess'))} of N = {int(_num(r['n']))}, "
        f"batch-means SE {_g(r.get('chain_batch_se'))} (RMSE over chains {_g(r.get('rmse'))})"
        for r in last.values())
    return [f"**Metropolis chains** ({len(last)} cells; summary.csv medians over trials at "
            f"the largest N; the RMSE of a chain is about that of independent draws times "
            f"sqrt(IAT), docs/estimators.md): {cells}.", ""]


def _accuracy(study: _Study, acc, summary, with_estimator: bool) -> list[str]:
    need = {"target_rmse", "seconds_needed", "integrand", "d"}
    if acc is None or acc.empty or not need <= set(acc.columns):
        return []
    lines = ["## Accuracy vs time", "",
             "Seconds per estimate that each cell needs for an RMSE target (`rel.`: "
             "RMSE / |exact|), with the N; `*` extrapolated with the fitted slope beyond "
             "the measured N, `≤` met at the smallest N already (`exact`: zero error at "
             "every N). Seconds exclude kernel builds; small N are timed by stand-alone "
             "runs. In bold the fastest cell per target (among the measured values when "
             "there are any).", ""]
    first: dict = {}   # per cell: the summary row of its smallest N
    exact: dict = {}   # per cell: zero RMSE at every N
    if summary is not None and {"n", "seconds_per_trial"} <= set(summary.columns):
        for _, r in summary.iterrows():
            k = _cell_key(r)
            if k not in first or _num(r["n"]) < _num(first[k]["n"]):
                first[k] = r
            exact[k] = exact.get(k, True) and _num(r.get("rmse")) == 0.0
    targets = sorted({_target_of(r) for _, r in acc.iterrows()
                      if math.isfinite(_target_of(r)[1])},
                     key=lambda kv: (kv[0] != "absolute", -kv[1]))
    for integrand, d in _groups([acc], study):
        grp = _ordered(_in_group(acc, integrand, d), study)
        cells: dict = {}
        for _, r in grp.iterrows():
            cells.setdefault(_cell_key(r), {})[_target_of(r)] = r
        shown: dict = {}   # (cell, target) -> (text, seconds, measured)
        for k, c in cells.items():
            for t, r in c.items():
                sec, n = _num(r["seconds_needed"]), _num(r.get("n_needed"))
                lo = first.get(k)
                if exact.get(k) and lo is not None and math.isfinite(
                        _num(lo["seconds_per_trial"])):
                    sec = _num(lo["seconds_per_trial"])
                    shown[k, t] = (f"≤ {_seconds(sec)} (exact)", sec, True)
                    continue
                if not math.isfinite(sec):
                    continue
                if as_flag(r.get("upper_bound")) or (
                        as_flag(r.get("extrapolated")) and lo is not None
                        and math.isfinite(n) and n < _num(lo["n"])
                        and math.isfinite(_num(lo["seconds_per_trial"]))):
                    if lo is not None and math.isfinite(_num(lo["seconds_per_trial"])):
                        sec, n = _num(lo["seconds_per_trial"]), _num(lo["n"])
                    shown[k, t] = (f"≤ {_seconds(sec)} (N ≤ {_n(n)})", sec, True)
                    continue
                text = _seconds(sec)
                if math.isfinite(n):
                    text += f" (N {_n(n, ceil=True)})"
                extrapolated = bool(as_flag(r.get("extrapolated")))
                shown[k, t] = (text + (" *" if extrapolated else ""), sec, not extrapolated)
        best = {}
        for t in targets:
            vals = [(v[1], k) for (k, tt), v in shown.items() if tt == t and v[2]] or \
                   [(v[1], k) for (k, tt), v in shown.items() if tt == t]
            if vals:
                best[t] = min(vals, key=lambda v: v[0])[1]
        rows = []
        for k, c in cells.items():
            row = [_label(next(iter(c.values())), with_estimator)]
            for t in targets:
                v = shown.get((k, t))
                row.append(_DASH if v is None else
                           f"**{v[0]}**" if best.get(t) == k else v[0])
            rows.append(row)
        if rows:
            lines += [f"### {_md(integrand)}, d = {d}", "",
                      _table(["cell"] + [("RMSE " if kind == "absolute" else "rel. RMSE ")
                                         + _g(t) for kind, t in targets], rows,
                             ["l"] + ["r"] * len(targets)), ""]
    return lines


def _variance(study: _Study, var, slopes, with_estimator: bool) -> list[str]:
    need = {"integrand", "d", "n", "variance_ratio", "baseline"}
    if var is None or var.empty or not need <= set(var.columns):
        return []
    lines = ["## Variance reduction", "",
             "Variance over trials relative to the baseline (plain MC: `random` with the "
             "`mc` estimator, else the same sampler's `mc`) at the largest N that every "
             "cell of the group has, with its 95% bootstrap interval; efficiency ratio = "
             "baseline variance x seconds / the cell's (> 1: cheaper per unit accuracy).",
             ""]
    fits = {}
    if slopes is not None:
        for _, r in slopes.iterrows():
            fits[_cell_key(r)] = r
    for integrand, d in _groups([var], study):
        grp = _in_group(var, integrand, d)
        by_cell = {}
        for _, r in grp.iterrows():
            by_cell.setdefault(_cell_key(r), set()).add(_num(r["n"]))
        common = set.intersection(*by_cell.values()) if by_cell else set()
        if not common:
            continue
        n_star = max(common)
        sel = _ordered(grp[grp["n"].map(_num) == n_star], study)
        rows = []
        for _, r in sel.iterrows():
            k = _cell_key(r)
            base = _text(r.get("baseline"))
            if not base or base == "/".join((k[0], k[1], k[4])):
                continue
            ratio = _g(r.get("variance_ratio"))
            lo, hi = _num(r.get("ratio_ci_low")), _num(r.get("ratio_ci_high"))
            if ratio != _DASH and math.isfinite(lo) and math.isfinite(hi):
                ratio += f" [{_g(lo)}, {_g(hi)}]"
            notes = []
            fit = fits.get(k)
            if fit is not None:
                if _text(fit.get("status")) == "plateau":
                    notes.append("biased? the error plateaus (slopes.csv)")
                if _text(fit.get("status")) == "unreliable_weights":
                    notes.append("unreliable weights (k-hat > 0.7)")
                if as_flag(fit.get("heavy_tail")):
                    notes.append("heavy-tailed errors")
            if _num(r.get("variance")) == 0.0:
                notes.append("zero variance")
            rows.append([_label(r, with_estimator), _n(r.get("trials")),
                         _g(r.get("variance")), ratio, _g(r.get("efficiency_ratio")),
                         _md(base), "; ".join(notes)])
        if rows:
            lines += [f"### {_md(integrand)}, d = {d}, N = {_n(n_star)}", "",
                      _table(["cell", "trials", "variance", "ratio [95% CI]",
                              "efficiency ratio", "baseline", "note"], rows,
                             ["l", "r", "r", "r", "r", "l", "l"]), ""]
    return lines if len(lines) > 4 else []


def _quality(out: Path, qs) -> list[str]:
    need = {"sampler", "d", "metric", "slope"}
    if qs is None or qs.empty or not need <= set(qs.columns):
        return []
    lines = ["## Point-set quality", "",
             "Slope of the mean discrepancy over trials on N (log-log, the study's fit "
             "window), with its 95% interval.", ""]
    metrics = list(dict.fromkeys(qs["metric"].map(_text)))
    cells: dict = {}
    for _, r in qs.iterrows():
        key = (_label(r, False), fmt_d(r.get("d")))
        cells.setdefault(key, {})[_text(r["metric"])] = r
    rows = []
    for (label, d), by_metric in cells.items():
        row = [label, d]
        for m in metrics:
            r = by_metric.get(m)
            row.append(_DASH if r is None else
                       _slope_ci(r.get("slope"), r.get("ci_low"), r.get("ci_high")))
        rows.append(row)
    lines += [_table(["point set", "d"] + [_md(m) for m in metrics], rows,
                     ["l", "r"] + ["l"] * len(metrics)), ""]
    if "quantity" in qs.columns:
        for m in metrics:
            q = _text(qs.loc[qs["metric"].map(_text) == m, "quantity"].iloc[0])
            if q:
                lines.append(f"- `{_md(m)}`: {_md(q)}")
        lines.append("")
    for m in metrics:
        rel_path = f"plots/discrepancy_{safe_name(m)}.png"
        if (out / rel_path).is_file():
            lines.append(f"![{_md(m)} discrepancy vs N]({rel_path})")
    if lines[-1] != "":
        lines.append("")
    return lines


def _crossover(study: _Study, cross, with_estimator: bool) -> list[str]:
    need = {"integrand", "d", "sampler", "n_crossover"}
    if cross is None or cross.empty or not need <= set(cross.columns):
        return []
    lines = ["## Crossover with plain MC", "",
             "N where `random`'s RMSE crosses each other cell's (`*` from the fitted power "
             "laws, beyond the measured N).", ""]
    rows = []
    for integrand, d in _groups([cross], study):
        for _, r in _ordered(_in_group(cross, integrand, d), study).iterrows():
            n = _n(r.get("n_crossover"))
            if n == _DASH and not _text(r.get("note")):
                continue   # no crossing, no comparison (e.g. an exact cell)
            if n != _DASH and as_flag(r.get("extrapolated")):
                n += " *"
            rows.append([_md(integrand), d, _label(r, with_estimator),
                         _slope(r.get("baseline_slope")), _slope(r.get("slope")), n,
                         _md(_short(r.get("note")))])
    if not rows:
        return []
    lines += [_table(["integrand", "d", "cell", "MC slope", "slope", "N crossover", "note"],
                     rows, ["l", "r", "l", "r", "r", "r", "l"]), ""]
    return lines


# ---- the report ---------------------------------------------------------------------
def read_results(out) -> dict:
    """Everything a report shows, read once from a results directory: ``run, study``
    (names and order), the frames ``slopes, summary, accuracy, variance,
    quality_slopes, crossover`` (None where absent), ``checks`` (the expectations
    re-checked, or None), ``verdicts`` (per cell key: its expectations hold or not),
    ``with_estimator`` and ``estimated`` (cell keys with an estimated reference).
    Shared by report.md and report.html (:mod:`mcqcl.report.html`)."""
    _GROUP_ROWS.clear()   # a new report: its tables, not a previous one's
    out = Path(out)
    if not out.is_dir():
        raise McqclError(f"{out}: no such results directory")
    run = _read_run(out)
    study = _Study(run, _read_study_file(out))
    slopes = _read_csv(out, "slopes.csv")
    summary = _read_csv(out, "summary.csv")
    if not run and slopes is None and summary is None:
        raise McqclError(f"{out}: not an mcqcl results directory (no run.json, slopes.csv "
                         "or summary.csv); run 'mcqcl run STUDY.yaml' first")
    acc = _read_csv(out, "accuracy_time.csv")
    var = _read_csv(out, "variance.csv")
    quality_slopes = _read_csv(out, "quality_slopes.csv")
    cross = _read_csv(out, "crossover.csv")

    tables = [f for f in (slopes, summary, acc, var, cross) if f is not None]
    estimators_seen = {e for f in tables if "estimator" in f.columns for e in f["estimator"]}
    estimated = set()
    for f in (slopes, summary):
        if f is not None and "exact_kind" in f.columns:
            estimated |= {_cell_key(r) for _, r in f.iterrows()
                          if _text(r.get("exact_kind")) == "estimated"}
    checks = _checks(out, study, slopes)
    return {"out": out, "run": run, "study": study, "slopes": slopes, "summary": summary,
            "accuracy": acc, "variance": var, "quality_slopes": quality_slopes,
            "crossover": cross, "checks": checks,
            "verdicts": _cell_verdicts(checks, slopes),
            "with_estimator": bool(estimators_seen - {"mc"}), "estimated": estimated}


def build_report(out) -> str:
    """The Markdown text of ``<out>/report.md`` from the files of a results directory."""
    r = read_results(out)
    out, run, study, slopes = r["out"], r["run"], r["study"], r["slopes"]
    with_estimator = r["with_estimator"]
    lines = _header(out, run, study, slopes)
    lines += _verdict(study, slopes, r["checks"])
    lines += _convergence(out, study, slopes, r["summary"], r["verdicts"],
                          with_estimator, r["estimated"])
    lines += _weights(study, r["summary"], slopes)
    lines += _chains(study, r["summary"])
    lines += _accuracy(study, r["accuracy"], r["summary"], with_estimator)
    lines += _variance(study, r["variance"], slopes, with_estimator)
    lines += _quality(out, r["quality_slopes"])
    lines += _crossover(study, r["crossover"], with_estimator)
    lines += tolerance_report_section(out)
    while lines and lines[-1] == "":
        lines.pop()
    return "\n".join(lines) + "\n"


def write_report(out) -> Path:
    """Write ``<out>/report.md`` atomically (see :func:`build_report`); returns its path."""

    out = Path(out)
    text = build_report(out)
    path = out / REPORT_NAME
    atomic_write_text(path, text)
    return path


# ---- shared with mcqcl.report.html: the same numbers, order and wording ---------------
number_text = _g
"""3 significant digits; NaN as a dash."""
slope_text = _slope
n_text = _n
seconds_text = _seconds
plain_text = _text
short_text = _short
cell_key = _cell_key
status_text = _status_text
study_groups = _groups
in_group = _in_group
in_study_order = _ordered
DASH = _DASH


__all__ = ["REPORT_NAME", "build_report", "write_report", "read_results"]
