"""Run a study: plan -> fused estimates cell by cell -> tables, plots, run.json.

Every completed cell is written atomically to ``<out>/cells/<cell_id>.csv`` before the
next starts, and the combined tables are rebuilt after each cell, so an interrupted run
leaves everything it finished readable and ``--resume`` skips it.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import sys
import time
from pathlib import Path

import pandas as pd

from . import __version__, analysis, api, codegen, plots
from .config import Cell, Study, load_study, parse_study
from .device import get_device

TRIAL_COLUMNS = ["sampler", "randomize", "integrand", "d", "n", "trial", "estimate",
                 "exact", "error", "seconds", "n_requested"]


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def _atomic_csv(path: Path, frame: pd.DataFrame) -> None:
    _atomic_write_text(path, frame.to_csv(index=False, float_format="%.17g"))


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _progress(total_samples: int, total_cells: int, quiet: bool):
    if quiet:
        return None
    from tqdm import tqdm

    return tqdm(total=total_samples, unit="sample", unit_scale=True, file=sys.stderr,
                desc=f"cells 0/{total_cells}", dynamic_ncols=True, smoothing=0.1)


def run_cell(cell: Cell, seed: int, dev) -> pd.DataFrame:
    """The trials of one cell, as the trials.csv rows."""
    df = api.estimate(cell.integrand_spec, cell.sampler, d=cell.d, n=list(cell.ns),
                      trials=cell.trials, randomize=cell.randomize, seed=seed, device=dev)
    df["integrand"] = cell.integrand
    return df[TRIAL_COLUMNS]


def analyse(out: Path, study: Study, trials: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Write summary.csv, slopes.csv, accuracy_time.csv and plots/ from the trials."""
    summary = analysis.efficiency(analysis.summarize(trials))
    slopes = analysis.fit_slopes(trials, n_min=study.fit.get("n_min"),
                                 n_max=study.fit.get("n_max"), seed=study.seed)
    checks = (analysis.check_expectations(slopes, study.expect) if study.expect
              else pd.DataFrame())
    theory = [analysis.theory_rate(r.sampler, r.randomize, r.integrand, int(r.d))
              for r in slopes.itertuples()]
    slopes["theory_slope"] = [t[0] for t in theory]
    slopes["theory"] = [t[1] for t in theory]
    slopes["expectation"] = ""
    slopes["passed"] = pd.Series([pd.NA] * len(slopes), dtype="boolean")
    if not checks.empty:
        matched = checks.dropna(subset=["sampler"])
        for key, grp in matched.groupby(analysis.CELL_KEYS):
            mask = (slopes[analysis.CELL_KEYS] == pd.Series(key, index=analysis.CELL_KEYS)).all(axis=1)
            slopes.loc[mask, "expectation"] = "; ".join(grp["condition"])
            slopes.loc[mask, "passed"] = bool(grp["passed"].all())
    acc = analysis.accuracy_vs_time(summary, slopes, targets=study.targets)
    _atomic_csv(out / "summary.csv", summary)
    _atomic_csv(out / "slopes.csv", slopes)
    _atomic_csv(out / "accuracy_time.csv", acc)
    return {"summary": summary, "slopes": slopes, "accuracy": acc, "checks": checks}


def run_study(study, out: str | Path | None = None, *, device=None, resume: bool = False,
              quiet: bool = False, make_plots: bool = True) -> Path:
    """Run a study (a path, a parsed mapping or a :class:`Study`) and write its results.

    Returns the output directory (default ``results/<name>/``).
    """
    if isinstance(study, (str, Path)):
        study = load_study(study)
    elif isinstance(study, dict):
        study = parse_study(study)
    out = Path(out) if out is not None else Path("results") / study.name
    dev = get_device(device)
    cells_dir = out / "cells"
    cells_dir.mkdir(parents=True, exist_ok=True)
    wanted = {c.cell_id for c in study.cells}
    for stale in cells_dir.glob("*.csv"):
        if not resume or stale.stem not in wanted:
            stale.unlink()
    if study.source:
        _atomic_write_text(out / "study.yaml", study.source)
    run = {"mcqcl_version": __version__, "kernels_version": codegen.kernels_version(),
           "device": dev.describe(), "python": sys.version.split()[0],
           "platform": platform.platform(), "seed": study.seed, "start": _now(),
           "end": None, "status": "running", "resumed": resume,
           "cells": len(study.cells), "study": study.resolved()}
    _atomic_write_text(out / "run.json", json.dumps(run, indent=2, default=str))

    frames: list[pd.DataFrame] = []
    todo: list[Cell] = []
    for cell in study.cells:
        path = cells_dir / f"{cell.cell_id}.csv"
        if resume and path.exists():
            frames.append(pd.read_csv(path))
        else:
            todo.append(cell)
    bar = _progress(sum(c.samples for c in todo), len(study.cells), quiet)
    done = len(study.cells) - len(todo)
    t_start = time.perf_counter()
    try:
        for cell in todo:
            df = run_cell(cell, study.seed, dev)
            _atomic_csv(cells_dir / f"{cell.cell_id}.csv", df)
            frames.append(df)
            _atomic_csv(out / "trials.csv", pd.concat(frames, ignore_index=True))
            done += 1
            if bar is not None:
                bar.set_description(f"cells {done}/{len(study.cells)}")
                bar.update(cell.samples)
    finally:
        if bar is not None:
            bar.close()
    trials = pd.concat(frames, ignore_index=True)
    _atomic_csv(out / "trials.csv", trials)
    results = analyse(out, study, trials)
    if make_plots:
        plots.write_study_plots(results["summary"], results["slopes"], out / "plots")
    run.update(end=_now(), status="complete",
               seconds=round(time.perf_counter() - t_start, 3))
    _atomic_write_text(out / "run.json", json.dumps(run, indent=2, default=str))
    return out
