"""Integrate to a tolerance in a study: the ``tolerances:`` key of a study file.

When a study names ``tolerances: {absolute: [1e-3], relative: [1e-2]}`` the runner calls
:func:`study_tolerance` after the cells: every cell (sampler, randomize, integrand, d,
estimator) runs every criterion of :func:`mcqcl.integrate.criteria_for` its sampler
admits (restricted to ``tolerances.criteria``), at each tolerance,
``replications_of_run`` times with independent randomizations (run r takes the trials
[r k, (r + 1) k) of the study's seed, k = 1 for clt and mc_guaranteed, ``replications``
for rqmc_t; the tolerances of one run share its randomization), and writes

* ``tolerance.csv``: one row per run: the cell keys, ``criterion, tolerance_kind``
  (absolute or relative), ``tolerance``, ``run, estimate, exact, bound`` (the half-width
  the criterion claims), ``target`` (the half-width the truth demands: the tolerance, or
  tolerance x |exact| for a relative one), ``error`` (estimate - exact), ``covered``
  (|error| <= target), ``n`` (samples, all replications), ``seconds``, ``stopped_by``
  (tolerance, n_max, or non_finite) and ``alpha``;
* ``tolerance_summary.csv``: per cell, criterion and tolerance: ``runs``, ``covered``,
  ``coverage`` with its Clopper-Pearson 95% interval ``coverage_low, coverage_high``,
  ``nominal`` (1 - alpha), ``below_nominal`` (the interval lies below it), the medians
  of ``n``, ``seconds`` and ``bound``, and ``stopped_by_n_max`` (runs that hit the
  budget);
* ``tolerance_skipped.csv``: cells that run no criterion (a deterministic point set), and
  criteria refused for a cell's estimator, with why;
* ``plots/tolerance_coverage.png`` and ``plots/tolerance_seconds_<integrand>_d<d>.png``
  (:func:`write_tolerance_plots`).

report.md gets a section from these files (:func:`report_section`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from .config import Study
from .errors import McqclValueError
from .cone import N_LIMIT as CONE_N_LIMIT
from .integrate import CONE_CRITERIA, criteria_for, integrate
from .integrands import resolve_integrand
from .store import atomic_csv

KEYS = ["sampler", "randomize", "integrand", "d", "estimator"]
GROUP = KEYS + ["criterion", "tolerance_kind", "tolerance"]
COLUMNS = GROUP[:-1] + ["tolerance", "run", "estimate", "exact", "bound", "target", "error",
                        "covered", "n", "seconds", "stopped_by", "alpha"]
SUMMARY_COLUMNS = GROUP + ["runs", "covered", "coverage", "coverage_low", "coverage_high",
                           "nominal", "below_nominal", "median_n", "median_seconds",
                           "median_bound", "stopped_by_n_max"]
SKIP_COLUMNS = KEYS + ["criterion", "tolerance_kind", "reason"]


def _tolerances(spec: dict) -> list[tuple[str, float]]:
    return ([("absolute", t) for t in spec["absolute"]]
            + [("relative", t) for t in spec["relative"]])


def _skip_reason(cell, criterion: str, kind: str) -> str | None:
    if criterion not in criteria_for(cell.sampler, cell.randomize):
        return (f"{criterion} does not apply to {cell.sampler} with randomize "
                f"{cell.randomize}" + (" (deterministic)" if cell.deterministic else ""))
    if criterion in ("clt", "mc_guaranteed") or criterion in CONE_CRITERIA:
        f = resolve_integrand(cell.integrand_spec, cell.d, reference=False)
        if f.channels != 1:
            return (f"{criterion} needs a one-channel integrand; estimator {f.estimator} "
                    f"sums {f.channels} channels")
    return None


def _n_max(spec: dict, criterion: str) -> int:
    """The study's budget; the cone criteria keep every value and take at most
    :data:`mcqcl.cone.N_LIMIT` (docs/integrate.md)."""
    return min(spec["n_max"], CONE_N_LIMIT) if criterion in CONE_CRITERIA else spec["n_max"]


def run_tolerances(study: Study, device=None,
                   on_run=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The rows of tolerance.csv and tolerance_skipped.csv for a study's cells;
    ``on_run(done, total)`` is called after each run (progress)."""
    spec = study.tolerances
    rows, skipped = [], []
    total = spec["runs"] * sum(
        1 for cell in study.cells for criterion in spec["criteria"]
        for kind, _ in _tolerances(spec) if _skip_reason(cell, criterion, kind) is None)
    done = 0
    for cell in study.cells:
        keys = [cell.sampler, cell.randomize, cell.integrand, cell.d, cell.estimator]
        runnable = [c for c in spec["criteria"]
                    if c in criteria_for(cell.sampler, cell.randomize)]
        for criterion in spec["criteria"]:
            k = spec["replications"] if criterion == "rqmc_t" else 1
            for kind, tol in _tolerances(spec):
                reason = _skip_reason(cell, criterion, kind)
                if reason:
                    # a criterion made for other samplers is no news; a cell that runs
                    # nothing, or a criterion refused for its estimator, is
                    if not runnable or criterion in runnable:
                        if (keys + [criterion, kind, reason]) not in skipped:
                            skipped.append(keys + [criterion, kind, reason])
                    continue
                tols = {"abs_tol": tol} if kind == "absolute" else {"rel_tol": tol}
                for run in range(spec["runs"]):
                    done += 1
                    if on_run is not None:
                        on_run(done, total)
                    try:
                        r = integrate(cell.integrand_spec, cell.sampler, d=cell.d,
                                      criterion=criterion, randomize=cell.randomize,
                                      seed=study.seed, trial_first=run * k,
                                      alpha=spec["alpha"], n_max=_n_max(spec, criterion),
                                      replications=spec["replications"], device=device,
                                      **tols)
                    except McqclValueError as exc:
                        if "non-finite" not in str(exc):
                            raise
                        rows.append(keys + [criterion, kind, tol, run] + [math.nan] * 6
                                    + [False, 0, math.nan, "non_finite", spec["alpha"]])
                        continue
                    target = tol if kind == "absolute" else tol * abs(r.exact)
                    err = r.error
                    rows.append(keys + [criterion, kind, tol, run, r.estimate, r.exact,
                                        r.bound, target, err,
                                        bool(abs(err) <= target) if err == err else False,
                                        r.n, r.seconds, r.stopped_by, r.alpha])
    return (pd.DataFrame(rows, columns=COLUMNS), pd.DataFrame(skipped, columns=SKIP_COLUMNS))


def coverage_interval(covered: int, runs: int, level: float = 0.95) -> tuple[float, float]:
    """Clopper-Pearson interval of a binomial proportion."""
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


def study_tolerance(study: Study, out: Path, device=None, make_plots: bool = True,
                    on_run=None) -> pd.DataFrame:
    """Run a study's ``tolerances`` and write tolerance.csv, tolerance_summary.csv,
    tolerance_skipped.csv and (``make_plots``) the plots; returns the summary."""
    rows, skipped = run_tolerances(study, device, on_run)
    atomic_csv(Path(out) / "tolerance.csv", rows)
    atomic_csv(Path(out) / "tolerance_skipped.csv", skipped)
    summary = summarize(rows)
    atomic_csv(Path(out) / "tolerance_summary.csv", summary)
    if make_plots and not summary.empty:
        write_tolerance_plots(summary, Path(out) / "plots")
    if any(is_tolerance_expectation(e) for e in study.expect):
        write_tolerance_checks(Path(out), summary, study.expect)
    return summary


def write_tolerance_checks(out: Path, summary: pd.DataFrame, expect: list[dict]) -> None:
    """Add the tolerance expectations' verdict to checks.csv (evaluated once, here,
    after the runs; the runner wrote the slope expectations' rows before them)."""
    from .check import CHECKS_FILE, read_checks

    rows = check_tolerance_expectations(summary, expect)
    try:
        prev = read_checks(out)
    except (KeyError, pd.errors.EmptyDataError):   # the runner's empty table
        prev = None
    if prev is not None and not prev.empty:
        mine = {i for i, e in enumerate(expect) if is_tolerance_expectation(e)}
        prev = prev[~prev["expectation"].isin(mine)]   # a second call replaces its rows
        rows = pd.concat([prev, rows], ignore_index=True)
    rows = rows.sort_values("expectation", kind="stable").reset_index(drop=True)
    atomic_csv(out / CHECKS_FILE, rows)


def _label(r) -> str:
    return f"{r['tolerance']:g} {'abs' if r['tolerance_kind'] == 'absolute' else 'rel'}"


def write_tolerance_plots(summary: pd.DataFrame, plots: Path) -> list[Path]:
    """``tolerance_coverage.png`` (coverage and its 95% interval per cell and tolerance,
    one panel per criterion, the nominal level dashed) and, per integrand and d,
    ``tolerance_seconds_<integrand>_d<d>.png`` (measured median seconds per tolerance,
    one line per sampler and criterion)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg   # deferred: heavy
    from matplotlib.figure import Figure

    from .plots import save_figure

    written = []
    crits = list(dict.fromkeys(summary["criterion"]))
    widest = int(summary["criterion"].value_counts().max())   # a panel's cells
    fig = Figure(figsize=(max(7.0, 0.22 * widest + 3), 3.2 * len(crits)))
    FigureCanvasAgg(fig)
    for k, crit in enumerate(crits):
        ax = fig.add_subplot(len(crits), 1, k + 1)
        g = summary[summary["criterion"] == crit].reset_index(drop=True)
        x = np.arange(len(g))
        cov = g["coverage"].to_numpy()
        err = [cov - g["coverage_low"].to_numpy(), g["coverage_high"].to_numpy() - cov]
        below = g["below_nominal"].astype(bool).to_numpy()
        ax.errorbar(x[~below], cov[~below], yerr=[e[~below] for e in err], fmt="o",
                    color="C0", capsize=2, label="coverage, 95% CI")
        ax.errorbar(x[below], cov[below], yerr=[e[below] for e in err], fmt="s",
                    color="C3", capsize=2, label="below nominal")
        for nominal in sorted(set(g["nominal"])):
            ax.axhline(nominal, color="k", ls="--", lw=0.8)
        ax.set_xticks(x)
        ax.set_xticklabels([f"{r['integrand']} d={r['d']} {r['sampler']}/{r['randomize']} "
                            f"{_label(r)}" for _, r in g.iterrows()], rotation=80,
                           fontsize=6)
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel("coverage")
        ax.set_title(f"{crit}: share of runs with |error| <= tolerance")
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = plots / "tolerance_coverage.png"
    save_figure(fig, path)
    written.append(path)
    for (integrand, d), g in summary.groupby(["integrand", "d"], sort=False):
        fig = Figure(figsize=(7.0, 4.5))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        labels = list(dict.fromkeys(_label(r) for _, r in g.iterrows()))
        for i, (key, line) in enumerate(g.groupby(["sampler", "randomize", "criterion"],
                                                  sort=False)):
            xs = [labels.index(_label(r)) for _, r in line.iterrows()]
            ax.plot(xs, line["median_seconds"], marker="osD^v<>pX*h"[i % 10],
                    label="/".join(key))
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels(labels)
        ax.set_yscale("log")
        ax.set_xlabel("tolerance")
        ax.set_ylabel("median seconds to stop (measured)")
        ax.set_title(f"{integrand}, d = {d}")
        ax.legend(fontsize=7)
        fig.tight_layout()
        name = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(integrand))
        path = plots / f"tolerance_seconds_{name}_d{d}.png"
        save_figure(fig, path)
        written.append(path)
    return written


def _g(v, digits: int = 3) -> str:
    return "—" if v != v else f"{v:.{digits}g}"


def report_section(out: Path) -> list[str]:
    """report.md's 'Integration to a tolerance' section ([] without the files)."""
    path = Path(out) / "tolerance_summary.csv"
    if not path.exists():
        return []
    s = pd.read_csv(path)
    lines = ["## Integration to a tolerance", "",
             "Each criterion run `runs` times with independent randomizations "
             "(tolerance.csv). *coverage*: the share of runs whose true error is within "
             "the tolerance, with its 95% Clopper-Pearson interval; **below** marks an "
             "interval entirely below the nominal level 1 - alpha. n and seconds are "
             "medians, measured (not extrapolated); *n_max*: runs that hit the budget "
             "(their bound is what was reached). See docs/integrate.md for what each "
             "criterion assumes.", ""]
    if s.empty:
        return lines + ["No criterion applies to any cell.", ""]
    if (Path(out) / "plots" / "tolerance_coverage.png").exists():
        lines += ["![coverage per criterion](plots/tolerance_coverage.png)", ""]
    for (integrand, d), g in s.groupby(["integrand", "d"], sort=False):
        lines += [f"### {integrand}, d = {d}", "",
                  "| cell | criterion | tolerance | coverage [95% CI] | nominal | median n "
                  "| median s | median bound | n_max |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for _, r in g.iterrows():
            cell = f"{r['sampler']}/{r['randomize']}" + (
                "" if r["estimator"] == "mc" else f" [{r['estimator']}]")
            tol = f"{r['tolerance']:g} ({'abs' if r['tolerance_kind'] == 'absolute' else 'rel'})"
            cov = (f"{r['coverage']:.3f} [{r['coverage_low']:.3f}, {r['coverage_high']:.3f}]"
                   + (" **below**" if r["below_nominal"] else ""))
            lines.append(f"| {cell} | {r['criterion']} | {tol} | {cov} | "
                         f"{r['nominal']:g} | {_g(r['median_n'])} | "
                         f"{_g(r['median_seconds'])} | {_g(r['median_bound'])} | "
                         f"{int(r['stopped_by_n_max'])}/{int(r['runs'])} |")
        lines.append("")
        name = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(integrand))
        if (Path(out) / "plots" / f"tolerance_seconds_{name}_d{d}.png").exists():
            lines += [f"![seconds per tolerance](plots/tolerance_seconds_{name}_d{d}.png)",
                      ""]
    skip = Path(out) / "tolerance_skipped.csv"
    if skip.exists():
        k = pd.read_csv(skip)
        if not k.empty:
            reasons = sorted(set(k["reason"]))
            lines += [f"Not run ({len(k)} cell x criterion pairs): "
                      + "; ".join(reasons) + ".", ""]
    return lines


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
