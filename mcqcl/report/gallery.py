"""The lecture's pictures, reproducible: ``mcqcl gallery OUTDIR`` (:func:`write_gallery`).

Every point comes from mcqcl's own samplers on the device (:func:`mcqcl.points`), every
warp from ``kernels/integrands/warps.h`` on the device (the ``mcq_warp_apply`` kernel of
``kernels/test/warptest.cl``, :func:`warp`); the figures use matplotlib's object-oriented API
on an Agg canvas, as :mod:`mcqcl.report.plots` and :mod:`mcqcl.report.qualityplots` do. Each figure
function draws one PNG and returns the numbers behind it (the tests check those against
NumPy/SciPy oracles). The whole gallery takes 12 s on 2 cores with PoCL's kernel cache
warm, 18 s cold. The BSDF/light/MIS panels come from :func:`mcqcl.catalog.scene.comparison_figure`,
which draws with pyplot (and selects the Agg backend).
"""
from __future__ import annotations

import os
from fractions import Fraction
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from ..errors import McqclError

__all__ = [
    "FIGURES",
    "WARPS",
    "anchored_box_discrepancy",
    "discrepancy_box_figure",
    "disk_figure",
    "exponential_figure",
    "faure_figure",
    "hemisphere_figure",
    "koksma_hlawka_figure",
    "latin_hypercube_steps_figure",
    "mis_figure",
    "pixel_figure",
    "radical_inverse",
    "radical_inverse_figure",
    "radical_inverse_table",
    "spectrum_figure",
    "strata_figure",
    "warp",
    "write_gallery",
]

DPI = 100
SEED = 2024
_DOT = "tab:blue"


def _figure(rows: int, cols: int, size: tuple[float, float]):
    fig = Figure(figsize=(size[0] * cols, size[1] * rows))
    FigureCanvasAgg(fig)
    return fig, np.asarray(fig.subplots(rows, cols, squeeze=False))


def _save(fig: Figure, path) -> None:
    from .plots import save_figure

    fig.tight_layout()
    save_figure(fig, path, dpi=DPI)


def _unit_square(ax, title: str, lim=(0.0, 1.0)) -> None:
    ax.set_xlim(*lim)
    ax.set_ylim(*lim)
    ax.set_aspect("equal")
    ax.set_xticks([lim[0], (lim[0] + lim[1]) / 2, lim[1]])
    ax.set_yticks([lim[0], (lim[0] + lim[1]) / 2, lim[1]])
    ax.tick_params(labelsize=7)
    ax.set_title(title, fontsize=8)


def _grid(ax, k: int, *, color="0.55", lw=0.8, lim=1.0) -> None:
    for t in np.linspace(0.0, lim, k + 1):
        ax.axvline(t, color=color, linewidth=lw, zorder=0)
        ax.axhline(t, color=color, linewidth=lw, zorder=0)


# ---- the device's warps ------------------------------------------------------------------
WARPS = ("exponential", "disk_polar", "concentric_disk", "uniform_hemisphere",
         "cosine_hemisphere")
"""The warps :func:`warp` applies (ids from warptest.cl's ``MCQ_WARP_*``)."""


def _warp_ids() -> dict[str, int]:
    import re

    from .. import codegen

    text = codegen.kernel_path("warptest.cl").read_text()
    return {m[1].lower(): int(m[2]) for m in re.finditer(r"#define MCQ_WARP_(\w+) (\d+)", text)}


def warp(name: str, u, *, param: float = 0.0, device=None) -> np.ndarray:
    """Apply the warp ``name`` of ``kernels/integrands/warps.h`` on the device to uniforms ``u``
    (n, 2) (or (n,) for the 1-D exponential): returns (n, 4) = x, y, z and the warp's
    pdf at the sample (``param``: the exponential's rate)."""
    import pyopencl as cl

    from .. import codegen
    from ..device import get_device, require_fp64

    if name not in WARPS:
        raise McqclError(f"warp: unknown warp {name!r}; choose one of {', '.join(WARPS)}")
    dev = get_device(device)
    require_fp64(dev)
    u = np.asarray(u, dtype=np.float64)
    u = u.reshape(-1, 1) if u.ndim == 1 else u
    n = len(u)
    rows = np.zeros((2, n))
    rows[: u.shape[1]] = u.T
    src = "#define MCQ_W 1\n" + codegen.expand("warptest.cl")
    prg = dev.program(("warptest", 1, codegen.kernels_version()), src, codegen.BUILD_OPTIONS)
    mf = cl.mem_flags
    ib = cl.Buffer(dev.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=rows)
    ob = cl.Buffer(dev.context, mf.WRITE_ONLY, size=4 * n * 8)
    cl.Kernel(prg, "mcq_warp_apply")(dev.queue, (n,), None, np.uint32(_warp_ids()[name]),
                                     np.float64(param), np.float64(0.0), np.uint64(n), ib, ob)
    out = np.empty((4, n))
    cl.enqueue_copy(dev.queue, out, ob)
    return out.T


# ---- 1. stratified point sets --------------------------------------------------------------
def strata_figure(path, *, n: int = 16, seed: int = SEED, device=None) -> dict:
    """random, jittered, Latin hypercube and multi-jittered sets of ``n`` = k^2 points,
    each with its strata: the k x k cells (thick) and the n rows and columns (thin)."""
    from ..api import points

    k = round(np.sqrt(n))
    if k * k != n:
        raise McqclError(f"n: expected a square number of points, got {n}")
    names = ["random", "jittered", "latin_hypercube", "multi_jittered"]
    sets = {s: points(s, n, 2, seed=seed, device=device) for s in names}
    fig, axes = _figure(1, 4, (2.6, 2.8))
    for ax, s in zip(axes[0], names):
        x = sets[s]
        if s in ("latin_hypercube", "multi_jittered"):
            _grid(ax, n, color="0.85", lw=0.5)
        if s != "latin_hypercube":
            _grid(ax, k)
        cells = np.floor(x * k).astype(int)
        empty = k * k - len({tuple(c) for c in cells})
        ax.scatter(x[:, 0], x[:, 1], s=14, color=_DOT, linewidths=0, zorder=3)
        what = {"random": f"{empty} of {k * k} cells empty",
                "jittered": "one point per cell",
                "latin_hypercube": f"one per row and column of {n}",
                "multi_jittered": "both"}[s]
        _unit_square(ax, f"{s}, n = {n}\n{what}")
    _save(fig, path)
    return sets


def latin_hypercube_steps_figure(path, *, n: int = 8, seed: int = SEED, device=None) -> dict:
    """A Latin hypercube as steps, taken apart from mcqcl's own set: point i of
    ``mcqcl.points("latin_hypercube", n, 2)`` lies in row pi_j(i) of dimension j at a
    jitter e_ij; (i + e_i0, i + e_i1) / n is the jittered diagonal, shuffling the columns
    gives (pi_0(i) + e_i0, i + e_i1) / n, then shuffling the rows mcqcl's points."""
    from ..api import points

    x = points("latin_hypercube", n, 2, seed=seed, device=device)
    rows = np.minimum(np.floor(x * n), n - 1)
    jitter = x * n - rows
    i = np.arange(n, dtype=float)
    steps = {"1. jittered diagonal": np.column_stack([i + jitter[:, 0], i + jitter[:, 1]]) / n,
             "2. columns shuffled": np.column_stack([x[:, 0], (i + jitter[:, 1]) / n]),
             "3. rows shuffled": x}
    fig, axes = _figure(1, 3, (2.7, 2.9))
    for ax, (label, p) in zip(axes[0], steps.items()):
        _grid(ax, n, color="0.8", lw=0.6)
        ax.scatter(p[:, 0], p[:, 1], s=22, color=_DOT, linewidths=0, zorder=3)
        for k, (px, py) in enumerate(p):
            ax.annotate(str(k), (px, py), xytext=(3, 3), textcoords="offset points",
                        fontsize=6, color="0.3")
        _unit_square(ax, f"latin_hypercube, n = {n}\n{label}")
    _save(fig, path)
    return {"points": x, "rows": rows.astype(int), **steps}


# ---- 2. samples per pixel ------------------------------------------------------------------
def pixel_figure(path, *, pixels: int = 4, spps=(4, 8), device=None) -> dict:
    """The first spp * pixels^2 points of Halton and Sobol' (unscrambled) over a
    pixels x pixels grid, with each pixel's count: Sobol' puts exactly spp in every pixel
    (a (0, m, 2)-net in base 2), Halton's base 3 does not align with the pixels."""
    from ..api import points

    fig, axes = _figure(2, len(spps), (3.1, 3.3))
    counts = {}
    for r, s in enumerate(("halton", "sobol")):
        for c, spp in enumerate(spps):
            n = spp * pixels * pixels
            x = points(s, n, 2, device=device) * pixels
            cell = np.minimum(np.floor(x).astype(int), pixels - 1)
            count = np.zeros((pixels, pixels), dtype=int)
            np.add.at(count, (cell[:, 1], cell[:, 0]), 1)
            counts[(s, spp)] = count
            ax = axes[r, c]
            _grid(ax, pixels, lim=pixels)
            ax.scatter(x[:, 0], x[:, 1], s=8, color=_DOT, linewidths=0, zorder=3)
            for i in range(pixels):
                for j in range(pixels):
                    ax.text(j + 0.06, i + 0.06, str(count[i, j]), fontsize=6, color="tab:red",
                            zorder=4)
            spread = (f"exactly {count.min()} in every pixel" if count.min() == count.max()
                      else f"{count.min()} to {count.max()} per pixel")
            _unit_square(ax, f"{s}, {spp} spp over {pixels}x{pixels} pixels (n = {n})\n"
                         f"{spread}", lim=(0, pixels))
            ax.set_xticks(range(pixels + 1))
            ax.set_yticks(range(pixels + 1))
    _save(fig, path)
    return counts


# ---- 3. Halton projections with and without Faure's permutation ----------------------------
FAURE_PAIRS = ((9, 10), (19, 20), (29, 30))
"""1-based dimension pairs, as ``mcqcl plot-points --pairs``."""


def faure_figure(path, *, n: int = 256, d: int = 30, device=None) -> dict:
    """``mcqcl plot-points halton --n 256 --d 30 --pairs 9,10 19,20 29,30 --randomize none
    faure``: the projections on high bases fall on lines; Faure's permutation breaks
    them up."""
    from ..api import points
    from .qualityplots import projections

    sets = {f"halton/{r}": points("halton", n, d, randomize=r, device=device)
            for r in ("none", "faure")}
    fig = projections(sets, [(i - 1, j - 1) for i, j in FAURE_PAIRS],
                      title=f"Halton, n = {n}, d = {d}: without and with Faure's permutation")
    _save(fig, path)
    return sets


# ---- 4. the radical inverse ----------------------------------------------------------------
def radical_inverse(i: int, base: int = 2) -> Fraction:
    """phi_b(i): the digits of i mirrored at the radix point, exactly."""
    value, scale = Fraction(0), Fraction(1, base)
    while i > 0:
        i, digit = divmod(i, base)
        value += digit * scale
        scale /= base
    return value


def radical_inverse_table(n_max: int = 5, base: int = 2) -> list[dict]:
    """Rows n = 1 .. n_max: n, its digits in ``base``, the mirrored digits and phi_b(n)."""
    rows = []
    for i in range(1, n_max + 1):
        digits = np.base_repr(i, base)
        rows.append({"n": i, "digits": digits, "mirrored": "0." + digits[::-1],
                     "phi": radical_inverse(i, base)})
    return rows


def radical_inverse_figure(path, *, n_max: int = 5, device=None) -> dict:
    """The table of phi_2(n), n = 1 .. n_max, beside the points on [0, 1) numbered in
    order; the values drawn are the first coordinate of mcqcl's Halton points."""
    from ..api import points

    table = radical_inverse_table(n_max)
    halton = points("halton", n_max + 1, 1, device=device)[1:, 0]
    fig = Figure(figsize=(7.6, 2.3))
    FigureCanvasAgg(fig)
    ax_t, ax_l = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.1, 1.4]})
    ax_t.set_axis_off()
    cells = [[str(r["n"]), r["digits"], r["mirrored"], f"{r['phi']} = {float(r['phi']):g}"]
             for r in table]
    tab = ax_t.table(cellText=cells, colLabels=["n", "n in base 2", "mirrored",
                                                "phi_2(n)"], loc="center", cellLoc="center")
    tab.auto_set_font_size(False)
    tab.set_fontsize(8)
    tab.scale(1.0, 1.25)
    ax_t.set_title("the radical inverse in base 2", fontsize=9)
    ax_l.axhline(0, color="0.3", linewidth=1)
    for t in np.linspace(0, 1, 9):
        ax_l.plot([t, t], [-0.03, 0.03], color="0.6", linewidth=0.8)
    ax_l.scatter(halton, np.zeros_like(halton), s=30, color=_DOT, zorder=3)
    for i, v in enumerate(halton, start=1):
        ax_l.annotate(str(i), (v, 0), xytext=(0, 7), textcoords="offset points",
                      ha="center", fontsize=8)
    ax_l.set_xlim(-0.02, 1.02)
    ax_l.set_ylim(-0.08, 0.12)
    ax_l.set_yticks([])
    ax_l.set_xticks([0, 0.25, 0.5, 0.75, 1])
    ax_l.tick_params(labelsize=7)
    for side in ("left", "right", "top"):
        ax_l.spines[side].set_visible(False)
    ax_l.set_title("mcqcl.points('halton', 6, 1)[1:]: each point falls in a largest gap",
                   fontsize=8)
    _save(fig, path)
    return {"table": table, "halton": halton}


# ---- 5. an anchored box ----------------------------------------------------------------------
def anchored_box_discrepancy(x) -> dict:
    """The worst anchored box [0, a) x [0, b) of a 2-D set by brute force over the
    critical grid (a, b in the coordinates and 1): count and area of the box where
    |count / n - area| is largest (counting the points on its upper edges for a box
    whose count is too high, the sup over boxes approached from above)."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    gx = np.unique(np.append(x[:, 0], 1.0))
    gy = np.unique(np.append(x[:, 1], 1.0))
    best = None
    for a in gx:
        for b in gy:
            area = a * b
            open_ = int(np.sum((x[:, 0] < a) & (x[:, 1] < b)))
            closed = int(np.sum((x[:, 0] <= a) & (x[:, 1] <= b)))
            for count, local in ((open_, area - open_ / n), (closed, closed / n - area)):
                if best is None or local > best["local"]:
                    best = {"a": float(a), "b": float(b), "count": count, "n": n,
                            "area": float(area), "local": float(local)}
    return best


def discrepancy_box_figure(path, *, n: int = 16, device=None) -> dict:
    """One anchored box [0, a) x [0, b) over 16 Halton points: its count / n against its
    area; the worst such box gives the star discrepancy D*."""
    from ..api import points
    from ..quality import star_discrepancy

    x = points("halton", n, 2, device=device)
    fixed = {"a": 0.6, "b": 0.5}
    inside = (x[:, 0] < fixed["a"]) & (x[:, 1] < fixed["b"])
    fixed.update(count=int(inside.sum()), n=n, area=fixed["a"] * fixed["b"])
    worst = anchored_box_discrepancy(x)
    dstar, kind = star_discrepancy(x)
    fig, axes = _figure(1, 2, (3.3, 3.6))
    for ax, box, label in ((axes[0, 0], fixed, "a box"), (axes[0, 1], worst, "the worst box")):
        a, b = box["a"], box["b"]
        ax.add_patch(Rectangle((0, 0), a, b, facecolor="tab:orange", alpha=0.25,
                               edgecolor="tab:orange", linewidth=1.2))
        closed = box is worst and box["local"] == box["count"] / n - box["area"]
        hit = ((x[:, 0] <= a) & (x[:, 1] <= b)) if closed else ((x[:, 0] < a) & (x[:, 1] < b))
        ax.scatter(x[~hit, 0], x[~hit, 1], s=16, color="0.5", linewidths=0, zorder=3)
        ax.scatter(x[hit, 0], x[hit, 1], s=16, color="tab:red", linewidths=0, zorder=3)
        ax.plot([a], [b], marker="+", color="k", markersize=8)
        ax.text(a, b, f" ({a:.3g}, {b:.3g})", fontsize=7, va="bottom")
        local = box["count"] / n - box["area"]
        _unit_square(ax, f"{label}: count/n = {box['count']}/{n} = {box['count'] / n:.3g}\n"
                     f"area = {box['area']:.3g}, |difference| = {abs(local):.3g}")
    fig.suptitle(f"anchored boxes over Halton, n = {n}: D* = {dstar:.4g} ({kind})",
                 fontsize=9)
    _save(fig, path)
    return {"points": x, "fixed": fixed, "worst": worst, "star": (dstar, kind)}


# ---- 6. power spectra -----------------------------------------------------------------------
SPECTRUM_SETS = ("random", "jittered", "sobol/owen", "halton")


def spectrum_figure(path, *, n: int = 256, trials: int = 8, device=None) -> dict:
    """``mcqcl plot-spectrum random jittered sobol/owen halton --n 256 --trials 8
    --seed 2024``."""
    from ..device import get_device
    from .qualityplots import sampler_sets, spectrum_plot

    dev = get_device(device)
    sets = {}
    for name in SPECTRUM_SETS:
        sampler, _, randomize = name.partition("/")
        sets[f"{sampler}/{randomize or 'none'}"] = sampler_sets(
            sampler, n, 2, randomize=randomize or "none", seed=SEED, trials=trials, device=dev)
    fig = spectrum_plot(sets, resolution=64, title=f"Fourier power spectra, n = {n}")
    _save(fig, path)
    return sets


# ---- 7. inversion: free-flight distances ----------------------------------------------------
def exponential_figure(path, *, rate: float = 2.0, n: int = 4096, device=None) -> dict:
    """Free-flight distances t = -ln(1 - u) / sigma_t by inversion of the CDF (the device's
    exponential warp on mcqcl's random points), as a histogram against the pdf."""
    from ..api import points

    u = points("random", n, 1, seed=SEED, device=device)[:, 0]
    out = warp("exponential", u, param=rate, device=device)
    t, pdf = out[:, 0], out[:, 3]
    fig, axes = _figure(1, 2, (3.6, 3.0))
    ax = axes[0, 0]
    grid = np.linspace(0, 3.0 / rate, 200)
    ax.plot(grid, 1 - np.exp(-rate * grid), color="tab:red", linewidth=1.2,
            label="CDF 1 - exp(-sigma t)")
    for ui, ti in zip(u[:6], t[:6]):
        ax.plot([0, ti, ti], [ui, ui, 0], color="0.5", linewidth=0.7)
        ax.plot([ti], [0], marker="v", color=_DOT, markersize=5)
    ax.set_xlim(0, 3.0 / rate)
    ax.set_ylim(0, 1)
    ax.set_xlabel("t", fontsize=8)
    ax.set_ylabel("u", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("inversion: u on the CDF gives t", fontsize=8)
    ax = axes[0, 1]
    ax.hist(t, bins=40, range=(0, 4.0 / rate), density=True, color=_DOT, alpha=0.6,
            label=f"{n} samples")
    grid = np.linspace(0, 4.0 / rate, 200)
    ax.plot(grid, rate * np.exp(-rate * grid), color="tab:red", linewidth=1.2,
            label="pdf sigma exp(-sigma t)")
    ax.set_xlabel("free-flight distance t", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7)
    ax.set_title(f"sigma_t = {rate:g}: mean {t.mean():.4f} (1/sigma = {1 / rate:g})",
                 fontsize=8)
    _save(fig, path)
    return {"u": u, "t": t, "pdf": pdf, "rate": rate}


# ---- 8. hemisphere sampling -----------------------------------------------------------------
def hemisphere_figure(path, *, n: int = 1024, device=None) -> dict:
    """Uniform and cosine-weighted hemisphere directions (the device's warps on Sobol'
    points, Owen-scrambled), projected to the disk (x, y), and the density of
    cos(theta) against each warp's."""
    from ..api import points

    u = points("sobol", n, 2, randomize="owen", seed=SEED, device=device)
    dirs = {w: warp(w, u, device=device) for w in ("uniform_hemisphere", "cosine_hemisphere")}
    fig, axes = _figure(1, 3, (3.0, 3.1))
    for ax, (w, out) in zip(axes[0], dirs.items()):
        ax.add_patch(Circle((0, 0), 1, fill=False, color="0.5", linewidth=0.8))
        ax.scatter(out[:, 0], out[:, 1], s=3, color=_DOT, linewidths=0)
        _unit_square(ax, f"{w}, n = {n}\n(x, y) of the direction", lim=(-1.02, 1.02))
    ax = axes[0, 2]
    c = np.linspace(0, 1, 100)
    for (w, out), color, exact in zip(dirs.items(), ("tab:blue", "tab:orange"),
                                      (np.ones_like(c), 2 * c)):
        ax.hist(out[:, 2], bins=20, range=(0, 1), density=True, histtype="step", color=color,
                label=w)
        ax.plot(c, exact, color=color, linestyle="--", linewidth=0.8)
    ax.set_xlabel("cos(theta)", fontsize=8)
    ax.set_title("density of cos(theta): 1 and 2 cos(theta)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=6, loc="upper left")
    _save(fig, path)
    return {"u": u, **dirs}


# ---- 9. disk sampling done wrong and right --------------------------------------------------
def disk_figure(path, *, n: int = 2048, device=None) -> dict:
    """Polar disk sampling with r = u (wrong: clumps at the centre) and r = sqrt(u) (the
    device's disk_polar warp), with the area density per ring."""
    from ..api import points

    u = points("random", n, 2, seed=SEED, device=device)
    phi = 2 * np.pi * u[:, 1]
    wrong = np.column_stack([u[:, 0] * np.cos(phi), u[:, 0] * np.sin(phi)])
    right = warp("disk_polar", u, device=device)[:, :2]
    fig, axes = _figure(1, 3, (3.0, 3.1))
    for ax, (label, x) in zip(axes[0], (("r = u (wrong)", wrong), ("r = sqrt(u)", right))):
        ax.add_patch(Circle((0, 0), 1, fill=False, color="0.5", linewidth=0.8))
        ax.scatter(x[:, 0], x[:, 1], s=2, color=_DOT, linewidths=0)
        _unit_square(ax, f"{label}, n = {n}", lim=(-1.02, 1.02))
    ax = axes[0, 2]
    edges = np.linspace(0, 1, 11)
    ring_area = np.pi * np.diff(edges ** 2)
    density = {}
    for (label, x), color in zip((("r = u", wrong), ("r = sqrt(u)", right)),
                                 ("tab:red", "tab:blue")):
        counts, _ = np.histogram(np.hypot(x[:, 0], x[:, 1]), bins=edges)
        density[label] = counts / (n * ring_area)
        ax.stairs(density[label], edges, color=color, label=label, linewidth=1.2)
    ax.axhline(1 / np.pi, color="0.4", linestyle="--", linewidth=0.8, label="uniform 1/pi")
    ax.set_ylim(0, None)
    ax.set_xlabel("r", fontsize=8)
    ax.set_title("points per unit area, by ring", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7)
    _save(fig, path)
    return {"u": u, "wrong": wrong, "right": right, "density": density, "edges": edges}


# ---- 10. BSDF vs light vs MIS ---------------------------------------------------------------
MIS_SCENE = {
    "point": {"position": [0, 0, 0], "normal": [0, 0, 1]},
    "image": {"width": 64, "height": 64, "x": [-2, 2], "y": [-2, 2]},
    "bsdf": {"type": "lambert", "albedo": 0.8},
    "lights": [{"type": "sphere", "center": [0.4, 0.3, 1.2], "radius": 0.5, "radiance": 4.0}],
}
"""The sphere light of configs/rendering.yaml, 64 x 64 pixels."""


def mis_figure(path, *, spp: int = 4, ref_spp: int = 256, device=None) -> dict:
    """:func:`mcqcl.catalog.scene.comparison_figure`: the reference (mis_balance, ``ref_spp`` spp,
    scrambled Sobol') beside bsdf, light, mis_balance and mis_power at ``spp`` spp."""
    from ..catalog.scene import comparison_figure

    return comparison_figure(MIS_SCENE, path, spp=spp, ref_spp=ref_spp,
                             title=f"sphere light over a Lambertian plane, {spp} spp",
                             device=device)


# ---- 11. the Koksma–Hlawka bound -----------------------------------------------------------
KH_CASES = (("genz_gaussian", {"a": 2.0, "u": 0.3}), ("genz_discontinuous", {"a": 1.0, "u": 0.6}))
KH_LINES = (("sobol", "none", 1), ("sobol", "owen", 8), ("random", "none", 8))


def koksma_hlawka_figure(path, *, d: int = 2, ns=tuple(2 ** k for k in range(4, 11)),
                         device=None):
    """V_HK(f) D*(P) (:func:`mcqcl.koksma_hlawka.koksma_hlawka`, exact D*) beside the
    measured error (|error| of unscrambled Sobol', the RMSE over 8 trials of scrambled
    Sobol' and of random points; the bound of a randomized set is its mean over 4
    trials), per N, for two Genz product integrands in d = 2."""
    import pandas as pd

    from ..koksma_hlawka import koksma_hlawka
    from .plots import MARKERS

    frames = []
    fig, axes = _figure(1, len(KH_CASES), (4.3, 3.8))
    for ax, (name, prm) in zip(axes[0], KH_CASES):
        for i, (sampler, randomize, trials) in enumerate(KH_LINES):
            df = koksma_hlawka(name, d, sampler, ns, randomize=randomize, trials=trials,
                               star_trials=min(trials, 4), seed=SEED, device=device, **prm)
            frames.append(df)
            label = f"{sampler}/{randomize}"
            err = df["abs_error"] if trials == 1 else df["rmse"]
            (line,) = ax.plot(df["n"], df["bound"], linestyle="--", linewidth=1.1,
                              marker=MARKERS[i], markersize=3, label=f"{label}: V_HK D*")
            ax.plot(df["n"], err, color=line.get_color(), linewidth=1.2, marker=MARKERS[i],
                    markersize=4, label=f"{label}: " + ("|error|" if trials == 1 else
                                                        f"RMSE, {trials} trials"))
        var = frames[-1]["variation"].iloc[0]
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("N", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, which="major", color="0.9", linewidth=0.6)
        params = ", ".join(f"{k} = {v:g}" for k, v in prm.items())
        ax.set_title(f"{name} ({params}), d = {d}: V_HK = {var:.4g}", fontsize=8)
        ax.legend(fontsize=6, loc="lower left", framealpha=0.85)
    table = pd.concat(frames, ignore_index=True)
    fig.suptitle("Koksma–Hlawka: V_HK D* (dashed) bounds the error and is loose: bound / "
                 f"error {table['ratio'].min():.0f}x to {table['ratio'].max():.0f}x",
                 fontsize=9)
    _save(fig, path)
    return table


# ---- the gallery -----------------------------------------------------------------------------
FIGURES = {
    "strata.png": strata_figure,
    "latin_hypercube_steps.png": latin_hypercube_steps_figure,
    "pixels.png": pixel_figure,
    "halton_faure.png": faure_figure,
    "radical_inverse.png": radical_inverse_figure,
    "discrepancy_box.png": discrepancy_box_figure,
    "power_spectra.png": spectrum_figure,
    "exponential.png": exponential_figure,
    "hemisphere.png": hemisphere_figure,
    "disk.png": disk_figure,
    "mis.png": mis_figure,
    "koksma_hlawka.png": koksma_hlawka_figure,
}
"""File name -> the function that draws it (``fn(path, device=...)``)."""


def _outdir(outdir) -> Path:
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise McqclError(f"OUTDIR: {outdir} is a file, not a directory; give a directory "
                         "(it is created if missing)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise McqclError(f"OUTDIR: cannot create {outdir}: {exc.strerror or exc}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise McqclError(f"OUTDIR: {outdir} is not writable")
    return out


def write_gallery(outdir, *, device=None, only=None) -> dict:
    """Write the gallery's PNGs (:data:`FIGURES`) into ``outdir`` (created if missing).
    ``only``: a subset of the file names. Returns {path: the numbers behind it}."""
    from ..device import get_device

    out = _outdir(outdir)
    names = list(FIGURES) if only is None else list(only)
    for name in names:
        if name not in FIGURES:
            raise McqclError(f"only: unknown figure {name!r}; choose among {', '.join(FIGURES)}")
    dev = get_device(device)
    result = {}
    for name in names:
        path = out / name
        try:
            result[path] = FIGURES[name](path, device=dev)
        except OSError as exc:
            raise McqclError(f"OUTDIR: cannot write {path}: {exc.strerror or exc}") from None
    return result
