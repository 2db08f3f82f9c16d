"""Run a study: plan -> limits -> fused estimates cell by cell -> tables, plots, run.json.

The study is validated, planned and checked against the limits (:mod:`mcqcl.limits`),
and the output directory chosen (:func:`mcqcl.results.store.choose_target`: an existing results
directory is never overwritten without ``force``), before anything is written. Every
completed cell is written atomically with a checksum to ``<out>/cells/<cell_id>.csv``
before the next starts and appended to trials.csv, so an interrupted run leaves
everything it finished readable and ``--resume`` skips it. run.json says whether the run
is ``running``, ``complete``, ``failed`` or ``interrupted``.
"""
from __future__ import annotations

import datetime as _dt
import json
import numbers
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__, analysis, codegen, limits
from ..catalog import estimators
from ..report import plots
from ..results import schema as results_schema, store
from ..analysis.check import CHECKS_FILE
from ..study.config import (DEFAULT_UNIT_SAMPLES, Cell, Study, check_scheduler, load_study,
                            parse_study)
from ..errors import McqclTypeError, McqclValueError, short
from .builds import build_programs, build_workers  # noqa: F401 (runner.build_* stay)
from .executor import make_executor, plan_references
from .progress import CLOCK, StudyProgress
from ..results.store import atomic_csv, atomic_write_text
from ..analysis.tolerance import is_tolerance_expectation
from .tolerance import study_tolerance

TRIAL_COLUMNS = results_schema.TRIALS_CSV_COLUMNS
"""The columns of trials.csv and cells/*.csv (:mod:`mcqcl.results.schema`)."""
KEYS = analysis.CELL_KEYS + ["estimator"]
"""The cell keys of every table: an estimator is one more axis of a study."""


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def cell_keys(cell: Cell) -> dict:
    """The columns every trials.csv row of a cell has in common."""
    return {"sampler": cell.sampler, "randomize": cell.randomize,
            "integrand": cell.integrand, "d": cell.d, "estimator": cell.estimator}


def run_references(cells: list[Cell], executor, quiet: bool = False) -> dict:
    """Run the estimated scene references the cells need on the executor's device(s)
    before any cell (validation ran none), reporting "scene references i/n"."""
    jobs = plan_references(cells)
    if not jobs:
        return {}
    progress = StudyProgress(quiet)
    try:
        out = executor.references(
            jobs, lambda i, n: progress.step("scene references", i, n))
    except BaseException:
        progress.abandon()
        raise
    progress.close()
    return out


def _rule_window_slope(cell, summary: pd.DataFrame) -> float:
    """For a tensor rule of order r: the slope the model error = C h^r (h = 1/m, m the
    panels) predicts over the cell's fit window, where N = nodes(m)^d. Far from the
    asymptotic -r/d when the grid per axis is small (high d)."""
    from ..catalog.quadrature import RULES

    rule = RULES.get(cell.sampler)
    if rule is None or rule.order is None or not np.isfinite(cell.n_lo):
        return float("nan")
    sel = summary[(summary.sampler == cell.sampler) & (summary.randomize == cell.randomize)
                  & (summary.integrand == cell.integrand) & (summary.d == cell.d)
                  & (summary.estimator == cell.estimator)
                  & (summary.n >= cell.n_lo) & (summary.n <= cell.n_hi)]
    ns = np.unique(sel.n.to_numpy())
    if len(ns) < 2:
        return float("nan")
    ms = []
    for n in ns:
        k = round(n ** (1.0 / cell.d))
        ms.append(next(m for m in range(rule.min_m, k + 2) if rule.nodes_for(m) == k))
    return float(np.polyfit(np.log(ns), -rule.order * np.log(ms), 1)[0])


def _local_slopes(cell, summary: pd.DataFrame) -> str:
    """Spectral rules: the first and last local log-log slopes above the rounding floor
    (a steepening sequence says "geometric", which no single power law describes)."""
    sel = summary[(summary.sampler == cell.sampler) & (summary.randomize == cell.randomize)
                  & (summary.integrand == cell.integrand) & (summary.d == cell.d)
                  & (summary.estimator == cell.estimator)]
    sel = sel[sel.rmse > analysis.ROUNDING_FLOOR * sel.exact.abs()].sort_values("n")
    if len(sel) < 3:
        return "geometric convergence: too few N above the rounding floor for local slopes"
    x, y = np.log(sel.n.to_numpy(float)), np.log(sel.rmse.to_numpy(float))
    local = np.diff(y) / np.diff(x)
    return (f"geometric convergence: local slope {local[0]:.2f} at N={int(sel.n.iloc[1])} "
            f"to {local[-1]:.2f} at N={int(sel.n.iloc[-1])}")


def analyse(out: Path, study: Study, trials: pd.DataFrame,
            progress: StudyProgress | None = None,
            on_tables=None) -> dict[str, pd.DataFrame]:
    """Write summary.csv, slopes.csv, accuracy_time.csv (and crossover.csv, variance.csv,
    checks) from the trials (``progress``: the phases' lines). ``on_tables(summary,
    slopes)``, when given, is called as soon as those two are final, before the rest is
    computed (the runner starts the plots there)."""
    progress = progress or StudyProgress(quiet=True)
    if "estimator" not in trials.columns:   # cells written before estimators existed
        trials = trials.assign(estimator="mc")
    trials["estimator"] = trials["estimator"].fillna("mc")
    if "exact_kind" not in trials.columns:
        trials = trials.assign(exact_kind="exact", exact_se=0.0)
    trials["exact_kind"] = trials["exact_kind"].fillna("exact")
    summary = analysis.efficiency(analysis.summarize(trials, cell_keys=KEYS))
    slopes = analysis.fit_slopes(trials, n_min=study.fit.get("n_min"),
                                 n_max=study.fit.get("n_max"), seed=study.seed,
                                 cell_keys=KEYS,
                                 on_cell=lambda k, n: progress.step("fitting slopes", k, n))
    progress.phase("accuracy and crossover tables")
    # The rate theory gives depends on the points' dimension, which an estimator may make
    # larger than the integrand's d (two-strategy MIS: 2 d), and on the smoothness class
    # of the resolved integrand (its family's, made rougher by the estimator's warps).
    cells = {(c.sampler, c.randomize, c.integrand, c.d, c.estimator): c for c in study.cells}
    theory = []
    for r in slopes.itertuples():
        c = cells.get((r.sampler, str(r.randomize), r.integrand, int(r.d), r.estimator))
        theory.append(analysis.theory_rate(
            r.sampler, r.randomize, r.integrand, c.sampler_d if c else int(r.d),
            estimator=r.estimator, smoothness=c.smoothness if c else None))
    slopes["theory_slope"] = [t[0] for t in theory]
    slopes["theory"] = [t[1] for t in theory]
    slopes["window_slope"] = [_rule_window_slope(r, summary) for r in slopes.itertuples()]
    for i, r in enumerate(slopes.itertuples()):
        if "geometric" in r.theory:
            slopes.loc[slopes.index[i], "note"] = "; ".join(
                x for x in [str(r.note) if isinstance(r.note, str) else "",
                            _local_slopes(r, summary)] if x)
    # Where theory and measurement part (status below_theory, theory_gap); expectations
    # are checked on the final status, as mcqcl check reads it from slopes.csv.
    slopes = analysis.flag_below_theory(slopes)
    # Slope expectations here; those on tolerance runs after the runs
    # (mcqcl.execute.tolerance.write_tolerance_checks), each keeping its index in `expect`.
    slope_idx = [i for i, e in enumerate(study.expect) if not is_tolerance_expectation(e)]
    checks = (analysis.check_expectations(slopes, [study.expect[i] for i in slope_idx])
              if slope_idx else pd.DataFrame())
    if not checks.empty:
        checks["expectation"] = [slope_idx[j] for j in checks["expectation"]]
    slopes["expectation"] = ""
    slopes["passed"] = pd.Series([pd.NA] * len(slopes), dtype="boolean")
    if not checks.empty:
        matched = checks.dropna(subset=["sampler"])
        for key, grp in matched.groupby(analysis.CELL_KEYS):
            mask = (slopes[analysis.CELL_KEYS] == pd.Series(key, index=analysis.CELL_KEYS)).all(axis=1)
            slopes.loc[mask, "expectation"] = "; ".join(grp["condition"])
            slopes.loc[mask, "passed"] = bool(grp["passed"].all())
    # Every table says how its reference was obtained ("estimated": errors are against a
    # long reference run, not a closed form; exact_se is its standard error).
    ref = trials.groupby(KEYS, dropna=False)[["exact_kind", "exact_se"]].first().reset_index()
    summary = summary.merge(ref, on=KEYS, how="left")
    slopes = slopes.merge(ref, on=KEYS, how="left")
    # The cell's build (and first launch) seconds, apart from every seconds column.
    if "build_seconds" not in trials.columns:
        trials = trials.assign(build_seconds=np.nan)
    build = trials.groupby(KEYS, dropna=False)[["build_seconds"]].first().reset_index()
    summary = summary.merge(build, on=KEYS, how="left")
    if on_tables is not None:
        on_tables(summary, slopes)
    acc = analysis.accuracy_vs_time(summary, slopes, targets=study.targets, cell_keys=KEYS,
                                   relative_targets=study.relative_targets)
    cross = analysis.crossover(summary, slopes, cell_keys=KEYS)
    variance = estimators.variance_table(
        trials, seed=study.seed,
        on_group=lambda k, n: progress.step("variance table", k, n))
    with CLOCK.timed("io"):
        if not variance.empty:
            atomic_csv(out / "variance.csv", variance)
        if not cross.empty:
            atomic_csv(out / "crossover.csv", cross)
        atomic_csv(out / "summary.csv", summary)
        atomic_csv(out / "slopes.csv", slopes)
        atomic_csv(out / "accuracy_time.csv", acc)
        if study.expect:   # evaluated once: mcqcl check and the reports read this file
            atomic_csv(out / CHECKS_FILE, checks)
    return {"summary": summary, "slopes": slopes, "accuracy": acc, "checks": checks}


def executor_spec(study: Study, scheduler: str | None = None) -> dict:
    """The study's executor, or the one ``scheduler`` names (``--scheduler``): ``local``
    (in-process), ``local:N`` or a Dask scheduler address."""
    spec = dict(study.executor)
    if scheduler is None:
        return spec
    address = check_scheduler(scheduler, "--scheduler")
    if address == "local":
        return {"type": "local"}
    return {"type": "dask", "address": address,
            "unit_samples": spec.get("unit_samples", DEFAULT_UNIT_SAMPLES)}


def run_study(study, out: str | Path | None = None, *, device=None, resume: bool = False,
              quiet: bool = False, make_plots: bool = True,
              scheduler: str | None = None, trusted_code: bool = False,
              force: bool = False, max_samples: int | None = None,
              max_memory: int | None = None) -> Path:
    """Run a study (a path, a parsed mapping or a :class:`Study`) and write its results.

    ``scheduler`` overrides the study's ``executor``: ``"local"`` runs in this process,
    ``"local:N"`` on a Dask LocalCluster of N worker processes, and an address such as
    ``"tcp://host:8786"`` on an existing Dask cluster (``pip install mcqcl[dask]``); the
    results are the same bit for bit. ``trusted_code`` allows raw OpenCL C (``opencl``
    keys) in a study given as a path or mapping. Returns the output directory (default
    ``results/<name>/``).

    An existing, non-empty ``out`` is refused unless ``resume`` (it holds a run of the
    same study: its valid cells are kept) or ``force`` (it holds an mcqcl run, which the
    new one replaces once it is complete). ``max_samples`` (default
    :data:`mcqcl.limits.DEFAULT_MAX_SAMPLES`) and ``max_memory`` (bytes per pass, default
    :data:`mcqcl.limits.DEFAULT_MAX_MEMORY`) bound the study before it runs.
    """
    from .lecture import file_kind, kind_of

    if (file_kind(study) if isinstance(study, (str, Path)) else kind_of(study)) is not None:
        from .lecture import run  # a study with a 'kind' (docs/lecture.md): no cells
        return run(study, out, device=device, force=force, quiet=quiet,
                   make_plots=make_plots)
    if isinstance(study, (str, Path)):
        study = load_study(study, trusted_code=trusted_code)
    elif isinstance(study, dict):
        study = parse_study(study, trusted_code=trusted_code)
    elif not isinstance(study, Study):
        raise McqclTypeError(f"study: expected a path, a mapping or a Study, got "
                             f"{type(study).__name__}")
    for flag, value in (("resume", resume), ("force", force), ("quiet", quiet),
                        ("make_plots", make_plots)):
        if not isinstance(value, bool):
            raise McqclTypeError(f"{flag}: expected True or False, got {short(value)}")
    for flag, value in (("max_samples", max_samples), ("max_memory", max_memory)):
        if value is not None and (isinstance(value, bool) or not isinstance(
                value, numbers.Real) or not value >= 1 or value == float("inf")):
            raise McqclValueError(f"{flag}: expected a positive number, got {short(value)}")
    with CLOCK.timed("plan"):
        limits.check_study(study, max_samples=max_samples, max_memory=max_memory)
    if out is None:
        out = Path("results") / study.name
    elif not isinstance(out, (str, os.PathLike)):
        raise McqclTypeError(f"out: expected a directory path, got {type(out).__name__}")
    target = store.choose_target(out, store.study_hash(study.resolved()), resume=resume,
                                 force=force)
    spec = executor_spec(study, scheduler)
    # The plot workers start now, while the programs build and the cells run, not after.
    pool = None
    if make_plots:
        with CLOCK.timed("plots"):
            pairs = len({(c.integrand, c.d) for c in study.cells})
            pool = plots.PlotPool(plots.plot_workers(plots.expected_plots(pairs)))
    # Connect (or start the cluster) before anything is written: a missing Dask or an
    # unreachable scheduler leaves no trace.
    try:
        with CLOCK.timed("setup"):
            executor = make_executor(spec, device)
    except BaseException:
        if pool is not None:
            pool.close()
        raise
    try:
        # Every program is built (and first launched) before the output directory is
        # touched: a kernel that does not compile leaves no trace, and no cell's
        # seconds pay for a build.
        cells_dir = target.work / "cells"
        pending = [c for c in study.cells if not (
            target.mode == "resume" and (cells_dir / f"{c.cell_id}.csv").exists())]
        with CLOCK.timed("build"):
            builds = build_programs(pending, executor.build_device(), quiet)
        with CLOCK.timed("device"):   # estimated scene references: device passes
            run_references(pending, executor, quiet)
        try:
            _run(study, target, executor, quiet, make_plots, builds, pool)
        except BaseException:
            target.abandon()
            raise
        with CLOCK.timed("io"):
            target.finish()
        return target.out
    finally:
        executor.close()
        if pool is not None:
            with CLOCK.timed("plots"):
                pool.close()


def _mark(work: Path, run: dict, status: str, exc: BaseException | None = None) -> None:
    """Record how the run ended in run.json (best effort: the original error matters)."""
    run.update(end=_now(), status=status)
    if exc is not None:
        run["error"] = short(str(exc) or type(exc).__name__, 2000)
    try:
        atomic_write_text(work / "run.json", json.dumps(run, indent=2, default=str))
    except OSError as err:  # pragma: no cover - a full disk
        print(f"mcqcl: warning: run.json not updated ({err})", file=sys.stderr)


def _run(study: Study, target, executor, quiet: bool, make_plots: bool,
         builds: tuple[dict, dict] = ({}, {}), pool=None) -> Path:
    out = target.work
    resume = target.mode == "resume"
    cells_dir = out / "cells"
    try:
        cells_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise store.OutputError(f"--out {short(str(target.out))}: cannot create it "
                                f"({exc.strerror})") from None
    devices = executor.devices()
    run = {"mcqcl_version": __version__, "kernels_version": codegen.kernels_version(),
           "device": devices[0] if devices else None, "python": sys.version.split()[0],
           "platform": platform.platform(), "seed": study.seed, "start": _now(),
           "end": None, "status": "running", "resumed": resume,
           "executor": executor.describe(),
           "cells": len(study.cells), "build": builds[1], "study": study.resolved(),
           "study_sha256": store.study_hash(study.resolved())}
    try:
        with CLOCK.timed("io"):
            atomic_write_text(out / "run.json", json.dumps(run, indent=2, default=str))
            wanted = {c.cell_id for c in study.cells}
            for stale in cells_dir.glob("*.csv"):
                if not resume or stale.stem not in wanted:
                    store.remove_cell(cells_dir, stale.stem)
            if study.source:
                atomic_write_text(out / "study.yaml", study.source)
        return _run_cells(study, out, executor, quiet, make_plots, resume, run, builds[0],
                          pool)
    except KeyboardInterrupt as exc:
        _mark(out, run, "interrupted", exc)
        raise
    except BaseException as exc:
        _mark(out, run, "failed", exc)
        raise


def _run_cells(study: Study, out: Path, executor, quiet: bool, make_plots: bool,
               resume: bool, run: dict, build_of: dict, pool=None) -> Path:
    cells_dir = out / "cells"
    frames: dict[str, pd.DataFrame] = {}
    todo: list[Cell] = []
    for cell in study.cells:
        if resume:
            with CLOCK.timed("io"):
                got = store.read_cell(cells_dir, cell.cell_id,
                                      limits.expected_passes(cell)[1], TRIAL_COLUMNS,
                                      cell_keys(cell))
            if got is not None:
                frames[cell.cell_id] = got
                continue
        todo.append(cell)

    bodies: dict[str, str] = {}   # cell id -> its CSV rows (this run's cells)

    def combined() -> pd.DataFrame:
        # Plan order, whatever order the cells completed (or were resumed) in.
        return pd.concat([frames[c.cell_id] for c in study.cells if c.cell_id in frames],
                         ignore_index=True)

    # trials.csv grows by appending each completed cell (rewriting it per cell would be
    # quadratic in the cells); it is rewritten in plan order at the end. cells/ holds
    # the atomic copy that --resume reads.
    trials_path = out / "trials.csv"
    with CLOCK.timed("io"):
        if frames:
            atomic_csv(trials_path, combined().reindex(columns=TRIAL_COLUMNS))
        else:
            atomic_write_text(trials_path, ",".join(TRIAL_COLUMNS) + "\n")
    progress = StudyProgress(quiet)
    bar = progress.samples_bar(sum(c.samples for c in todo), len(study.cells))
    done = len(study.cells) - len(todo)
    t_start = time.perf_counter()
    try:
        results = iter(executor.run(todo, study.seed,
                                    bar.update if bar is not None else lambda n: None))
        while True:
            with CLOCK.timed("device"):   # the device passes (and the host work in them)
                item = next(results, None)
            if item is None:
                break
            cell, df = item
            if cell.cell_id in build_of:   # measured on this host before the run
                df["build_seconds"] = build_of[cell.cell_id]
            with CLOCK.timed("io"):
                text = store.write_cell(cells_dir, cell.cell_id, df)
                frames[cell.cell_id] = df
                if list(df.columns) == TRIAL_COLUMNS:   # its rows, formatted once
                    bodies[cell.cell_id] = text.partition("\n")[2]
                with open(trials_path, "a") as fh:
                    if cell.cell_id in bodies:
                        fh.write(bodies[cell.cell_id])
                    else:
                        df.reindex(columns=TRIAL_COLUMNS).to_csv(
                            fh, header=False, index=False, float_format=store.FLOAT_FORMAT)
            done += 1
            if bar is not None:
                bar.set_description(f"cells {done}/{len(study.cells)}")
    finally:
        if bar is not None:
            bar.close()
    devices = executor.devices()
    executor.close()  # free the workers before the analysis
    with CLOCK.timed("io"):
        trials = combined()
        if all(c.cell_id in bodies for c in study.cells):
            # the cells' own rows in plan order: the bytes to_csv of `trials` writes
            # (tests/test_runner_io.py), without formatting every number again
            atomic_write_text(out / "trials.csv", ",".join(TRIAL_COLUMNS) + "\n" + "".join(
                bodies[c.cell_id] for c in study.cells))
        else:
            atomic_csv(out / "trials.csv", trials)
    progress.phase("summary")
    jobs = []

    def start_plots(summary, slopes):
        # rendered in worker processes while the rest of the tables are computed
        with CLOCK.timed("plots"):
            jobs.append(plots.start_study_plots(
                summary, slopes, out / "plots",
                integrand_params={g["name"]: plots.integrand_params(g)
                                  for g in study.integrands}, pool=pool))

    try:
        with CLOCK.timed("analysis"):
            analyse(out, study, trials, progress,
                    on_tables=start_plots if make_plots else None)
        if jobs:
            with CLOCK.timed("plots"):
                jobs[0].wait(on_plot=lambda k, total: progress.step("plots", k, total))
    finally:
        if jobs:
            jobs[0].cancel()
    if study.metrics:  # quality.csv, quality_slopes.csv, plots/discrepancy_*.png
        from .metrics import study_quality

        progress.phase("point-set quality")
        dev = getattr(executor, "dev", getattr(executor, "device", None))
        with CLOCK.timed("quality"):
            study_quality(study, out, device=dev, make_plots=make_plots)
    if study.tolerances:  # tolerance.csv, tolerance_summary.csv (mcqcl.execute.tolerance)
        progress.phase("integration to a tolerance")
        with CLOCK.timed("tolerance"):
            study_tolerance(study, out, device=getattr(executor, "dev",
                                                       getattr(executor, "device", None)),
                            make_plots=make_plots,
                            on_run=lambda k, n: progress.step("integration to a tolerance",
                                                              k, n))
    progress.phase("report")
    run.update(end=_now(), status="complete",
               seconds=round(time.perf_counter() - t_start, 3))
    if devices:
        run["device"] = devices[0]
    if len(devices) > 1:
        run["devices"] = devices
    with CLOCK.timed("io"):
        atomic_write_text(out / "run.json", json.dumps(run, indent=2, default=str))
    # report.md and report.html, from the files above: a failure here must not cost
    # the results
    with CLOCK.timed("report"):
        from ..report.html import write_reports

        write_reports(out)
    progress.close()
    return out
