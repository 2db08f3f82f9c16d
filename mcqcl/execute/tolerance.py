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

report.md gets a section from these files (:func:`report_section`)."""
from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from ..analysis.tolerance import (
    COLUMNS,
    SKIP_COLUMNS,
    check_tolerance_expectations,
    is_tolerance_expectation,
    summarize,
)
from ..catalog.integrands import resolve_integrand
from ..cone import N_LIMIT as CONE_N_LIMIT
from ..errors import McqclValueError
from ..integrate import CONE_CRITERIA, criteria_for, integrate, prepare_programs
from ..report.tolerance import write_tolerance_plots
from ..results.store import atomic_csv
from ..study.config import Study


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
            prepared = False   # the cell's programs for this criterion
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
                if not prepared:
                    # the programs first, so that no run's seconds hold a compile
                    prepared = True
                    try:
                        prepare_programs(cell.integrand_spec, cell.sampler, d=cell.d,
                                         criterion=criterion, randomize=cell.randomize,
                                         device=device)
                    except McqclValueError:
                        pass   # the run below says it, as it did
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
    from ..analysis.check import CHECKS_FILE, read_checks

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
