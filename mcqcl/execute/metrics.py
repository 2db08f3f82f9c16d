"""Point-set quality of a study's samplers: the ``metrics:`` key of a study file.

When a study names ``metrics: [l2_star, centered, wrap_around, mixture]`` (any subset),
the runner calls :func:`study_quality` after the cells: for every (sampler, randomize, d)
of the study and every N of its cells' ladders up to ``metrics_max_n`` (default 2^13), it
computes :func:`mcqcl.quality.discrepancy` of each trial's point set -- exactly the points
the estimator integrated with, ``mcqcl.points(sampler, n, d, randomize=..., seed=study
seed, trial=t)`` -- and writes

* ``quality.csv``: per (sampler, randomize, d, n, metric) the ``mean, std`` (ddof 1, NaN
  for one trial), ``min, max`` over ``trials`` trial point sets, and ``quantity``, what
  the number is (scipy.stats.qmc.discrepancy's conventions: L2-star is the square root
  of Warnock's formula, CD, WD and MD are *squared* discrepancies);
* ``quality_slopes.csv``: per (sampler, randomize, d, metric) the log-log slope of the
  mean discrepancy on N over the study's ``fit`` window, with a 95% bootstrap interval
  over trials (``ols`` t interval for one-trial sets), as in ``slopes.csv``;
* ``plots/discrepancy_<metric>.png``: mean discrepancy vs N, one panel per d, one line
  per (sampler, randomize), slopes and intervals in the legend.

Quadrature rules (weighted samplers) are skipped: a rule's quality is in its weights, and
the discrepancy of its bare nodes says nothing about it. Fixed-size designs (jittered,
latin_hypercube, multi_jittered, hammersley) use the design of each N the estimator used
(``n`` is the N used, as in ``trials.csv``). Deterministic sets (``randomize: none`` on
halton, hammersley, sobol, lattice) have one trial. Cost: O(n^2 d) per trial and metric,
about 0.1 s at n = 2^13, d = 8 on PoCL with 2 cores; ``metrics_trials`` (default 16)
caps the trials per set.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..study.config import METRICS, Study, metrics_spec
from ..catalog.registry import SAMPLERS
from ..results.store import atomic_csv

QUANTITY = {
    "l2_star": "L2-star discrepancy: sqrt of Warnock's formula (scipy 'L2-star')",
    "centered": "squared centered discrepancy CD^2 (scipy 'CD')",
    "wrap_around": "squared wrap-around discrepancy WD^2 (scipy 'WD')",
    "mixture": "squared mixture discrepancy MD^2 (scipy 'MD')",
}
"""What each number in quality.csv is (also its ``quantity`` column)."""

QUALITY_COLUMNS = ["sampler", "randomize", "d", "n", "metric", "mean", "std", "min", "max",
                   "trials", "quantity"]
SLOPE_KEYS = ["sampler", "randomize", "d", "metric"]


def _spec(study: Study) -> dict:
    return getattr(study, "metrics", None) or {}


# ---- what to compute -------------------------------------------------------------------
def quality_plan(study: Study) -> list[dict]:
    """The point sets :func:`study_quality` measures: one entry per (sampler, randomize,
    d) of the study's cells (quadrature rules skipped) with the N used by its cells' N
    ladders up to ``max_n`` and the trials (1 for a deterministic set, else the most any
    of its cells ran, at most ``metrics_trials``). ``d`` is the point set's dimension,
    the sampler's: an estimator may draw more uniforms than the integrand's d."""
    spec = _spec(study)
    if not spec:
        return []
    plan: dict[tuple, dict] = {}
    for cell in study.cells:
        s = SAMPLERS[cell.sampler]
        if s.weighted:
            continue
        d = getattr(cell, "sampler_d", cell.d)  # the point set's dimension (an estimator
        key = (cell.sampler, cell.randomize, d)  # may draw more uniforms than cell.d)
        entry = plan.setdefault(key, {"sampler": cell.sampler, "randomize": cell.randomize,
                                      "d": d, "trials": 0, "ns": set()})
        trials = 1 if cell.deterministic else min(cell.trials, spec["trials"])
        entry["trials"] = max(entry["trials"], trials)
        for n in cell.ns:
            used = s.design(n, d).n if s.grid else n
            if used <= spec["max_n"]:
                entry["ns"].add(int(used))
    out = []
    for key in sorted(plan):
        entry = plan[key]
        if entry["ns"]:
            entry["ns"] = sorted(entry["ns"])
            out.append(entry)
    return out


def quality_trials(study: Study, *, device=None) -> pd.DataFrame:
    """One row per (sampler, randomize, d, n, trial, metric) of :func:`quality_plan`:
    columns ``sampler, randomize, d, n, trial, metric, value``."""
    from ..api import points
    from ..device import get_device
    from ..quality import discrepancy

    spec = _spec(study)
    dev = get_device(device) if spec else None
    rows = []
    for entry in quality_plan(study):
        for n in entry["ns"]:
            for trial in range(entry["trials"]):
                x = points(entry["sampler"], n, entry["d"], randomize=entry["randomize"],
                           seed=study.seed, trial=trial, device=dev)
                for metric in spec["metrics"]:
                    rows.append((entry["sampler"], entry["randomize"], entry["d"], n, trial,
                                 metric, discrepancy(x, metric, device=dev)))
    return pd.DataFrame(rows, columns=["sampler", "randomize", "d", "n", "trial", "metric",
                                       "value"])


def summarize_quality(per_trial: pd.DataFrame) -> pd.DataFrame:
    """quality.csv from :func:`quality_trials`: mean, std (ddof 1), min, max, trials."""
    keys = ["sampler", "randomize", "d", "n", "metric"]
    if per_trial.empty:
        return pd.DataFrame(columns=QUALITY_COLUMNS)
    g = per_trial.groupby(keys, sort=False)["value"]
    out = g.agg(mean="mean", std="std", min="min", max="max",  # std: ddof 1, NaN for 1
                trials="size").reset_index()
    out["quantity"] = out["metric"].map(QUANTITY)
    order = {m: i for i, m in enumerate(METRICS)}
    out = out.assign(_m=out["metric"].map(order)).sort_values(
        ["_m", "sampler", "randomize", "d", "n"], kind="stable").drop(columns="_m")
    return out[QUALITY_COLUMNS].reset_index(drop=True)


def fit_quality_slopes(per_trial: pd.DataFrame, *, n_min=None, n_max=None,
                       seed: int = 0) -> pd.DataFrame:
    """Slopes of log(mean discrepancy over trials) on log N per (sampler, randomize, d,
    metric), with :func:`mcqcl.analysis.fit_slopes`'s intervals.

    fit_slopes fits log sqrt(mean(error^2)); given error = sqrt(value) that is
    (1/2) log mean(value), so its slope, intercept and interval are doubled here (r2 and
    the bootstrap over trials carry over unchanged): the fitted quantity is the mean
    over trials itself, the number in quality.csv's ``mean`` column.
    """
    from .. import analysis

    cols = SLOPE_KEYS + ["slope", "intercept", "ci_low", "ci_high", "r2", "n_lo", "n_hi",
                         "n_points", "method", "note", "quantity"]
    if per_trial.empty:
        return pd.DataFrame(columns=cols)
    frame = per_trial.assign(error=np.sqrt(np.maximum(per_trial["value"].to_numpy(float),
                                                      0.0)))
    slopes = analysis.fit_slopes(frame, n_min=n_min, n_max=n_max, cell_keys=SLOPE_KEYS,
                                 seed=seed)
    for c in ("slope", "intercept", "ci_low", "ci_high"):
        slopes[c] = 2.0 * slopes[c]
    slopes["quantity"] = slopes["metric"].map(QUANTITY)
    return slopes[cols]


# ---- the runner's hook ------------------------------------------------------------------
def study_quality(study: Study, out_dir, *, device=None,
                  make_plots: bool = True) -> dict[str, pd.DataFrame] | None:
    """Compute and write quality.csv, quality_slopes.csv and plots/discrepancy_*.png of
    a study with ``metrics:`` (nothing when it has none). Returns the frames
    ``{"trials", "quality", "slopes"}``, or None."""
    spec = _spec(study)
    if not spec:
        return None

    out_dir = Path(out_dir)
    per_trial = quality_trials(study, device=device)
    quality = summarize_quality(per_trial)
    slopes = fit_quality_slopes(per_trial, n_min=study.fit.get("n_min"),
                                n_max=study.fit.get("n_max"), seed=study.seed)
    atomic_csv(out_dir / "quality.csv", quality)
    atomic_csv(out_dir / "quality_slopes.csv", slopes)
    if make_plots:
        from ..report.qualityplots import write_discrepancy_plots

        write_discrepancy_plots(quality, slopes, out_dir / "plots")
    return {"trials": per_trial, "quality": quality, "slopes": slopes}


__all__ = ["METRICS", "QUANTITY", "metrics_spec", "quality_plan", "quality_trials",
           "summarize_quality", "fit_quality_slopes", "study_quality"]
