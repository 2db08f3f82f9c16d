"""The results schema: the one definition of the per-trial columns.

Every producer of trial rows (:func:`mcqcl.estimate`, the study runner, the Dask
executor's :func:`mcqcl.execute.executor.assemble_cell`) builds its rows with :func:`trial_row`
and its frames with :func:`trial_frame`; every reader of cells and ``trials.csv`` conforms
what it read with :func:`conform` (cells written before a column existed get its
default). Two column orders exist for historical reasons and stay as they are: the frame
of :func:`mcqcl.estimate` (:data:`ESTIMATE_COLUMNS`) and ``trials.csv`` / ``cells/*.csv``
(:data:`TRIALS_CSV_COLUMNS`). A new column is added once here, with its dtype and
default, and appended at the end of both orders.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..errors import McqclError


@dataclass(frozen=True)
class Column:
    name: str
    dtype: str           # "str", "int64" or "float64"
    default: object      # the value of a row (or an old file) that lacks the column
    doc: str


_REQUIRED = object()

COLUMNS: tuple[Column, ...] = (
    Column("sampler", "str", _REQUIRED, "sampler name"),
    Column("randomize", "str", "none", "randomization of the sampler"),
    Column("integrand", "str", _REQUIRED, "integrand label"),
    Column("d", "int64", _REQUIRED, "dimension of the integrand's domain"),
    Column("n", "int64", _REQUIRED, "N used (a fixed-size design's k^d)"),
    Column("n_requested", "int64", _REQUIRED, "N the study (or the caller) asked for"),
    Column("trial", "int64", _REQUIRED, "trial index (randomization of (seed, trial))"),
    Column("estimate", "float64", _REQUIRED, "the trial's estimate at N"),
    Column("exact", "float64", _REQUIRED, "the reference value"),
    Column("error", "float64", _REQUIRED, "estimate - exact"),
    Column("seconds", "float64", math.nan,
           "device seconds one trial's estimate at N costs, builds excluded"),
    Column("estimator", "str", "mc", "estimator label"),
    Column("exact_kind", "str", "exact", "exact (closed form) or estimated (reference run)"),
    Column("exact_se", "float64", 0.0, "standard error of an estimated reference"),
    Column("acceptance_rate", "float64", math.nan,
           "rejection warps: accepted / drawn; metropolis: accepted / proposed moves"),
    Column("build_seconds", "float64", math.nan,
           "seconds the cell's program took to build and first-launch (not in seconds)"),
    Column("weight_ess", "float64", math.nan,
           "weighting estimators: Kish ESS (sum w)^2 / sum w^2 as a fraction of N"),
    Column("weight_max_share", "float64", math.nan,
           "weighting estimators: the largest weight over the sum of the weights"),
    Column("weight_khat", "float64", math.nan,
           "weighting estimators: Pareto k-hat of the weights' upper tail (mcqcl.catalog.weights)"),
    Column("chain_iat", "float64", math.nan,
           "metropolis: integrated autocorrelation time of g along the chain (Sokal's "
           "window, mcqcl.catalog.metropolis)"),
    Column("chain_ess", "float64", math.nan, "metropolis: effective sample size N / chain_iat"),
    Column("chain_batch_se", "float64", math.nan,
           "metropolis: batch-means standard error of the chain average (sqrt(N) batches)"),
)
BY_NAME = {c.name: c for c in COLUMNS}

ESTIMATE_COLUMNS = ["sampler", "randomize", "integrand", "d", "n", "n_requested", "trial",
                    "estimate", "exact", "error", "seconds", "estimator", "exact_kind",
                    "exact_se", "acceptance_rate", "build_seconds", "weight_ess",
                    "weight_max_share", "weight_khat", "chain_iat", "chain_ess", "chain_batch_se"]
"""Column order of :func:`mcqcl.estimate`'s frame."""

TRIALS_CSV_COLUMNS = ["sampler", "randomize", "integrand", "d", "n", "trial", "estimate",
                      "exact", "error", "seconds", "n_requested", "estimator", "exact_kind",
                      "exact_se", "acceptance_rate", "build_seconds", "weight_ess",
                      "weight_max_share", "weight_khat", "chain_iat", "chain_ess", "chain_batch_se"]
"""Column order of ``trials.csv`` and ``cells/*.csv``."""

TIMING_COLUMNS = ("seconds", "build_seconds")
"""The columns that measure time: they differ from run to run; every other column is the
same bit for bit for the same study, seed and kernels."""

assert sorted(ESTIMATE_COLUMNS) == sorted(TRIALS_CSV_COLUMNS) == sorted(BY_NAME)


def _filled(values: dict, names) -> dict:
    """``values`` for the columns ``names``, defaults filled in; an unknown or a missing
    required column is a programming error."""
    unknown = set(values) - set(BY_NAME)
    if unknown:
        raise McqclError(f"results schema: unknown trial column(s) {sorted(unknown)}")
    out = {}
    for name in names:
        c = BY_NAME[name]
        if name in values:
            out[name] = values[name]
        elif c.default is _REQUIRED:
            raise McqclError(f"results schema: trial row lacks column {name!r}")
        else:
            out[name] = c.default
    return out


def trial_row(**values) -> dict:
    """One trial row as a dict: every column, defaults filled in; an unknown or a missing
    required column is a programming error."""
    return _filled(values, [c.name for c in COLUMNS])


def _cast(frame: pd.DataFrame) -> pd.DataFrame:
    # a column already of its dtype is left as it is (astype per column was most of
    # mcqcl.estimate's Python time at small N)
    for name in frame.columns:
        c = BY_NAME.get(name)
        if c is None:
            continue
        if c.dtype == "str":
            target = object
        elif c.dtype == "int64" and len(frame):
            target = "int64"
        elif c.dtype == "float64":
            target = "float64"
        else:
            continue
        if frame[name].dtype != target:
            frame[name] = frame[name].astype(target)
    return frame


def trial_frame(rows: list[dict], columns=TRIALS_CSV_COLUMNS) -> pd.DataFrame:
    """Rows from :func:`trial_row` as a frame in the order ``columns``."""
    return _cast(pd.DataFrame(rows, columns=list(columns)))


def column_frame(values: dict, rows: int, columns=TRIALS_CSV_COLUMNS) -> pd.DataFrame:
    """The frame :func:`trial_frame` makes of ``rows`` :func:`trial_row` rows, from
    ``values``: per column an array of ``rows`` values or one value for every row;
    defaults filled in; an unknown or a missing required column is a programming
    error."""
    data = {}
    for name, v in _filled(values, columns).items():
        if isinstance(v, np.ndarray):
            if len(v) != rows:
                raise McqclError(f"results schema: column {name!r} has {len(v)} values "
                                 f"for {rows} rows")
            data[name] = v
        else:
            data[name] = [v] * rows
    return _cast(pd.DataFrame(data, columns=list(columns)))


def conform(frame: pd.DataFrame, columns=TRIALS_CSV_COLUMNS) -> pd.DataFrame:
    """A trials frame (e.g. read from an older cell file) in the order ``columns``, with a
    column it lacks filled with its default (a required one is an error); string columns
    written empty read as their default (``randomize`` none, ``estimator`` mc)."""
    frame = frame.copy()
    for name in columns:
        c = BY_NAME[name]
        if name not in frame.columns:
            if c.default is _REQUIRED:
                raise McqclError(f"trials table lacks the required column {name!r}")
            frame[name] = c.default
        elif c.dtype == "str" and c.default is not _REQUIRED:
            frame[name] = frame[name].fillna(c.default)
    return _cast(frame[list(columns)])


def header(columns=TRIALS_CSV_COLUMNS) -> str:
    """The CSV header line of a trials table."""
    return ",".join(columns) + "\n"
