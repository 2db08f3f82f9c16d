"""Figures of point-set quality: discrepancy vs N of a study (``metrics:``), 2-D
projections of a point set, and Fourier power spectra of 2-D point sets.

Like :mod:`mcqcl.plots` it uses matplotlib's object-oriented Figure API on an Agg canvas
and never imports ``matplotlib.pyplot`` (no global state, no window).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from .plots import _MARKERS, _fmt_d, _safe_name, _save, _slope_label

__all__ = ["discrepancy_plot", "write_discrepancy_plots", "projections", "spectrum_plot",
           "sampler_sets"]

_METRIC_LABEL = {
    "l2_star": "L2-star discrepancy",
    "centered": "CD^2 (squared centered discrepancy)",
    "wrap_around": "WD^2 (squared wrap-around discrepancy)",
    "mixture": "MD^2 (squared mixture discrepancy)",
}


def _figure(rows: int, cols: int, size: tuple[float, float]):
    fig = Figure(figsize=(size[0] * cols, size[1] * rows))
    FigureCanvasAgg(fig)
    axes = np.asarray(fig.subplots(rows, cols, squeeze=False))
    return fig, axes


# ---- discrepancy vs N ----------------------------------------------------------------------
def discrepancy_plot(quality: pd.DataFrame, slopes: pd.DataFrame | None, metric: str, *,
                     path=None) -> Figure:
    """Log-log mean discrepancy (over trials) against N, one panel per d and one line
    per (sampler, randomize), whiskers from the trials' min to max, the fitted slope and
    its 95% interval in the legend (``quality.csv`` and ``quality_slopes.csv`` frames of
    :func:`mcqcl.metrics.study_quality`)."""
    q = quality[quality["metric"] == metric]
    dims = sorted(q["d"].unique()) or [None]
    fig, axes = _figure(1, len(dims), (6.0, 4.6))
    for ax, d in zip(axes[0], dims):
        sub = q[q["d"] == d] if d is not None else q
        for i, ((sampler, randomize), rows) in enumerate(
                sub.groupby(["sampler", "randomize"], sort=True)):
            rows = rows.sort_values("n")
            n = rows["n"].to_numpy(float)
            m = rows["mean"].to_numpy(float)
            ok = np.isfinite(m) & (m > 0)
            if not ok.any():
                continue
            srow = None
            if slopes is not None and len(slopes):
                hit = slopes[(slopes["metric"] == metric) & (slopes["sampler"] == sampler)
                             & (slopes["randomize"] == randomize) & (slopes["d"] == d)]
                srow = hit.iloc[0] if len(hit) else None
            (line,) = ax.plot(n[ok], m[ok], marker=_MARKERS[i % len(_MARKERS)], markersize=4,
                              linewidth=1.2,
                              label=_slope_label(f"{sampler}/{randomize}", srow))
            lo = rows["min"].to_numpy(float)[ok]
            hi = rows["max"].to_numpy(float)[ok]
            if (hi > lo).any():
                ax.errorbar(n[ok], m[ok], yerr=[np.maximum(m[ok] - lo, 0) * 0.999,
                                                np.maximum(hi - m[ok], 0)],
                            fmt="none", ecolor=line.get_color(), elinewidth=0.7, capsize=2)
        if slopes is not None and {"n_lo", "n_hi"} <= set(slopes.columns):
            win = slopes[(slopes["metric"] == metric) & (slopes["d"] == d)]
            lo, hi = pd.to_numeric(win["n_lo"]).min(), pd.to_numeric(win["n_hi"]).max()
            if len(sub) and np.isfinite(lo) and np.isfinite(hi) and (
                    lo > sub["n"].min() or hi < sub["n"].max()):
                ax.axvspan(lo, hi, color="tab:blue", alpha=0.06, zorder=0)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("N (points; shaded: the slope-fit window)")
        ax.set_ylabel(_METRIC_LABEL.get(metric, metric) + ", mean over trials")
        ax.set_title(f"{metric}" + (f", d = {_fmt_d(d)}" if d is not None else ""))
        ax.grid(True, which="major", color="0.9", linewidth=0.6)
        if ax.lines:
            ax.legend(loc="lower left", fontsize=7, framealpha=0.85)
    fig.tight_layout()
    _save(fig, path)
    return fig


def write_discrepancy_plots(quality: pd.DataFrame, slopes: pd.DataFrame | None,
                            outdir) -> list[Path]:
    """``discrepancy_<metric>.png`` in ``outdir`` for every metric of ``quality``."""
    outdir = Path(outdir)
    written = []
    for metric in quality["metric"].drop_duplicates():
        p = outdir / f"discrepancy_{_safe_name(metric)}.png"
        discrepancy_plot(quality, slopes, metric, path=p)
        written.append(p)
    return written


# ---- 2-D projections ----------------------------------------------------------------------
def _as_rows(point_sets) -> list[tuple[str, np.ndarray]]:
    if isinstance(point_sets, Mapping):
        return [(str(k), np.asarray(v, dtype=float)) for k, v in point_sets.items()]
    return [("", np.asarray(point_sets, dtype=float))]


def projections(point_sets, pairs: Sequence[tuple[int, int]], *, path=None,
                title: str | None = None) -> Figure:
    """Scatter plots of 2-D projections of point sets: one row per set, one column per
    pair of dimensions.

    Parameters
    ----------
    point_sets : array_like (n, d), or a mapping label -> array
        One point set, or several (one row each, labelled by the key).
    pairs : sequence of (i, j)
        **0-based** coordinate pairs (the CLI's ``--pairs`` are 1-based); the panel
        titles give both: ``dims 29, 30 (x[28], x[29])``.
    path : optional
        Save the figure there as PNG.
    title : str, optional
        Figure title.
    """
    rows = _as_rows(point_sets)
    pairs = [(int(i), int(j)) for i, j in pairs]
    if not pairs:
        raise ValueError("pairs: give at least one pair of dimensions")
    for label, x in rows:
        if x.ndim != 2:
            raise ValueError(f"points{f' {label!r}' if label else ''}: expected (n, d), "
                             f"got shape {x.shape}")
        for i, j in pairs:
            if not (0 <= i < x.shape[1] and 0 <= j < x.shape[1]):
                raise ValueError(f"pairs: ({i}, {j}) is outside 0 .. {x.shape[1] - 1}")
    fig, axes = _figure(len(rows), len(pairs), (3.1, 3.3))
    for r, (label, x) in enumerate(rows):
        size = max(1.5, min(10.0, 1500.0 / max(len(x), 1)))
        for c, (i, j) in enumerate(pairs):
            ax = axes[r, c]
            ax.scatter(x[:, i], x[:, j], s=size, color="tab:blue", linewidths=0)
            ax.set_xlim(0, 1)
            ax.set_ylim(0, 1)
            ax.set_aspect("equal")
            ax.set_xticks([0, 0.5, 1])
            ax.set_yticks([0, 0.5, 1])
            ax.tick_params(labelsize=7)
            head = f"{label}: " if label else ""
            ax.set_title(f"{head}dims {i + 1}, {j + 1} (x[{i}], x[{j}])", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    return fig


# ---- power spectra --------------------------------------------------------------------------
def spectrum_plot(point_sets: Mapping[str, Sequence[np.ndarray]], *, resolution: int = 64,
                  path=None, title: str | None = None) -> Figure:
    """Fourier power spectra of 2-D point sets: per row (one entry of ``point_sets``,
    a list of trial sets (n, 2) or an array (T, n, 2)) a scatter of the first set, the
    periodogram of :func:`mcqcl.quality.power_spectrum` averaged over the sets as a
    log-scale image (zero frequency at the centre, left out of the colour scale; one
    scale for all rows) and its radial average (:func:`mcqcl.quality.radial_average`,
    rings 1 .. R/2 - 1, log scale; iid uniform points have E P = 1, dashed)."""
    from .quality import power_spectrum, radial_average

    rows = []
    for label, sets in point_sets.items():
        sets = [np.asarray(s, dtype=float) for s in sets]
        if not sets:
            raise ValueError(f"point_sets[{label!r}]: no point set")
        spec = power_spectrum(sets, resolution=resolution)
        rows.append((label, sets, spec, radial_average(spec)))
    half = resolution // 2
    off = np.concatenate([np.delete(s.ravel(), half * resolution + half) for _, _, s, _ in rows])
    pos = off[off > 0]
    vmin = max(float(np.quantile(pos, 0.01)) if pos.size else 1e-3, 1e-4)
    vmax = max(float(np.quantile(pos, 0.995)) if pos.size else 10.0, vmin * 10)
    norm = LogNorm(vmin=vmin, vmax=vmax)
    fig, axes = _figure(len(rows), 3, (3.4, 3.2))
    radial_vals = np.concatenate([v[1:] for _, _, _, (_, v) in rows])
    radial_vals = radial_vals[radial_vals > 0]
    for r, (label, sets, spec, (freqs, values)) in enumerate(rows):
        x = sets[0]
        n = len(x)
        ax = axes[r, 0]
        ax.scatter(x[:, 0], x[:, 1], s=max(1.0, min(8.0, 1200.0 / n)), color="tab:blue",
                   linewidths=0)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        ax.set_title(f"{label}: n = {n}", fontsize=8)
        ax = axes[r, 1]
        img = spec.copy()
        img[half, half] = np.nan  # P(0) = n
        im = ax.imshow(np.where(img > 0, img, np.nan).T, origin="lower", norm=norm,
                       cmap="magma", extent=(-half - 0.5, half - 0.5, -half - 0.5, half - 0.5))
        ax.set_title(f"periodogram, mean of {len(sets)} set{'s' * (len(sets) > 1)}",
                     fontsize=8)
        ax.set_xlabel("k1", fontsize=7)
        ax.set_ylabel("k2", fontsize=7)
        ax.tick_params(labelsize=7)
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03).ax.tick_params(labelsize=6)
        ax = axes[r, 2]
        ax.plot(freqs[1:], values[1:], color="tab:red", linewidth=1.2)
        ax.axhline(1.0, color="0.5", linestyle="--", linewidth=0.8)
        ax.set_yscale("log")
        if radial_vals.size:
            ax.set_ylim(max(radial_vals.min() / 2, 1e-5), radial_vals.max() * 2)
        ax.set_xlim(0, half)
        ax.set_xlabel("|k|", fontsize=7)
        ax.set_ylabel("radial mean power", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.set_title("radial average", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    return fig


def sampler_sets(sampler: str, n: int, d: int, *, randomize: str = "none", seed: int = 0,
                 trials: int = 1, device=None) -> list[np.ndarray]:
    """The point sets of trials 0 .. trials - 1 (one set when the sampler and
    randomization are deterministic: every trial would repeat it)."""
    from .api import points
    from .registry import SAMPLERS, McqclError

    if sampler not in SAMPLERS:
        raise McqclError(f"sampler: unknown sampler {sampler!r}; choose one of "
                         f"{', '.join(SAMPLERS)}")
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise McqclError(f"--trials: expected an integer >= 1, got {trials!r}")
    if randomize == "none" and not SAMPLERS[sampler].always_random:
        trials = 1
    return [points(sampler, n, d, randomize=randomize, seed=seed, trial=t, device=device)
            for t in range(trials)]
