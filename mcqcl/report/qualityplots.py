"""Figures of point-set quality: discrepancy vs N of a study (``metrics:``), 2-D
projections of a point set, and Fourier power spectra of 2-D point sets.

Like :mod:`mcqcl.report.plots` it uses matplotlib's object-oriented Figure API on an Agg canvas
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

from .plots import MARKERS, fmt_d, safe_name, save_figure, slope_label

__all__ = ["discrepancy_plot", "write_discrepancy_plots", "projections", "spectrum_plot",
           "sampler_sets", "projection_scores", "worst_projections", "worst_projections_plot"]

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
    :func:`mcqcl.execute.metrics.study_quality`)."""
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
            (line,) = ax.plot(n[ok], m[ok], marker=MARKERS[i % len(MARKERS)], markersize=4,
                              linewidth=1.2,
                              label=slope_label(f"{sampler}/{randomize}", srow))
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
        ax.set_title(f"{metric}" + (f", d = {fmt_d(d)}" if d is not None else ""))
        ax.grid(True, which="major", color="0.9", linewidth=0.6)
        if ax.lines:
            ax.legend(loc="lower left", fontsize=7, framealpha=0.85)
    fig.tight_layout()
    save_figure(fig, path)
    return fig


def write_discrepancy_plots(quality: pd.DataFrame, slopes: pd.DataFrame | None,
                            outdir) -> list[Path]:
    """``discrepancy_<metric>.png`` in ``outdir`` for every metric of ``quality``."""
    outdir = Path(outdir)
    written = []
    for metric in quality["metric"].drop_duplicates():
        p = outdir / f"discrepancy_{safe_name(metric)}.png"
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
    return _scatter_grid([(label, x, [(i, j, f"dims {i + 1}, {j + 1} (x[{i}], x[{j}])")
                                      for i, j in pairs]) for label, x in rows],
                         path=path, title=title)


def _scatter_grid(rows, *, path=None, title: str | None = None) -> Figure:
    """rows: (label, points (n, d), [(i, j, panel title), ...]); one row of scatter
    plots each, as many columns as the longest row."""
    fig, axes = _figure(len(rows), max(len(panels) for _, _, panels in rows), (3.1, 3.3))
    for r, (label, x, panels) in enumerate(rows):
        size = max(1.5, min(10.0, 1500.0 / max(len(x), 1)))
        for c in range(axes.shape[1]):
            ax = axes[r, c]
            if c >= len(panels):
                ax.set_axis_off()
                continue
            i, j, text = panels[c]
            ax.scatter(x[:, i], x[:, j], s=size, color="tab:blue", linewidths=0)
            ax.set_xlim(0, 1)
            ax.set_ylim(0, 1)
            ax.set_aspect("equal")
            ax.set_xticks([0, 0.5, 1])
            ax.set_yticks([0, 0.5, 1])
            ax.tick_params(labelsize=7)
            head = f"{label}: " if label else ""
            ax.set_title(f"{head}{text}", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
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
    from ..quality import power_spectrum, radial_average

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
    save_figure(fig, path)
    return fig


def sampler_sets(sampler: str, n: int, d: int, *, randomize: str = "none", seed: int = 0,
                 trials: int = 1, device=None) -> list[np.ndarray]:
    """The point sets of trials 0 .. trials - 1 (one set when the sampler and
    randomization are deterministic: every trial would repeat it)."""
    from ..api import points
    from ..errors import McqclError
    from ..catalog.registry import SAMPLERS

    if sampler not in SAMPLERS:
        raise McqclError(f"sampler: unknown sampler {sampler!r}; choose one of "
                         f"{', '.join(SAMPLERS)}")
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise McqclError(f"--trials: expected an integer >= 1, got {trials!r}")
    if randomize == "none" and not SAMPLERS[sampler].always_random:
        trials = 1
    return [points(sampler, n, d, randomize=randomize, seed=seed, trial=t, device=device)
            for t in range(trials)]


# ---- worst 2-D projections ----------------------------------------------------------------
_ALL_PAIRS_WORK = 1000 * 999 // 2 * 256 ** 2
"""pairs * n^2 up to which :func:`projection_scores` scores every pair by default (d = 1000
at n = 256, d = 500 at n = 512, d = 250 at n = 1024)."""

_BAND = 4
"""Beyond it: the pairs (j, j + k), k = 1 .. _BAND, for every j ..."""

_SAMPLE_DIMS = 128
_SAMPLE_SEED = 0
"""... and every pair among _SAMPLE_DIMS dimensions drawn by
``numpy.random.default_rng(_SAMPLE_SEED)`` (8128 pairs at d >= 128)."""

_TILE_BYTES = 8 << 20
"""Memory of one tile of pair kernels, (dimensions, rows, columns) doubles."""

_GROUP_DIMS = 256
"""Dimensions per block of the pair kernels (band and listed pairs)."""

_PAIR_METRIC = {  # metric: (const, weight of the single sum) in d = 2
    "centered": ((13 / 12) ** 2, 2.0), "l2_star": (1 / 9, 0.5),
    "wrap_around": (-(4 / 3) ** 2, 0.0), "mixture": ((19 / 12) ** 2, 2.0)}


def _kernel_tile(rows: np.ndarray, cols: np.ndarray, metric: str) -> np.ndarray:
    """The pair factor f(x_i, x_j) of ``metric`` (discrepancy.cl's) for the coordinates
    ``rows`` (c, R) against ``cols`` (c, C) of c dimensions: (c, R * C)."""
    c, r = rows.shape
    k = np.empty((c, r, cols.shape[1]))
    xi, xj = rows[:, :, None], cols[:, None, :]
    if metric == "centered":
        # 1 + (a_i + a_j - |x_i - x_j|) / 2 = 1 + min(a_i, a_j) on one side of 1/2, else 1
        np.minimum(np.abs(xi - 0.5), np.abs(xj - 0.5), out=k)
        k *= (xi >= 0.5) == (xj >= 0.5)
        k += 1.0
    elif metric == "l2_star":
        np.maximum(xi, xj, out=k)
        np.subtract(1.0, k, out=k)
    elif metric == "wrap_around":
        np.subtract(xi, xj, out=k)
        np.abs(k, out=k)
        k *= k - 1.0
        k += 1.5
    else:  # mixture
        np.subtract(xi, xj, out=k)
        np.abs(k, out=k)
        k *= 0.5 * k - 0.75
        k -= 0.25 * np.abs(xi - 0.5)
        k -= 0.25 * np.abs(xj - 0.5)
        k += 1.875
    return k.reshape(c, -1)


def _single_terms(xt: np.ndarray, metric: str) -> np.ndarray:
    a = np.abs(xt - 0.5)
    if metric == "centered":
        return 1.0 + 0.5 * a - 0.5 * a * a
    if metric == "l2_star":
        return 1.0 - xt * xt
    if metric == "mixture":
        return 5 / 3 - 0.25 * a - 0.25 * a * a
    return np.zeros_like(xt)


def _closing(metric: str, n: int, single, pair) -> np.ndarray:
    const, weight = _PAIR_METRIC[metric]
    value = const - (weight / n) * np.asarray(single) + np.asarray(pair) / (float(n) * n)
    return np.sqrt(np.maximum(value, 0.0)) if metric == "l2_star" else value


def _tiles(n: int, dims: int):
    """Row tiles [r0, r1) of the n x n pair matrix. The sum over all (i, j) is, over the
    tiles, the full square [r0, r1)^2 plus twice the rectangle [r0, r1) x [r1, n)."""
    step = int(np.clip(_TILE_BYTES // (8 * max(dims, 1) * n), 1, n))
    return [(r0, min(r0 + step, n)) for r0 in range(0, n, step)]


def _pair_sums_cross(xa: np.ndarray, xb: np.ndarray | None, metric: str) -> np.ndarray:
    """sum_ij f_p(i, j) f_q(i, j) for every p in xa (ca, n) and q in xb (cb, n) (xa itself
    when None): accumulated Gram matrices of kernel tiles, (ca, cb)."""
    n = xa.shape[1]
    same = xb is None
    xb = xa if same else xb
    out = np.zeros((len(xa), len(xb)))
    for r0, r1 in _tiles(n, len(xa) + (0 if same else len(xb))):
        for lo, hi, w in ((r0, r1, 1.0), (r1, n, 2.0)):
            if hi <= lo:
                continue
            ka = _kernel_tile(xa[:, r0:r1], xa[:, lo:hi], metric)
            kb = ka if same else _kernel_tile(xb[:, r0:r1], xb[:, lo:hi], metric)
            out += w * (ka @ kb.T)
    return out


def _scores_all_pairs(xt, dims, metric):
    """Every pair (dims[a], dims[b]), a < b."""
    dims = np.asarray(dims)
    n = xt.shape[1]
    g = _single_terms(xt[dims], metric)
    blocks = [np.arange(s, min(s + 2048, len(dims))) for s in range(0, len(dims), 2048)]
    out_i, out_j, out_v = [], [], []
    for a, ba in enumerate(blocks):
        for bb in blocks[a:]:
            same = bb is ba
            pair = _pair_sums_cross(xt[dims[ba]], None if same else xt[dims[bb]], metric)
            value = _closing(metric, n, g[ba] @ g[bb].T, pair)
            r, c = (np.triu_indices(len(ba), 1) if same
                    else np.indices(value.shape).reshape(2, -1))
            out_i.append(dims[ba][r])
            out_j.append(dims[bb][c])
            out_v.append(value[r, c])
    return np.concatenate(out_i), np.concatenate(out_j), np.concatenate(out_v)


def _scores_band(xt, band, metric):
    """The pairs (j, j + k), k = 1 .. band: blocks of _GROUP_DIMS consecutive dimensions
    overlapping by ``band``, each pair taken from the block whose first
    ``_GROUP_DIMS - band`` dimensions hold j."""
    d, n = xt.shape
    size = max(_GROUP_DIMS, 2 * band)
    step = size - band
    g = _single_terms(xt, metric)
    out_i, out_j, out_v = [], [], []
    for s in range(0, d - 1, step):
        e = min(s + size, d)
        rows = [e - s - off if e == d else min(step, e - s - off)
                for off in range(1, min(band, e - s - 1) + 1)]
        acc = [np.zeros(m) for m in rows]
        for r0, r1 in _tiles(n, e - s):
            for lo, hi, w in ((r0, r1, 1.0), (r1, n, 2.0)):
                if hi <= lo:
                    continue
                k = _kernel_tile(xt[s:e, r0:r1], xt[s:e, lo:hi], metric)
                for off, m in enumerate(rows, start=1):
                    acc[off - 1] += w * np.einsum("pm,pm->p", k[:m], k[off:off + m])
        for off, m in enumerate(rows, start=1):
            single = np.einsum("pm,pm->p", g[s:s + m], g[s + off:s + off + m])
            out_i.append(s + np.arange(m))
            out_j.append(s + off + np.arange(m))
            out_v.append(_closing(metric, n, single, acc[off - 1]))
        if e == d:
            break
    return np.concatenate(out_i), np.concatenate(out_j), np.concatenate(out_v)


def _scores_listed(xt, pairs, metric):
    """Given pairs (m, 2), in groups whose dimensions number at most _GROUP_DIMS."""
    n = xt.shape[1]
    values = np.empty(len(pairs))
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    start = 0
    while start < len(order):
        dims, stop = set(), start
        while stop < len(order):
            new = set(pairs[order[stop]].tolist()) - dims
            if len(dims) + len(new) > max(_GROUP_DIMS, 2):
                break
            dims |= new
            stop += 1
        group = order[start:stop]
        dims = np.array(sorted(dims))
        p = np.searchsorted(dims, pairs[group, 0])
        q = np.searchsorted(dims, pairs[group, 1])
        sub = xt[dims]
        acc = np.zeros(len(group))
        for r0, r1 in _tiles(n, len(dims)):
            for lo, hi, w in ((r0, r1, 1.0), (r1, n, 2.0)):
                if hi > lo:
                    k = _kernel_tile(sub[:, r0:r1], sub[:, lo:hi], metric)
                    acc += w * np.einsum("pm,pm->p", k[p], k[q])
        g = _single_terms(sub, metric)
        values[group] = _closing(metric, n, np.einsum("pm,pm->p", g[p], g[q]), acc)
        start = stop
    return pairs[:, 0], pairs[:, 1], values


def projection_scores(points, pairs=None, *, metric: str = "centered") -> pd.DataFrame:
    """The discrepancies of the 2-D projections of a point set (n, d) on pairs of its
    coordinates.

    Parameters
    ----------
    points : array_like, shape (n, d)
        Every coordinate in [0, 1]; d >= 2.
    pairs : None, "all" or a sequence of (i, j)
        **0-based** pairs (in any order, i != j; returned as i < j), ``"all"`` (every
        i < j), or None: every pair while pairs * n^2 <= 999 * 1000 / 2 * 256^2 (d = 1000
        at n = 256, d = 250 at n = 1024), else a subset: the pairs (j, j + k) for
        k = 1 .. 4 and every j, and every pair among 128 dimensions drawn by
        ``numpy.random.default_rng(0)`` (about 4 d + 8128 pairs).
    metric : {"centered", "l2_star", "wrap_around", "mixture"}
        The value for (i, j) is ``mcqcl.discrepancy(points[:, [i, j]], metric)``, in its
        convention (L2-star the square root, the others squared).

    Returns
    -------
    pandas.DataFrame
        ``i, j, score`` in the order of ``pairs`` (sorted by i, j otherwise);
        ``attrs["scan"]`` says which pairs, ``attrs["metric"]`` the metric.

    Notes
    -----
    Vectorized NumPy, not the device: the pair sum of (i, j) is the inner product of
    the n x n kernel matrices of coordinates i and j, accumulated over row tiles of the
    upper triangle (Gram matrices of tiles for all pairs, row-wise products for the band
    and given pairs). Each coordinate's kernel is computed once, so the cost is about
    d n^2 / 2 kernel entries plus n^2 / 2 multiply-adds per pair. Values equal the
    device's to rounding (~1e-15 absolute). Measured on 2 cores: all 19900 pairs of
    d = 200 at n = 256 in 0.2 s, the subset of d = 21201 at n = 256 in ~7 s, against
    ~0.7 ms per pair for ``mcqcl.discrepancy`` (its launch cost at this size).
    """
    from ..quality import DISCREPANCIES, QualityError, unit_points

    if metric not in DISCREPANCIES:
        raise QualityError(f"metric: unknown discrepancy {metric!r}; choose one of "
                           + ", ".join(DISCREPANCIES))
    x = unit_points(points)
    n, d = x.shape
    if d < 2:
        raise QualityError(f"points: a 2-D projection needs d >= 2, got d = {d}")
    xt = np.ascontiguousarray(x.T)
    if isinstance(pairs, str) and pairs != "all":
        raise QualityError(f"pairs: expected None, 'all' or a list of (i, j), got {pairs!r}")
    if isinstance(pairs, str) or (pairs is None
                                  and d * (d - 1) // 2 * n * n <= _ALL_PAIRS_WORK):
        scan = f"all {d * (d - 1) // 2} pairs"
        i, j, v = _scores_all_pairs(xt, np.arange(d), metric)
    elif pairs is None:
        rng = np.random.default_rng(_SAMPLE_SEED)
        sample = np.sort(rng.choice(d, size=min(_SAMPLE_DIMS, d), replace=False))
        bi, bj, bv = _scores_band(xt, _BAND, metric)
        si, sj, sv = _scores_all_pairs(xt, sample, metric)
        keep = (sj - si) > _BAND  # the band has the others
        i, j, v = (np.concatenate([bi, si[keep]]), np.concatenate([bj, sj[keep]]),
                   np.concatenate([bv, sv[keep]]))
        order = np.lexsort((j, i))
        i, j, v = i[order], j[order], v[order]
        scan = (f"{len(bi)} pairs (j, j + k), k = 1 .. {_BAND}, and {int(keep.sum())} "
                f"more among {len(sample)} random dimensions")
    else:
        try:
            arr = np.array([(int(p), int(q)) for p, q in pairs], dtype=np.int64).reshape(-1, 2)
        except (TypeError, ValueError):
            raise QualityError(f"pairs: expected pairs (i, j) of integers, got {pairs!r}") \
                from None
        if len(arr) == 0:
            raise QualityError("pairs: give at least one pair of dimensions")
        bad = (arr < 0) | (arr >= d) | (arr[:, :1] == arr[:, 1:])
        if bad.any():
            p, q = arr[np.argwhere(bad)[0, 0]]
            raise QualityError(f"pairs: ({p}, {q}) is not a pair of two dimensions in "
                               f"0 .. {d - 1} (0-based)")
        arr = np.sort(arr, axis=1)
        scan = f"{len(arr)} given pairs"
        i, j, v = _scores_listed(xt, arr, metric)
    frame = pd.DataFrame({"i": np.asarray(i, dtype=np.int64),
                          "j": np.asarray(j, dtype=np.int64),
                          "score": np.asarray(v, dtype=float)})
    frame.attrs.update(scan=scan, metric=metric)
    return frame


def worst_projections(sampler: str, n: int, d: int, *, randomize: str = "none", pairs=None,
                      top: int | None = 3, seed: int = 0, metric: str = "centered",
                      trial: int = 0, device=None) -> pd.DataFrame:
    """The worst 2-D projections of a sampler's point set: its pairs of dimensions with the
    largest discrepancy.

    Scores the projections of ``mcqcl.points(sampler, n, d, randomize=..., seed=...,
    trial=...)`` on pairs of coordinates by :func:`projection_scores` (``mcqcl.discrepancy``
    of the (n, 2) projection, vectorized over the pairs) and returns the ``top`` largest.

    Parameters
    ----------
    sampler, n, d, randomize, seed, trial, device
        As :func:`mcqcl.points`.
    pairs : None, "all" or a sequence of **0-based** (i, j)
        None: every pair while pairs * n^2 <= 999 * 1000 / 2 * 256^2 (d = 1000 at n = 256),
        else the pairs (j, j + k), k = 1 .. 4, for every j plus every pair among 128
        dimensions drawn at a fixed seed (``default_rng(0)``, not ``seed``); at d = 21201
        that subset takes ~5 s at n = 256 and ~50 s at n = 1024 on 2 cores.
        Given pairs score those (e.g. the worst pairs of another randomization).
    top : int or None
        How many to return (None: every scored pair).
    metric : {"centered", "l2_star", "wrap_around", "mixture"}

    Returns
    -------
    pandas.DataFrame
        ``i, j`` (0-based, i < j) and ``score``, worst first (ties by i, j).
        ``attrs``: ``scan`` (the pairs scored), ``scanned`` (how many), ``median`` (the
        median score over them), ``metric``, ``sampler``, ``randomize``, ``n``, ``d``.
    """
    from ..api import points
    from ..errors import McqclError

    if top is not None and (isinstance(top, bool) or not isinstance(top, int) or top < 1):
        raise McqclError(f"top: expected an integer >= 1 or None, got {top!r}")
    x = points(sampler, n, d, randomize=randomize, seed=seed, trial=trial, device=device)
    scores = projection_scores(x, pairs, metric=metric)
    ranked = scores.sort_values(["score", "i", "j"], ascending=[False, True, True],
                                kind="stable").reset_index(drop=True)
    out = ranked if top is None else ranked.head(top).reset_index(drop=True)
    out.attrs.update(scores.attrs, scanned=len(scores), median=float(scores["score"].median()),
                     sampler=sampler, randomize=randomize, n=n, d=d)
    return out


_SCORE_LABEL = {"l2_star": "L2*", "centered": "CD^2", "wrap_around": "WD^2", "mixture": "MD^2"}


def worst_projections_plot(cases, n: int, *, top: int = 3, metric: str = "centered",
                           seed: int = 0, trial: int = 0, path=None, title: str | None = None,
                           device=None) -> tuple[Figure, pd.DataFrame]:
    """Scatter plots of the worst 2-D projections of point sets, with their scores.

    Parameters
    ----------
    cases : sequence of (sampler, d, randomizations)
        Per case, :func:`worst_projections` of its first randomization picks the ``top``
        worst pairs; every randomization of the case gets one row of those same pairs,
        each panel titled with the pair (1-based dimensions) and that row's score.
    n, top, metric, seed, trial, device
        As :func:`worst_projections`.
    path, title
        Save the figure there as PNG; figure title.

    Returns
    -------
    (Figure, pandas.DataFrame)
        The figure and its numbers: ``sampler, d, randomize, rank, i, j`` (0-based),
        ``score``, ``ratio`` (score over the first randomization's score of the pair) and
        ``median`` (the first randomization's median over its scanned pairs).
    """
    from ..api import points

    rows, table = [], []
    short = _SCORE_LABEL.get(metric, metric)
    for sampler, d, randomizations in cases:
        randomizations = ([randomizations] if isinstance(randomizations, str)
                          else list(randomizations))
        worst = worst_projections(sampler, n, d, randomize=randomizations[0], top=top,
                                  seed=seed, trial=trial, metric=metric, device=device)
        pairs = list(zip(worst["i"].tolist(), worst["j"].tolist()))
        median = worst.attrs["median"]
        for r in randomizations:
            x = points(sampler, n, d, randomize=r, seed=seed, trial=trial, device=device)
            scores = (worst["score"].tolist() if r == randomizations[0]
                      else projection_scores(x, pairs, metric=metric)["score"].tolist())
            panels = []
            for rank, ((i, j), score, ref) in enumerate(zip(pairs, scores, worst["score"])):
                if r == randomizations[0]:
                    note = f", {score / median:.0f}x median" if median > 0 else ""
                else:
                    note = f" = {randomizations[0]} / {ref / score:.3g}" if score > 0 else ""
                panels.append((i, j, f"dims {i + 1}, {j + 1}\n{short} = {score:.3g}{note}"))
                table.append({"sampler": sampler, "d": d, "randomize": r, "rank": rank + 1,
                              "i": i, "j": j, "score": score,
                              "ratio": score / ref if ref > 0 else np.nan, "median": median})
            rows.append((f"{sampler}/{r}, d = {d}", x, panels))
    fig = _scatter_grid(rows, path=path, title=title)
    return fig, pd.DataFrame(table)
