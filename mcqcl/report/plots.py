"""Figures of a study's results.

This module has one responsibility: drawing matplotlib figures from the
frames of :mod:`mcqcl.analysis` -- convergence (RMSE vs N) and
work-precision (RMSE vs seconds) plots per integrand and dimension, and
scatter plots of point sets.

It uses the object-oriented :class:`matplotlib.figure.Figure` API with an
Agg canvas attached to each figure, and never imports ``matplotlib.pyplot``:
importing it changes no global matplotlib state (backend, figure manager),
never opens a window, and a figure is freed as soon as it is no longer
referenced (nothing to close). matplotlib is imported on first use, so importing this
module (for :func:`safe_name`, say) costs nothing.

A study's plots are rendered by :func:`start_study_plots` in worker processes, while the
caller goes on (the runner computes the rest of its tables meanwhile), and collected with
:meth:`PlotJob.wait`; :func:`write_study_plots` is the same in one call.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

if TYPE_CHECKING:   # matplotlib is imported where a figure is made
    from matplotlib.figure import Figure

__all__ = [
    "integrand_params",
    "convergence_plot",
    "work_precision_plot",
    "point_set_plot",
    "write_study_plots",
    "start_study_plots",
    "PlotJob",
    "plot_workers",
]

#: Line keys within one (integrand, d) panel, used when present.
_LINE_KEYS = ("sampler", "randomize")
#: Reference slopes drawn on the convergence plot, with their labels.
_REFERENCE_SLOPES = ((-0.5, "N^-1/2"), (-1.0, "N^-1"), (-1.5, "N^-3/2"))
MARKERS = "osD^v<>pX*h"
_DPI = 120


# ----------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------
def _new_figure(figsize=(7.0, 5.0)) -> tuple[Figure, object]:
    """A figure with an Agg canvas and one axes, at the dpi it is saved at: the layout
    (tight_layout) and the saved drawing then measure every text at one dpi, and
    matplotlib's text caches (the mathtext of the log axes' tick labels, the text
    extents of the canvas's renderer) serve both."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


PNG_COMPRESS_LEVEL = 1
"""zlib level of the PNGs: level 1 writes a figure in ~17 ms less CPU than Pillow's
default 6 (of ~0.15 s a figure; the PNG encoder was its largest single cost) for files
~8% larger; the pixels are the same."""


def save_figure(fig: Figure, path, dpi: int = _DPI) -> None:
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=dpi, format="png",
                    pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})


def _same(col: pd.Series, value) -> np.ndarray:
    """Boolean mask ``col == value``, numeric where possible, else by string form."""
    if pd.api.types.is_numeric_dtype(col):
        try:
            return (col.to_numpy(dtype=float) == float(value))
        except (TypeError, ValueError):
            pass
    return (col.astype(str) == str(value)).to_numpy()


def _select(frame: pd.DataFrame | None, integrand, d) -> pd.DataFrame:
    """Rows of `frame` for one integrand and dimension (columns missing: no filter)."""
    if frame is None or len(frame) == 0:
        return pd.DataFrame() if frame is None else frame.iloc[:0]
    mask = np.ones(len(frame), dtype=bool)
    if "integrand" in frame.columns:
        mask &= _same(frame["integrand"], integrand)
    if "d" in frame.columns:
        mask &= _same(frame["d"], d)
    return frame[mask]


def _line_keys(frame: pd.DataFrame) -> list[str]:
    keys = [k for k in _LINE_KEYS if k in frame.columns]
    # The estimator is a line key only where a study uses more than plain MC.
    if "estimator" in frame.columns and set(frame["estimator"].dropna()) - {"mc"}:
        keys.append("estimator")
    return keys


def _lines(frame: pd.DataFrame):
    """Yield ``(name, key_dict, rows sorted by n)`` per (sampler, randomize)."""
    keys = _line_keys(frame)
    if not keys:
        yield "all", {}, frame.sort_values("n")
        return
    for key, sub in frame.groupby(keys, sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        parts = [str(v) for v in key if not (v is None or (isinstance(v, float) and math.isnan(v)))]
        yield "/".join(parts) or "?", dict(zip(keys, key)), sub.sort_values("n")


def _slope_row(slopes: pd.DataFrame, key: dict):
    """The row of `slopes` matching the line key, or None."""
    if len(slopes) == 0:
        return None
    mask = np.ones(len(slopes), dtype=bool)
    for k, v in key.items():
        if k in slopes.columns:
            mask &= (slopes[k].astype(str) == str(v)).to_numpy()
    hit = slopes[mask]
    return hit.iloc[0] if len(hit) else None


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def slope_label(name: str, row) -> str:
    """``"sobol/owen: slope -1.52 [-1.60, -1.45], theory -1.50"``: the interval is the
    95% bootstrap CI the legend title names (``t CI`` for a deterministic cell's OLS
    interval); interval and theory omitted where NaN."""
    if row is None or not _finite(row.get("slope")):
        return name
    label = f"{name}: slope {float(row['slope']):.2f}"
    if _finite(row.get("ci_low")) and _finite(row.get("ci_high")):
        kind = "" if str(row.get("method", "bootstrap")) in ("bootstrap", "nan") else "t CI "
        label += f" [{kind}{float(row['ci_low']):.2f}, {float(row['ci_high']):.2f}]"
    if _finite(row.get("theory_slope")):
        label += f", theory {float(row['theory_slope']):.2f}"
    return label


def fmt_d(d) -> str:
    try:
        f = float(d)
        return str(int(f)) if f.is_integer() else str(d)
    except (TypeError, ValueError):
        return str(d)


def integrand_params(entry: dict) -> str:
    """Short text of a study's integrand entry for a title: ``"a = 5, u = 0.5"``, an
    expression (``"1.0 + cos(2*M_PI*x[0]) * x[1]"``, cut at 48 characters) or a scene's
    ``"strategy bsdf"``; nested values (a scene's geometry) are left out."""
    if not isinstance(entry, dict):
        return ""
    parts = []
    if isinstance(entry.get("expr"), str):
        expr = " ".join(entry["expr"].split())
        parts.append(expr if len(expr) <= 48 else expr[:47] + "…")
    if isinstance(entry.get("strategy"), str):
        parts.append(f"strategy {entry['strategy']}")
    skip = {"name", "expr", "strategy", "exact", "dims", "n", "trials", "estimators",
            "reference", "scene", "domain"}
    for k, v in entry.items():
        if k in skip or isinstance(v, (dict, list, tuple)) or v is None:
            continue
        parts.append(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}")
    if isinstance(entry.get("domain"), str) and entry["domain"] != "cube":
        parts.append(f"on the {entry['domain']}")
    return ", ".join(parts)


def _trials_text(rows: pd.DataFrame) -> str:
    """``"32 trials"`` or ``"32-256 trials"`` (cells may differ)."""
    if "trials" not in rows.columns or len(rows) == 0:
        return ""
    t = pd.to_numeric(rows["trials"], errors="coerce").dropna()
    if t.empty:
        return ""
    lo, hi = int(t.min()), int(t.max())
    return f"{lo} trial{'s' if hi != 1 else ''}" if lo == hi else f"{lo}–{hi} trials"


def _title(integrand, d, params: str | None, rows: pd.DataFrame, what: str = "") -> str:
    head = f"{integrand} ({params})" if params else f"{integrand}"
    tail = ", ".join(x for x in (f"d = {fmt_d(d)}", _trials_text(rows)) if x)
    tail += f": {what}" if what else ""
    # a long title on two lines rather than past the figure's edge
    return f"{head}, {tail}" if len(head) + len(tail) <= 62 else f"{head}\n{tail}"


def _legend_below(fig: Figure, ax, title: str | None = None) -> None:
    """The legend under the axes, outside them (it hides no data), in one or two
    columns; the figure grows to make room."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    ncol = 2 if len(labels) > 3 and max(len(t) for t in labels) <= 60 else 1
    rows = -(-len(labels) // ncol) + (1 if title else 0)
    w, h = fig.get_size_inches()
    fig.set_size_inches(w, h + 0.19 * rows + 0.25)
    ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.12),
              ncol=ncol, fontsize=8, title=title, title_fontsize=8, frameon=False)


_MARGINS = {"left": 0.85, "right": 0.22, "top": 0.40, "bottom": 0.56}
"""Fixed margins (inches) of a convergence or work-precision figure: the y tick labels
10^k and the axis label, a 2^k or 10^k label overhanging the right edge, the title, the
x tick labels and axis label (:func:`_fixed_layout`)."""


def _decades(axis) -> float:
    """Powers of its base that a log axis spans (0 for a linear one)."""
    lo, hi = sorted(axis.get_view_interval())
    if axis.get_scale() != "log" or not lo > 0:
        return 0.0
    return math.log(hi / lo) / math.log(axis.get_transform().base)


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075"
                                            "\u2076\u2077\u2078\u2079")


def _power_labels(axis, base: float) -> None:
    """Label the powers of ``base`` on a log axis as plain text with superscript digits
    (10⁻³, 2¹⁶) instead of mathtext, whose parser is a fifth of a figure's CPU; the other
    (minor) ticks get no label, as LogFormatterSciNotation gives them on an axis of more
    than a decade."""
    from matplotlib.ticker import FuncFormatter

    def label(x, pos=None) -> str:
        if not x > 0:
            return ""
        e = math.log(x) / math.log(base)
        k = round(e)
        if abs(e - k) > 1e-9:
            return ""
        b = int(base) if float(base).is_integer() else base
        return f"{b}{str(k).translate(_SUPERSCRIPT)}"

    axis.set_major_formatter(FuncFormatter(label))
    axis.set_minor_formatter(FuncFormatter(lambda x, pos=None: ""))


def _minor_marks(ax, axis) -> None:
    """Draw the minor ticks of a finished axes as one line of tick markers (what a Tick
    draws: the same marker, size, width and colour at the same places) instead of a Tick
    object each, whose creation was a third of a figure's CPU on a log axis of many
    decades. Call it last: the view limits must be final."""
    import matplotlib as mpl
    from matplotlib.lines import TICKDOWN, TICKLEFT, Line2D
    from matplotlib.ticker import NullLocator

    lo, hi = sorted(axis.get_view_interval())
    vals = np.asarray(axis.get_minor_locator().tick_values(lo, hi), dtype=float)
    major = np.asarray(axis.get_major_locator().tick_values(lo, hi), dtype=float)
    vals = vals[(vals >= lo) & (vals <= hi)]
    if major.size:                    # as the axis does: no minor tick on a major one
        vals = vals[~np.isclose(vals[:, None], major[None, :], rtol=1e-10).any(axis=1)]
    axis.set_minor_locator(NullLocator())
    if not vals.size:
        return
    x = axis is ax.xaxis
    rc = "xtick" if x else "ytick"
    kw = dict(linestyle="none", marker=TICKDOWN if x else TICKLEFT,
              markersize=mpl.rcParams[f"{rc}.minor.size"],
              markeredgewidth=mpl.rcParams[f"{rc}.minor.width"],
              color=mpl.rcParams[f"{rc}.color"], clip_on=False, zorder=2.5)
    # a figure artist in the axes' coordinates: not one of ax.get_lines(), the data
    if x:
        ax.figure.add_artist(Line2D(vals, np.zeros(vals.size),
                                    transform=ax.get_xaxis_transform(), **kw))
    else:
        ax.figure.add_artist(Line2D(np.zeros(vals.size), vals,
                                    transform=ax.get_yaxis_transform(), **kw))


def _fixed_layout(fig: Figure, ax) -> None:
    """The axes at the fixed :data:`_MARGINS` and the legend (of :func:`_legend_below`)
    under them, measured alone, instead of tight_layout, which measures every tick
    label and costs about a third of a figure's CPU (issue 18). Where an axis spans
    little more than a decade, its minor ticks get labels (3x10^-4) wider than the margins
    allow, and tight_layout places the axes as before."""
    if _decades(ax.xaxis) < 1.5 or _decades(ax.yaxis) < 1.5:
        fig.tight_layout()
        return
    for axis in (ax.xaxis, ax.yaxis):
        _power_labels(axis, axis.get_transform().base)
        _minor_marks(ax, axis)
    W, H = fig.get_size_inches()
    m = _MARGINS
    top = m["top"] + 0.24 * ax.get_title().count("\n")   # a title of several lines
    bottom = m["bottom"]
    leg = ax.get_legend()
    if leg is not None:
        height = leg.get_window_extent(fig.canvas.get_renderer()).height / fig.dpi
        gap = m["bottom"] + 0.02        # the x tick labels and axis label above it
        bottom = gap + height + 0.14
        leg.set_bbox_to_anchor((0.5, -gap / (H - top - bottom)), transform=ax.transAxes)
    fig.subplots_adjust(left=m["left"] / W, right=1 - m["right"] / W,
                        top=1 - top / H, bottom=bottom / H)


def safe_name(name) -> str:
    """Keep ``[A-Za-z0-9_-]``, replace every other character by ``_``."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", str(name))


# ----------------------------------------------------------------------------
# figures
# ----------------------------------------------------------------------------
def convergence_plot(
    summary: pd.DataFrame,
    slopes: pd.DataFrame | None,
    *,
    integrand,
    d,
    path=None,
    title: str | None = None,
    params: str | None = None,
) -> Figure:
    """Log-log plot of RMSE against N for one integrand and dimension.

    Parameters
    ----------
    summary : pandas.DataFrame
        Output of :func:`mcqcl.analysis.summarize` (needs ``n, rmse``;
        ``rmse_se`` gives error bars, ``sampler, randomize`` the lines).
    slopes : pandas.DataFrame or None
        Output of :func:`mcqcl.analysis.fit_slopes`; ``slope, ci_low,
        ci_high`` go into the legend and ``n_lo, n_hi`` (optional) give the
        shaded fit window.
    integrand : str
        Integrand to plot.
    d : int
        Dimension to plot.
    path : str or path-like, optional
        When given, the figure is saved there as PNG (dpi 120).
    title : str, optional
        Axes title (default ``"{integrand} ({params}), d = {d}, {trials} trials"``).
    params : str, optional
        The integrand's parameters for the default title
        (:func:`integrand_params`).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas attached).

    Notes
    -----
    One line with markers per (sampler, randomize), labelled like
    ``"sobol/owen: slope -1.52 [-1.60, -1.45], theory -1.50"`` (the legend's
    title names the interval: the 95% bootstrap CI; ``t CI`` marks the OLS
    interval of a deterministic cell); error bars are ``rmse_se`` (skipped
    where NaN).  Points with zero or NaN RMSE are not drawn.  Dashed
    light-grey reference lines of slope -1/2, -1 and -3/2 start at the
    largest RMSE at the smallest plotted N; each cell with a ``theory_slope``
    gets a dotted line of that slope in its colour over its fit window.  The
    fit window ``[min n_lo, max n_hi]`` is shaded (and named in the legend)
    when it is narrower than the plotted N range.  The legend sits below
    the axes, where it hides no data.
    """
    fig, ax = _new_figure()
    sub = _select(summary, integrand, d)
    srows = _select(slopes, integrand, d) if slopes is not None else pd.DataFrame()
    n_all, first = [], []          # plotted N; (n, rmse) of each line's first point
    theory_lines = []              # (n, rmse, theory slope, n_hi, colour) per cell
    for i, (name, key, rows) in enumerate(_lines(sub)):
        n = rows["n"].to_numpy(dtype=float)
        r = rows["rmse"].to_numpy(dtype=float)
        se = (rows["rmse_se"].to_numpy(dtype=float) if "rmse_se" in rows
              else np.full(n.size, np.nan))
        ok = np.isfinite(n) & (n > 0) & np.isfinite(r) & (r > 0)
        if not ok.any():
            continue
        n, r, se = n[ok], r[ok], se[ok]
        n_all.extend(n)
        first.append((n[0], r[0]))
        srow = _slope_row(srows, key)
        (line,) = ax.plot(n, r, marker=MARKERS[i % len(MARKERS)], markersize=4,
                          linewidth=1.2, label=slope_label(name, srow))
        bar = np.isfinite(se)
        if bar.any():
            # keep lower bars above 0 on the log axis
            lower = np.minimum(se[bar], 0.95 * r[bar])
            ax.errorbar(n[bar], r[bar], yerr=[lower, se[bar]], fmt="none",
                        ecolor=line.get_color(), elinewidth=0.8, capsize=2)
        if srow is not None and _finite(srow.get("theory_slope")):
            lo = float(srow["n_lo"]) if _finite(srow.get("n_lo")) else n[0]
            hi = float(srow["n_hi"]) if _finite(srow.get("n_hi")) else n[-1]
            at = np.flatnonzero(n >= lo)
            if at.size and hi > n[at[0]]:
                theory_lines.append((n[at[0]], r[at[0]], float(srow["theory_slope"]),
                                     hi, line.get_color()))

    if n_all:
        n_min, n_max = min(n_all), max(n_all)
        n0 = min(p[0] for p in first)
        y0 = max(p[1] for p in first if p[0] == n0)
        if n_max > n0:
            xs = np.array([n0, n_max])
            for p, label in _REFERENCE_SLOPES:
                ys = y0 * (xs / n0) ** p
                ax.plot(xs, ys, linestyle="--", color="0.7", linewidth=1.0,
                        zorder=0, label="_" + label)
                ax.annotate(label, (xs[-1], ys[-1]), xytext=(-2, 3),
                            textcoords="offset points", color="0.45",
                            fontsize=8, ha="right", va="bottom")
        # each cell's theory rate, dotted in its colour over its fit window
        for n_start, y_start, p, n_end, colour in theory_lines:
            xs = np.array([n_start, n_end])
            ax.plot(xs, y_start * (xs / n_start) ** p, linestyle=":", color=colour,
                    linewidth=1.3, zorder=1, label="_theory")
        if theory_lines:
            ax.plot([], [], linestyle=":", color="0.35", linewidth=1.3,
                    label="theory rate of each cell (dotted, over its fit window)")
        if {"n_lo", "n_hi"} <= set(srows.columns) and len(srows):
            lo = pd.to_numeric(srows["n_lo"], errors="coerce").min()
            hi = pd.to_numeric(srows["n_hi"], errors="coerce").max()
            if _finite(lo) and _finite(hi) and (lo > n_min or hi < n_max):
                ax.axvspan(lo, hi, color="tab:blue", alpha=0.06, zorder=0,
                           label=f"fit window N = {int(lo)} .. {int(hi)}")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
    else:
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.text(0.5, 0.5, "no positive RMSE to plot", transform=ax.transAxes,
                ha="center", va="center", color="0.4")
    ax.set_xlabel("N (samples per trial)")
    ax.set_ylabel("RMSE")
    ax.set_title(title if title is not None else _title(integrand, d, params, sub))
    ax.grid(True, which="major", color="0.9", linewidth=0.6)
    has_ci = any(_finite(r.get("ci_low")) for _, r in srows.iterrows()) if len(srows) else False
    _legend_below(fig, ax, "slope [95% bootstrap CI] of log RMSE on log N" if has_ci
                  else None)
    _fixed_layout(fig, ax)
    save_figure(fig, path)
    return fig


def work_precision_plot(
    summary: pd.DataFrame,
    *,
    integrand,
    d,
    path=None,
    title: str | None = None,
    params: str | None = None,
) -> Figure:
    """Log-log plot of RMSE against seconds per trial for one integrand and dimension.

    Parameters
    ----------
    summary : pandas.DataFrame
        Output of :func:`mcqcl.analysis.summarize` (needs ``n, rmse,
        seconds_per_trial``).
    integrand : str
        Integrand to plot.
    d : int
        Dimension to plot.
    path : str or path-like, optional
        When given, the figure is saved there as PNG (dpi 120).
    title : str, optional
        Axes title (default ``"{integrand} ({params}), d = {d}, {trials} trials:
        work-precision"``).
    params : str, optional
        The integrand's parameters for the default title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure; one line with markers per (sampler, randomize), points
        ordered by N.  Points with non-positive or NaN RMSE or time are
        not drawn.
    """
    fig, ax = _new_figure()
    any_line = False
    sub = _select(summary, integrand, d)
    for i, (name, _key, rows) in enumerate(_lines(sub)):
        t = rows["seconds_per_trial"].to_numpy(dtype=float)
        r = rows["rmse"].to_numpy(dtype=float)
        ok = np.isfinite(t) & (t > 0) & np.isfinite(r) & (r > 0)
        if not ok.any():
            continue
        any_line = True
        ax.plot(t[ok], r[ok], marker=MARKERS[i % len(MARKERS)], markersize=4,
                linewidth=1.2, label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    if not any_line:
        ax.text(0.5, 0.5, "no positive RMSE and timing to plot", transform=ax.transAxes,
                ha="center", va="center", color="0.4")
    ax.set_xlabel("seconds per trial")
    ax.set_ylabel("RMSE")
    ax.set_title(title if title is not None
                 else _title(integrand, d, params, sub, "work-precision"))
    ax.grid(True, which="major", color="0.9", linewidth=0.6)
    _legend_below(fig, ax)
    _fixed_layout(fig, ax)
    save_figure(fig, path)
    return fig


def chain_plot(summary: pd.DataFrame, *, integrand, d, path=None,
               title: str | None = None) -> Figure | None:
    """The step-size trade-off of Metropolis chains: each chain cell of one integrand
    and dimension at its largest N as a point (acceptance rate, integrated
    autocorrelation time), labelled with its estimator; None when the integrand has no
    chain cell (summary.csv ``acceptance_rate``, ``chain_iat``)."""
    if summary is None or "chain_iat" not in summary.columns:
        return None
    sub = _select(summary, integrand, d)
    sub = sub[np.isfinite(sub["chain_iat"].to_numpy(dtype=float))
              & np.isfinite(sub["acceptance_rate"].to_numpy(dtype=float))]
    if sub.empty:
        return None
    keys = [k for k in ("sampler", "randomize", "estimator") if k in sub.columns]
    last = sub.sort_values("n").groupby(keys, sort=False).tail(1).sort_values("acceptance_rate")
    fig, ax = _new_figure()
    a = last["acceptance_rate"].to_numpy(dtype=float)
    t = last["chain_iat"].to_numpy(dtype=float)
    ax.plot(a, t, marker="o", linestyle="none", color="0.3")
    for x, y, name in zip(a, t, last["estimator"].astype(str)):
        ax.annotate(name, (x, y), textcoords="offset points", xytext=(5, 4), fontsize=8)
    ax.set_yscale("log")
    ax.set_xlim(0, 1)
    ax.set_xlabel("acceptance rate")
    ax.set_ylabel("integrated autocorrelation time (Sokal)")
    n = int(last["n"].max())
    ax.set_title(title if title is not None else
                 f"{integrand}, d = {fmt_d(d)}: Metropolis chains at N = {n} (medians "
                 f"over trials)\nthe RMSE is independent sampling's times sqrt(IAT)")
    ax.grid(True, which="both", color="0.9", linewidth=0.6)
    fig.tight_layout()
    save_figure(fig, path)
    return fig


def point_set_plot(points, *, path=None, title: str | None = None, dims=(0, 1)) -> Figure:
    """Scatter plot of two coordinates of a point set in the unit square.

    Parameters
    ----------
    points : array_like, shape (n, d)
        Points, ``d >= 2`` (or ``d >= max(dims) + 1``).
    path : str or path-like, optional
        When given, the figure is saved there as PNG (dpi 120).
    title : str, optional
        Axes title (default ``"n = {n}, dims {i}, {j}"``).
    dims : tuple of int
        The two coordinates to plot.

    Returns
    -------
    matplotlib.figure.Figure
        Square figure, equal aspect, small markers; when ``n = k**2`` with
        ``2 <= k <= 64`` a light grid of spacing ``1/k`` is drawn.

    Raises
    ------
    ValueError
        If `points` is not 2-D or lacks a coordinate in `dims`.
    """
    pts = np.asarray(points, dtype=float)
    i, j = (int(k) for k in dims)
    if pts.ndim != 2 or max(i, j) >= pts.shape[1] or min(i, j) < 0:
        raise ValueError(f"points must be (n, d) with d > {max(i, j)}, got shape {pts.shape}")
    n = pts.shape[0]
    fig, ax = _new_figure(figsize=(5.0, 5.0))
    k = math.isqrt(n)
    if k * k == n and 2 <= k <= 64:
        ticks = np.arange(1, k) / k
        ax.set_xticks(ticks, minor=True)
        ax.set_yticks(ticks, minor=True)
        ax.grid(True, which="minor", color="0.88", linewidth=0.5)
        ax.tick_params(which="minor", length=0)
    ax.scatter(pts[:, i], pts[:, j], s=max(2.0, min(12.0, 2000.0 / max(n, 1))),
               color="tab:blue", linewidths=0, zorder=2, clip_on=False)
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, 1.0)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x{i}")
    ax.set_ylabel(f"x{j}")
    ax.set_title(title if title is not None else f"n = {n}, dims {i}, {j}")
    fig.tight_layout()
    save_figure(fig, path)
    return fig


def _study_jobs(summary: pd.DataFrame, slopes: pd.DataFrame | None, outdir: Path,
                integrand_params: dict | None) -> list[tuple]:
    """The figures of :func:`write_study_plots`, in its order, as picklable jobs
    ``(kind, path, kwargs)`` that carry only their own (integrand, d) rows."""
    keys = [k for k in ("integrand", "d") if k in summary.columns]
    combos = summary[keys].drop_duplicates().sort_values(keys) if keys else pd.DataFrame([{}])
    jobs = []
    for _, combo in combos.iterrows():
        integrand = combo.get("integrand", "all")
        d = combo.get("d", "all")
        stem = f"{safe_name(integrand)}_d{safe_name(fmt_d(d))}"
        params = (integrand_params or {}).get(integrand) or None
        rows = _select(summary, integrand, d)
        srows = _select(slopes, integrand, d) if slopes is not None else None
        title = None
        if "exact_kind" in summary.columns and (rows["exact_kind"] == "estimated").any():
            title = _title(integrand, d, params, rows) + "\n(error vs an estimated reference)"
        jobs.append(("convergence", outdir / f"convergence_{stem}.png",
                     dict(summary=rows, slopes=srows, integrand=integrand, d=d, title=title,
                          params=params)))
        jobs.append(("work_precision", outdir / f"work_precision_{stem}.png",
                     dict(summary=rows, integrand=integrand, d=d, params=params)))
        if "chain_iat" in rows.columns and rows["chain_iat"].notna().any():
            jobs.append(("chains", outdir / f"chains_{stem}.png",
                         dict(summary=rows, integrand=integrand, d=d)))
    return jobs


def _render(job: tuple) -> Path:
    """Draw and save one job of :func:`_study_jobs` (in a worker process or here)."""
    kind, path, kwargs = job
    plot = {"convergence": convergence_plot, "work_precision": work_precision_plot,
            "chains": chain_plot}[kind]
    if plot(path=path, **kwargs) is None:   # chain_plot: no chain cell with both numbers
        return None
    return path


def plot_workers(n_plots: int) -> int:
    """Worker processes for ``n_plots`` figures: ``MCQCL_PLOT_WORKERS`` when set (0: draw
    in this process), else one per CPU up to 4, none for fewer than 4 figures (starting a
    process costs about what two figures do)."""
    env = os.environ.get("MCQCL_PLOT_WORKERS", "").strip()
    if env:
        try:
            return max(0, min(int(env), n_plots))
        except ValueError:
            from ..errors import McqclValueError

            raise McqclValueError(f"MCQCL_PLOT_WORKERS: expected a whole number of "
                                  f"worker processes (0: none), got {env!r}") from None
    if n_plots < 4:
        return 0
    return max(0, min(4, os.cpu_count() or 1, n_plots // 2))


_PRELOAD = ["mcqcl.report.plots", "matplotlib.figure", "matplotlib.backends.backend_agg"]
"""What a plot worker imports before its first figure (~1 s of CPU)."""


_WORKER_CPU = [0.0]
"""CPU seconds the plot workers reported (:func:`worker_cpu_seconds`)."""


def _warm() -> float:
    """A worker's first task: the imports of :data:`_PRELOAD` (done already where the
    fork server preloaded them) and matplotlib's font cache. Returns the worker's CPU
    seconds so far."""
    import importlib
    import time

    for name in _PRELOAD:
        importlib.import_module(name)
    from matplotlib import font_manager

    font_manager.findfont("DejaVu Sans")
    return time.process_time()


def _render_timed(job: tuple) -> tuple[Path | None, float]:
    """:func:`_render` in a worker, and the CPU seconds it took there."""
    import time

    t = time.process_time()
    path = _render(job)
    return path, time.process_time() - t


def worker_cpu_seconds() -> float:
    """CPU seconds of this process's plot workers so far (what they reported, and the
    fork server's own where /proc shows it): their processes are not this process's
    children, so its resource usage does not count them (benchmarks/bench_study.py)."""
    total = _WORKER_CPU[0]
    try:
        from multiprocessing import forkserver

        pid = getattr(forkserver._forkserver, "_forkserver_pid", None)
        if pid:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, ImportError, AttributeError):
        pass
    return total


def _plot_context():
    """Processes for plot workers: forked from a fork server that imported matplotlib
    once (each worker then starts in milliseconds instead of importing it again), or
    spawned where there is no fork server. Never a fork of this process: it has an
    OpenCL runtime's threads in it."""
    import multiprocessing

    try:
        ctx = multiprocessing.get_context("forkserver")
    except ValueError:                                  # (no fork server on this platform)
        return multiprocessing.get_context("spawn")
    ctx.set_forkserver_preload(_PRELOAD)
    return ctx


@contextlib.contextmanager
def _main_hidden():
    """While worker processes start: the parent's ``__main__`` shows neither a file nor
    a module name, so multiprocessing does not run the caller's script again in each
    worker (a script that calls :func:`mcqcl.run_study` without an ``if __name__ ==
    "__main__"`` guard would otherwise run the whole study once more per plot worker,
    into the same directory). The workers need nothing from it: their tasks are this
    module's functions."""
    import sys

    main = sys.modules.get("__main__")
    saved = {k: v for k, v in vars(main).items() if k in ("__file__", "__spec__")} \
        if main is not None else {}
    if "__file__" in saved:
        del main.__file__
    if "__spec__" in saved:
        main.__spec__ = None
    try:
        yield
    finally:
        for name, value in saved.items():
            setattr(main, name, value)


class PlotPool:
    """Worker processes for figures, started ahead of them: the runner starts one
    before the device runs the cells, so the workers' start-up overlaps the cells
    instead of following them (:func:`start_study_plots`'s ``pool``). ``close()`` (or
    a ``with`` block) stops them."""

    def __init__(self, workers: int):
        import concurrent.futures as cf

        self.workers = workers
        self.executor = None
        self._warming = []
        if workers <= 0:
            return
        try:
            self.executor = cf.ProcessPoolExecutor(max_workers=workers,
                                                   mp_context=_plot_context())
            with _main_hidden():   # the workers start here, one per submit
                self._warming = [self.executor.submit(_warm) for _ in range(workers)]
        except (OSError, RuntimeError, ImportError):   # no processes here: draw inline
            self.close()

    def close(self) -> None:
        if self.executor is not None:
            self.executor.shutdown(wait=True, cancel_futures=True)
            self.executor = None
            for f in self._warming:
                if f.done() and not f.cancelled() and f.exception() is None:
                    _WORKER_CPU[0] += f.result()
            self._warming = []

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class PlotJob:
    """Figures being rendered (:func:`start_study_plots`); :meth:`wait` collects them."""

    def __init__(self, jobs: list[tuple], workers: int, pool: PlotPool | None = None):
        self.jobs = jobs
        self._pool = None
        self._own = pool is None                     # a pool of its own: closed here
        self._futures = []
        if not jobs:
            return
        if pool is None and workers > 0:
            pool = PlotPool(workers)
        if pool is not None and pool.executor is not None:
            self._pool = pool
            try:
                self._futures = [pool.executor.submit(_render_timed, j) for j in jobs]
            except RuntimeError:                     # a pool shut down: draw inline
                self._futures = []

    def _shutdown(self) -> None:
        if self._pool is not None:
            if self._own:
                self._pool.close()
            else:
                for f in self._futures:
                    f.cancel()
            self._pool = None

    def wait(self, on_plot=None) -> list[Path]:
        """The paths written, in :func:`write_study_plots`'s order, once all are;
        ``on_plot(written, total)`` after each. A figure's error is raised here."""
        total = len(self.jobs)
        written: list[Path] = []
        try:
            if not self._futures:
                for job in self.jobs:
                    written.append(_render(job))
                    if on_plot is not None:
                        on_plot(len(written), total)
                return [p for p in written if p is not None]
            from concurrent.futures.process import BrokenProcessPool

            for job, fut in zip(self.jobs, self._futures):
                try:
                    path, cpu = fut.result()
                    _WORKER_CPU[0] += cpu
                    written.append(path)
                except BrokenProcessPool:   # a worker died (killed, out of memory): here
                    written.append(_render(job))
                if on_plot is not None:
                    on_plot(len(written), total)
            return [p for p in written if p is not None]
        finally:
            self._shutdown()

    def cancel(self) -> None:
        """Stop rendering (figures not started are not drawn)."""
        self._shutdown()


def start_study_plots(summary: pd.DataFrame, slopes: pd.DataFrame | None, outdir, *,
                      integrand_params: dict | None = None,
                      workers: int | None = None, pool: PlotPool | None = None) -> PlotJob:
    """Start rendering :func:`write_study_plots`'s figures in ``workers`` processes
    (default :func:`plot_workers`; 0: they are drawn in this process by
    :meth:`PlotJob.wait`), or in ``pool``'s (started earlier; it stays open), and return
    at once. The files are the same either way."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    if summary is None or len(summary) == 0:
        return PlotJob([], 0)
    jobs = _study_jobs(summary, slopes, outdir, integrand_params)
    return PlotJob(jobs, plot_workers(len(jobs)) if workers is None else workers, pool)


def expected_plots(pairs: int) -> int:
    """The figures of a study of ``pairs`` (integrand, d) pairs, without chain plots
    (:func:`_study_jobs`): two each."""
    return 2 * pairs


def write_study_plots(summary: pd.DataFrame, slopes: pd.DataFrame | None, outdir, *,
                      integrand_params: dict | None = None,
                      on_plot=None, workers: int | None = 0) -> list[Path]:
    """Write the convergence and work-precision plots of every (integrand, d).

    Parameters
    ----------
    summary : pandas.DataFrame
        Output of :func:`mcqcl.analysis.summarize`.
    slopes : pandas.DataFrame or None
        Output of :func:`mcqcl.analysis.fit_slopes`.
    outdir : str or path-like
        Output directory (created if needed).
    integrand_params : dict, optional
        Integrand name -> its parameters' text for the titles
        (:func:`integrand_params` of the study's entries).
    on_plot : callable, optional
        Called as ``on_plot(written, total)`` after each file (a progress line).
    workers : int or None
        Worker processes to render in (default 0: in this process; None:
        :func:`plot_workers`). The files are the same.

    Returns
    -------
    list of pathlib.Path
        Paths written: ``convergence_{integrand}_d{d}.png`` and
        ``work_precision_{integrand}_d{d}.png`` per (integrand, d) (and
        ``chains_{integrand}_d{d}.png``, :func:`chain_plot`, where it has Metropolis
        chains), with
        the integrand name reduced to ``[A-Za-z0-9_-]`` (others become
        ``_``).
    """
    job = start_study_plots(summary, slopes, outdir, integrand_params=integrand_params,
                            workers=workers)
    return job.wait(on_plot)
