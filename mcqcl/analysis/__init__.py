"""Statistics on the trials table.

This module has one responsibility: turning the raw *trials* table into
statistics -- per-cell summaries, convergence slopes with confidence
intervals, accuracy-versus-time estimates and checks of stated
expectations.  It is pure pandas / numpy / scipy and knows nothing about
OpenCL.

Data flow
---------
The trials table is produced by the engine / runner (one row per
cell x N x trial, columns ``sampler, randomize, integrand, d, n, trial,
estimate, exact, error, seconds``).  The frames returned here are consumed
by the report (tables and plots) and by the check step (pass / fail of
expected convergence rates).

A *cell* is identified by :data:`CELL_KEYS`; every public function accepts
``cell_keys`` to add columns (e.g. ``CELL_KEYS + ["estimator"]``).  Only the
keys actually present in the frame are used.

Modules: summary (per-cell statistics), slopes (fits, status, theory gap),
accuracy (cost of a target, crossover), expectations (the expect list),
theory (the rate theory expects, from the catalogue).
"""
from __future__ import annotations

from .accuracy import accuracy_vs_time, crossover
from .expectations import as_flag, check_expectations
from .slopes import (
    FIT_STATUSES,
    MIN_FIT_POINTS,
    PLATEAU_SLOPE,
    SHAPE_LEVEL,
    SHAPE_TOL,
    SLOPE_COLUMNS,
    THEORY_TOL,
    fit_slopes,
    flag_below_theory,
)
from .summary import (
    CELL_KEYS,
    HEAVY_TAIL_ALPHA,
    HEAVY_TAIL_MIN_TRIALS,
    ROUNDING_FLOOR,
    cell_key_columns,
    cell_rng,
    efficiency,
    group_kurtosis,
    key_tuple,
    kurtosis_z,
    summarize,
    tail_z_threshold,
)
from .theory import theory_rate

__all__ = [
    "CELL_KEYS",
    "FIT_STATUSES",
    "HEAVY_TAIL_ALPHA",
    "HEAVY_TAIL_MIN_TRIALS",
    "MIN_FIT_POINTS",
    "PLATEAU_SLOPE",
    "ROUNDING_FLOOR",
    "SHAPE_LEVEL",
    "SHAPE_TOL",
    "SLOPE_COLUMNS",
    "THEORY_TOL",
    "accuracy_vs_time",
    "as_flag",
    "cell_key_columns",
    "cell_rng",
    "check_expectations",
    "crossover",
    "efficiency",
    "fit_slopes",
    "flag_below_theory",
    "group_kurtosis",
    "key_tuple",
    "kurtosis_z",
    "summarize",
    "tail_z_threshold",
    "theory_rate",
]
