"""Quality measures of point sets: discrepancies, t-values of digital nets, elementary
interval counts and Fourier power spectra.

Points come in as NumPy arrays (from :func:`mcqcl.points` or anywhere else) and numbers
go out; :func:`quality_table` ties the two together for one sampler configuration and
returns the long table the CLI prints. The O(n^2 d) pair sums of the L2-type
discrepancies run in ``kernels/discrepancy.cl`` on an OpenCL device; everything else is
vectorized NumPy.
"""
from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence

import numpy as np
import pandas as pd
import pyopencl as cl

from . import codegen
from .catalog import tables
from .device import get_device, require_fp64
from .errors import McqclError

DISCREPANCIES = ("l2_star", "centered", "wrap_around", "mixture")
"""The methods of :func:`discrepancy`, in the order :func:`quality_table` reports them."""

QUALITY_COLUMNS = ["sampler", "randomize", "d", "n", "trial", "metric", "value"]

_LANES = 8
"""Rows per work-item in discrepancy.cl (its MCQ_W default)."""

_MAX_COMPILED_D = 16
"""Dimensions up to this get a program with the dimension compiled in (the rows'
coordinates then stay in registers: ~2x faster); larger ones share one program."""

_MAX_STAR_CELLS = 1 << 24
_MAX_T_VALUE_CHECKS = 2_000_000


class QualityError(McqclError, ValueError):
    """A bad argument to a quality measure (a ValueError, and an McqclError for the CLI)."""


def unit_points(points, what: str = "points") -> np.ndarray:
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1:
        raise QualityError(f"{what}: expected an array of shape (n, d) with n, d >= 1, "
                           f"got shape {x.shape}")
    if not np.all((x >= 0.0) & (x <= 1.0)):  # also rejects NaN
        bad = np.argwhere(~((x >= 0.0) & (x <= 1.0)))[0]
        raise QualityError(f"{what}: every coordinate must lie in [0, 1]; "
                           f"point {bad[0]}, coordinate {bad[1]} is {x[tuple(bad)]!r}")
    return np.ascontiguousarray(x)


# ---- L2-type discrepancies ------------------------------------------------------------
def _pair_sum_parts(dev, x: np.ndarray, method: str) -> np.ndarray:
    """Per-row (sum, compensation) of the pair sum S2 from the device, shape (2, n)."""
    n, d = x.shape
    if n >= 1 << 31:
        raise QualityError(f"points: n = {n} is too large for the discrepancy kernel")
    compiled_d = d <= _MAX_COMPILED_D
    options = list(codegen.BUILD_OPTIONS) + ([f"-DMCQ_D={d}"] if compiled_d else [])
    prg = dev.program(("discrepancy", codegen.kernels_version(), d if compiled_d else None),
                      codegen.expand("discrepancy.cl"), options)
    n_pad = -(-n // _LANES) * _LANES
    xt = np.full((d, n_pad), 0.5)
    xt[:, :n] = x.T
    mf = cl.mem_flags
    xt_buf = cl.Buffer(dev.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=xt)
    out = np.empty((2, n_pad))
    sum_buf = cl.Buffer(dev.context, mf.WRITE_ONLY, size=out[0].nbytes)
    comp_buf = cl.Buffer(dev.context, mf.WRITE_ONLY, size=out[1].nbytes)
    work_items = (n_pad // _LANES + 1) // 2
    cl.Kernel(prg, f"mcq_disc_{method}")(dev.queue, (work_items,), (1,), np.uint32(n),
                                         np.uint32(d), np.uint32(n_pad), xt_buf, sum_buf,
                                         comp_buf)
    cl.enqueue_copy(dev.queue, out[0], sum_buf)
    cl.enqueue_copy(dev.queue, out[1], comp_buf)
    return out[:, :n]


def discrepancy(points, method: str = "centered", *, device=None) -> float:
    r"""An L2-type discrepancy of a point set, as ``scipy.stats.qmc.discrepancy`` defines it.

    The O(n^2 d) pair sum runs on an OpenCL device: each work-item sums a block of rows
    against the columns at and above the diagonal in a fixed order with Neumaier
    compensation, and the host adds the per-row sums and the O(n d) single sum exactly
    (``math.fsum``). The result is therefore deterministic, and usually closer to the
    exact value than scipy's plain running sum: where the value is tiny next to its
    terms (n large, well-spread points) the two differ by scipy's rounding, up to a few
    1e-13 of the constant term (13/12)^d, (4/3)^d or (19/12)^d at n = 1024 (for Sobol
    n = 1024, d = 2, WD: scipy 4e-7 relative from the exact value, this 6e-11).

    Parameters
    ----------
    points : array_like, shape (n, d)
        The point set; every coordinate in [0, 1].
    method : {"l2_star", "centered", "wrap_around", "mixture"}
        scipy's ``"L2-star"``, ``"CD"``, ``"WD"`` and ``"MD"``.
    device : str, pyopencl.Context, pyopencl.CommandQueue or mcqcl Device, optional
        Defaults to MCQCL_DEVICE or PoCL's CPU device.

    Returns
    -------
    float
        scipy's convention, which differs between the methods:

        * ``"l2_star"``: the L2-star discrepancy itself, the **square root** of
          Warnock's formula :math:`3^{-d} - \frac{2^{1-d}}{n} \sum_i \prod_k (1 - x_{ik}^2)
          + \frac{1}{n^2} \sum_{i,j} \prod_k (1 - \max(x_{ik}, x_{jk}))`;
        * ``"centered"``, ``"wrap_around"``, ``"mixture"``: the **squared** discrepancy
          (Hickernell's CD^2 and WD^2, Zhou, Fang and Ning's MD^2; no square root), e.g.
          :math:`CD^2 = (13/12)^d - \frac{2}{n} \sum_i \prod_k (1 + \frac{1}{2}|x_{ik} -
          \frac{1}{2}| - \frac{1}{2}|x_{ik} - \frac{1}{2}|^2) + \frac{1}{n^2} \sum_{i,j}
          \prod_k (1 + \frac{1}{2}|x_{ik} - \frac{1}{2}| + \frac{1}{2}|x_{jk} -
          \frac{1}{2}| - \frac{1}{2}|x_{ik} - x_{jk}|)`.

    Raises
    ------
    ValueError
        If a coordinate lies outside [0, 1] (or is NaN), the array is not (n, d), or the
        method is unknown.

    References
    ----------
    .. [1] T. T. Warnock, "Computational investigations of low discrepancy point sets",
       in Applications of Number Theory to Numerical Analysis, Academic Press, 1972,
       pp. 319-343.
    .. [2] F. J. Hickernell, "A generalized discrepancy and quadrature error bound",
       Math. Comp. 67 (1998), 299-322.
    .. [3] Y.-D. Zhou, K.-T. Fang and J.-H. Ning, "Mixture discrepancy for quasi-random
       point sets", J. Complexity 29 (2013), 283-301.
    """
    if method not in DISCREPANCIES:
        raise QualityError(f"method: unknown discrepancy {method!r}; choose one of "
                           + ", ".join(DISCREPANCIES))
    x = unit_points(points)
    n, d = x.shape
    dev = get_device(device)
    require_fp64(dev)
    pairs = _pair_sum_parts(dev, x, method).ravel() / (float(n) * n)
    a = np.abs(x - 0.5)
    if method == "l2_star":
        const, single, weight = 3.0 ** -d, np.prod(1.0 - x * x, axis=1), 2.0 ** (1 - d)
    elif method == "centered":
        const, single, weight = (13 / 12) ** d, np.prod(1.0 + 0.5 * a - 0.5 * a * a, axis=1), 2.0
    elif method == "wrap_around":
        const, single, weight = -(4 / 3) ** d, np.zeros(0), 0.0
    else:
        const, single, weight = (19 / 12) ** d, np.prod(5 / 3 - 0.25 * a - 0.25 * a * a, axis=1), 2.0
    value = math.fsum(itertools.chain([const], (-weight / n) * single, pairs))
    return math.sqrt(max(value, 0.0)) if method == "l2_star" else value


# ---- star discrepancy -------------------------------------------------------------------
def _anchored_volumes(grids: Sequence[np.ndarray]) -> np.ndarray:
    """The volumes prod_j g_j[i_j] of the boxes anchored at 0, as an array over i."""
    vol = np.ones(())
    for g in grids:
        vol = np.multiply.outer(vol, g)
    return vol


def _star_exact(x: np.ndarray) -> float:
    """max over the critical grid (coordinates and 1 per axis) of the open and closed
    local discrepancies, one slice of the first axis at a time."""
    n, d = x.shape
    grids = [np.unique(np.append(x[:, j], 1.0)) for j in range(d)]
    ranks = np.stack([np.searchsorted(g, x[:, j]) for j, g in enumerate(grids)], axis=1)
    rest_shape = tuple(len(g) for g in grids[1:])
    rest_cells = int(np.prod(rest_shape, dtype=np.int64))
    rest_index = np.ravel_multi_index(tuple(ranks[:, 1:].T), rest_shape)
    vol_rest = _anchored_volumes(grids[1:])
    by_first = np.argsort(ranks[:, 0], kind="stable")
    bounds = np.searchsorted(ranks[by_first, 0], np.arange(len(grids[0]) + 1))
    below = np.zeros(rest_shape, dtype=np.int64)    # points with rank_0 < a, closed in the rest
    best = 0.0
    shift = tuple(slice(0, -1) for _ in rest_shape)
    pad = [(1, 0)] * len(rest_shape)
    for a, y0 in enumerate(grids[0]):
        # open box [0, y): rank_j < g_j on every axis, i.e. `below` shifted by one.
        open_count = np.pad(below, pad)[shift]
        members = rest_index[by_first[bounds[a]:bounds[a + 1]]]
        layer = np.bincount(members, minlength=rest_cells).reshape(rest_shape)
        for ax in range(len(rest_shape)):
            layer = np.cumsum(layer, axis=ax)
        below = below + layer
        vol = y0 * vol_rest
        best = max(best, float(np.max(vol - open_count / n)), float(np.max(below / n - vol)))
    return best


def _star_local_search(x: np.ndarray, n_starts: int, sweeps: int, rng) -> float:
    """The largest local discrepancy found by coordinate ascent over critical boxes."""
    n, d = x.shape
    grids = [np.unique(np.append(x[:, j], 1.0)) for j in range(d)]
    best = 0.0
    for start in range(n_starts):
        for closed in (True, False):
            # closed: maximize A([0, y]) / n - vol; open: vol - A([0, y)) / n.
            y = (x[rng.integers(n)].copy() if start % 2 == 0 else
                 np.array([g[rng.integers(len(g))] for g in grids]))
            current = -1.0
            for _ in range(sweeps):
                improved = False
                for j in range(d):
                    others = np.delete(np.arange(d), j)
                    inside = (np.all(x[:, others] <= y[others], axis=1) if closed else
                              np.all(x[:, others] < y[others], axis=1))
                    vol_others = float(np.prod(y[others]))
                    xs = np.sort(x[inside, j])
                    g = grids[j]
                    count = np.searchsorted(xs, g, side="right" if closed else "left")
                    local = count / n - vol_others * g if closed else vol_others * g - count / n
                    k = int(np.argmax(local))
                    if local[k] > current + 1e-15:
                        current, y[j], improved = float(local[k]), g[k], True
                if not improved:
                    break
            best = max(best, current)
    return best


def star_discrepancy(points, *, max_cells: int = _MAX_STAR_CELLS, n_starts: int = 32,
                     sweeps: int = 20, seed: int = 0) -> tuple[float, str]:
    r"""The star discrepancy :math:`D^*_n = \sup_{y \in [0,1]^d} |A([0, y)) / n - \lambda([0, y))|`.

    Parameters
    ----------
    points : array_like, shape (n, d)
        The point set; every coordinate in [0, 1].
    max_cells : int
        Largest critical grid, prod_j (number of distinct x_ij plus 1), computed exactly.
    n_starts, sweeps, seed : int
        The search beyond that: coordinate ascent from ``n_starts`` random corners (the
        points themselves and random grid points), at most ``sweeps`` rounds each.

    Returns
    -------
    (value, kind) : (float, str)
        ``kind == "exact"``: the star discrepancy itself (up to the rounding of box
        volumes). For d = 1 it is the closed form max_i max(i/n - x_(i), x_(i) - (i-1)/n)
        over the sorted points; for d >= 2 the maximum over the critical grid, where the
        supremum is attained as a limit [2]_: at every grid point y, the open box's
        :math:`\lambda - A/n` and the closed box's :math:`A/n - \lambda`, in
        O(prod_j |grid_j|) time by cumulative counts.

        ``kind == "lower_bound"`` (the grid has more than ``max_cells`` cells): the largest
        local discrepancy of the boxes visited by the search. Every such value is attained
        (as a limit) by some box, so it never exceeds D*; it is often but not always equal
        to it, and nothing bounds the gap.

    References
    ----------
    .. [1] H. Niederreiter, Random Number Generation and Quasi-Monte Carlo Methods,
       SIAM, 1992.
    .. [2] D. P. Dobkin, D. Eppstein and D. P. Mitchell, "Computing the discrepancy with
       applications to supersampling patterns", ACM Trans. Graph. 15 (1996), 354-376.
    .. [3] M. Gnewuch, M. Wahlström and C. Winzen, "A new randomized algorithm to
       approximate the star discrepancy based on threshold accepting", SIAM J. Numer.
       Anal. 50 (2012), 781-807.
    """
    x = unit_points(points)
    n, d = x.shape
    if d == 1:
        s = np.sort(x[:, 0])
        i = np.arange(1, n + 1)
        return float(max(np.max(i / n - s), np.max(s - (i - 1) / n))), "exact"
    cells = math.prod(len(np.unique(x[:, j])) + 1 for j in range(d))
    if cells <= max_cells:
        return _star_exact(x), "exact"
    rng = np.random.default_rng(seed)
    return _star_local_search(x, n_starts, sweeps, rng), "lower_bound"


# ---- digital nets ---------------------------------------------------------------------------
def sobol_generator_matrices(s: int, m: int) -> np.ndarray:
    """Generator matrices of the first ``s`` Sobol dimensions for 2^m points.

    Returns
    -------
    numpy.ndarray, shape (s, m, m), uint8
        C[j, r, k] is digit r of dimension j (r = 0 the most significant, weight 1/2)
        contributed by digit k of the index (k = 0 the least significant): column k is the
        top m bits of the direction number V[j, k] of :func:`mcqcl.catalog.tables.sobol_direction_numbers`.
        The first 2^m points are x_j(a) = sum_r (C_j a)_r 2^(-r-1) over a = 0 .. 2^m - 1
        (in Gray-code order, the same set).
    """
    if not 1 <= m <= tables.SOBOL_BITS:
        raise QualityError(f"m: expected 1..{tables.SOBOL_BITS}, got {m}")
    v = tables.sobol_direction_numbers(s)[:, :m]
    shifts = (tables.SOBOL_BITS - 1 - np.arange(m)).astype(np.uint64)
    return ((v[:, None, :] >> shifts[None, :, None]) & np.uint64(1)).astype(np.uint8)


def _compositions(k: int, s: int):
    """All (d_1, ..., d_s) >= 0 with sum k, in chunks of rows."""
    if s == 1:
        yield np.array([[k]], dtype=np.int64)
        return
    bars = itertools.combinations(range(k + s - 1), s - 1)
    while True:
        chunk = np.array(list(itertools.islice(bars, 1 << 15)), dtype=np.int64).reshape(-1, s - 1)
        if not len(chunk):
            return
        edges = np.concatenate([np.full((len(chunk), 1), -1), chunk,
                                np.full((len(chunk), 1), k + s - 1)], axis=1)
        yield np.diff(edges, axis=1) - 1


def _all_independent(row_masks: np.ndarray, parts: np.ndarray, m: int) -> bool:
    """Whether, for every row of ``parts``, the first parts[b, j] rows of every C_j are
    linearly independent over GF(2) (rows as m-bit masks; an XOR basis by leading bit)."""
    batch, s = parts.shape
    k = int(parts[0].sum())
    ends = np.cumsum(parts, axis=1)
    pos = np.arange(k)
    dim = (ends[:, :, None] <= pos[None, None, :]).sum(axis=1)        # (batch, k)
    row = pos[None, :] - np.take_along_axis(ends - parts, dim, axis=1)
    vectors = row_masks[dim, row]
    basis = np.zeros((batch, m), dtype=np.uint64)
    ok = np.ones(batch, dtype=bool)
    for p in range(k):
        v = vectors[:, p].copy()
        pending = np.ones(batch, dtype=bool)
        for bit in range(m - 1, -1, -1):
            has = pending & (((v >> np.uint64(bit)) & np.uint64(1)) == 1)
            piv = basis[:, bit]
            new = has & (piv == 0)
            basis[new, bit] = v[new]
            pending &= ~new
            red = has & ~new
            v[red] ^= piv[red]
        ok &= ~pending  # a row that reduced to zero: dependent
        if not ok.all():
            return False
    return True


def t_value(generator_matrices: np.ndarray, m: int, *,
            max_checks: int = _MAX_T_VALUE_CHECKS) -> int:
    """The t-value of the base-2 digital net of 2^m points with these generator matrices.

    The smallest t such that for every d_1 + ... + d_s = m - t (d_j >= 0) the first d_j
    rows of every C_j, m - t rows in all, are linearly independent over GF(2): then every
    elementary interval of volume 2^(t-m) holds exactly 2^t points, i.e. the net is a
    (t, m, s)-net.

    Parameters
    ----------
    generator_matrices : array_like, shape (s, rows, cols), entries 0/1
        C[j, r, k]: digit r of coordinate j (r = 0 the most significant) from digit k of
        the index (k = 0 the least significant), as :func:`sobol_generator_matrices`
        returns; the leading m x m block is used, so rows, cols >= m.
    m : int
        log2 of the number of points, 1 <= m <= 64.
    max_checks : int
        Give up (ValueError) rather than test more than this many compositions at one
        level: their number, C(m - t + s - 1, s - 1), grows fast with s.

    Returns
    -------
    int, in 0 .. m.

    References
    ----------
    .. [1] H. Niederreiter, Random Number Generation and Quasi-Monte Carlo Methods,
       SIAM, 1992, Ch. 4 (digital nets and the rank condition).
    """
    c = np.asarray(generator_matrices)
    if c.ndim != 3 or not 1 <= m <= 64 or c.shape[1] < m or c.shape[2] < m:
        raise QualityError(f"generator_matrices: expected shape (s, >= m, >= m) with "
                           f"1 <= m <= 64, got shape {c.shape} and m = {m}")
    if not np.all((c == 0) | (c == 1)):
        raise QualityError("generator_matrices: entries must be 0 or 1")
    s = c.shape[0]
    bits = (np.uint64(1) << np.arange(m, dtype=np.uint64))
    row_masks = np.bitwise_or.reduce(c[:, :m, :m].astype(np.uint64) * bits, axis=2)  # (s, m)
    quality = 0  # largest k such that every composition of k is independent
    for k in range(1, m + 1):
        count = math.comb(k + s - 1, s - 1)
        if count > max_checks:
            raise QualityError(f"t_value: checking {count} compositions of {k} into {s} "
                               f"parts exceeds max_checks = {max_checks}")
        if not all(_all_independent(row_masks, parts, m) for parts in _compositions(k, s)):
            break
        quality = k
    return m - quality


def elementary_interval_test(points, base: int = 2, m: int | None = None) -> dict:
    """The smallest t for which a point set of n = b^m points is a (t, m, s)-net in base b.

    For t = 0, 1, ...: count the points in every elementary interval
    prod_j [a_j b^-k_j, (a_j + 1) b^-k_j) with k_1 + ... + k_s = m - t (all shapes); the set
    is a (t, m, s)-net when every count is b^t. Works for any point set (randomized
    nets, random points); t = m always holds.

    Parameters
    ----------
    points : array_like, shape (n, s)
        Coordinates in [0, 1] (1 counts in the last interval).
    base : int
        The base b >= 2.
    m : int, optional
        log_b n; inferred from n, which must be a power of ``base``.

    Returns
    -------
    dict
        ``t``: the smallest such t; ``m``, ``base``, ``n``, ``s``; ``worst_deviation``: a
        list, entry t' the largest |count - b^t'| over the intervals of volume b^(t'-m),
        for t' = 0 .. t (the last entry is 0).

    References
    ----------
    .. [1] H. Niederreiter, Random Number Generation and Quasi-Monte Carlo Methods,
       SIAM, 1992, Ch. 4 ((t, m, s)-nets).
    """
    x = unit_points(points)
    n, s = x.shape
    if base < 2:
        raise QualityError(f"base: expected an integer >= 2, got {base}")
    if m is None:
        m = round(math.log(n, base))
    if base ** m != n:
        raise QualityError(f"points: an elementary interval test needs n = {base}^m points "
                           f"(every interval of a net holds the same count); got n = {n}")
    digits = [np.minimum(np.floor(x * float(base) ** k).astype(np.int64), base ** k - 1)
              for k in range(m + 1)]                                   # digits[k]: (n, s)
    worst = []
    for t in range(m + 1):
        target = base ** t
        dev = 0
        for shape in _compositions(m - t, s):
            for ks in shape:
                cell = np.zeros(n, dtype=np.int64)
                for j, kj in enumerate(ks):
                    cell = cell * base ** int(kj) + digits[kj][:, j]
                counts = np.bincount(cell, minlength=base ** (m - t))
                dev = max(dev, int(np.max(np.abs(counts - target))))
        worst.append(dev)
        if dev == 0:
            return {"t": t, "m": m, "base": base, "n": n, "s": s, "worst_deviation": worst}
    raise AssertionError("unreachable: t = m always holds")


# ---- Fourier power spectrum ----------------------------------------------------------------
def power_spectrum(points, *, resolution: int = 64) -> np.ndarray:
    r"""Fourier power spectrum of 2-D point sets, averaged over the sets.

    :math:`P(k) = |\sum_i e^{-2\pi i k \cdot x_i}|^2 / n` for integer frequencies
    :math:`k \in [-R/2, R/2)^2`. P(0) = n; for iid uniform points E P(k) = 1 at every
    k != 0, and a blue-noise or low-discrepancy set shows low power near the origin.

    Parameters
    ----------
    points : array_like
        One set (n, 2), a batch (T, n, 2), or a sequence of (n_t, 2) sets; each set is
        normalized by its own n.
    resolution : int
        R, even: the spectrum covers R x R frequencies.

    Returns
    -------
    numpy.ndarray, shape (R, R)
        ``spectrum[k1 + R // 2, k2 + R // 2] = P((k1, k2))``: the zero frequency is at
        the centre ``[R // 2, R // 2]``.

    References
    ----------
    .. [1] A. Lagae and P. Dutré, "A comparison of methods for generating Poisson disk
       distributions", Computer Graphics Forum 27 (2008), 114-129.
    """
    if resolution < 2 or resolution % 2:
        raise QualityError(f"resolution: expected an even integer >= 2, got {resolution}")
    sets = ([points] if isinstance(points, np.ndarray) and points.ndim == 2 else
            list(points))
    if not sets:
        raise QualityError("points: expected at least one point set")
    k = np.arange(-(resolution // 2), resolution // 2)
    total = np.zeros((resolution, resolution))
    for pts in sets:
        x = unit_points(pts)
        if x.shape[1] != 2:
            raise QualityError(f"points: power_spectrum takes 2-D points, got d = {x.shape[1]}")
        e1 = np.exp(-2j * np.pi * np.outer(x[:, 0], k))
        e2 = np.exp(-2j * np.pi * np.outer(x[:, 1], k))
        total += np.abs(e1.T @ e2) ** 2 / len(x)
    return total / len(sets)


def radial_average(spectrum: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean of a centred (R, R) spectrum over rings of integer radius |k| = 0 .. R/2 - 1.

    Frequency k falls in ring round(|k|); rings beyond R/2 - 1 are cut by the square and
    left out.

    Returns
    -------
    (freqs, values) : the ring radii (float) and the mean power on each ring.
    """
    p = np.asarray(spectrum, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] != p.shape[1] or p.shape[0] % 2:
        raise QualityError(f"spectrum: expected an (R, R) array with R even, got {p.shape}")
    half = p.shape[0] // 2
    k = np.arange(-half, half)
    ring = np.rint(np.hypot(k[:, None], k[None, :])).astype(np.int64)
    keep = ring < half
    sums = np.bincount(ring[keep], weights=p[keep], minlength=half)
    counts = np.bincount(ring[keep], minlength=half)
    return np.arange(half, dtype=np.float64), sums / counts


# ---- one table per sampler configuration ----------------------------------------------------
MAX_PAIR_TERMS = 1 << 40
"""The most trials x n^2 x d terms of :func:`quality_table`'s discrepancies."""


def quality_table(sampler: str, n: int, d: int, *, randomize: str = "none", seed: int = 0,
                  trials: int = 1, methods: Sequence[str] = DISCREPANCIES,
                  device=None) -> pd.DataFrame:
    """Discrepancies of ``trials`` randomizations of one point set, plus the t-value.

    Parameters
    ----------
    sampler, n, d, randomize, seed :
        As in :func:`mcqcl.points`; trial t uses the randomization of (seed, t).
    trials : int
        Number of randomizations.
    methods : sequence of str
        Discrepancies of :func:`discrepancy` to compute.
    device :
        As in :func:`mcqcl.points`.

    Returns
    -------
    pandas.DataFrame
        Long format, columns ``sampler, randomize, d, n, trial, metric, value``: one row
        per trial and metric (the :func:`discrepancy` values under their method names),
        and per trial a ``t_value`` row: the t-value of the unscrambled Sobol net of
        n = 2^m points in d dimensions (digital shifts and Owen scrambling keep it), NaN
        for other samplers, for n not a power of two, or when the check would exceed
        :func:`t_value`'s ``max_checks`` (with a warning). For a wide view:
        ``df.pivot_table(index="trial", columns="metric", values="value")``.
    """
    from .api import points as make_points

    for mth in methods:
        if mth not in DISCREPANCIES:
            raise QualityError(f"methods: unknown discrepancy {mth!r}; choose one of "
                               + ", ".join(DISCREPANCIES))
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise QualityError(f"trials: expected an integer >= 1, got {trials!r}")
    for what, v in (("n", n), ("d", d)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise QualityError(f"{what}: expected an integer >= 1, got {v!r}")
    if trials * n * n * d > MAX_PAIR_TERMS:
        raise QualityError(f"n: {trials} trials x n^2 x d = {trials * n * n * d:.3g} pair "
                           f"terms, above the {MAX_PAIR_TERMS:.3g} a quality table computes "
                           f"(~1 min); lower n, d or trials (e.g. n <= "
                           f"{math.isqrt(MAX_PAIR_TERMS // (trials * d))})")
    dev = get_device(device)
    t_net = math.nan
    if sampler == "sobol" and n >= 2 and n & (n - 1) == 0:
        m = n.bit_length() - 1
        try:
            t_net = float(t_value(sobol_generator_matrices(d, m), m))
        except QualityError as exc:
            warnings.warn(f"quality_table: t_value left as NaN: {exc}", stacklevel=2)
    rows = []
    for trial in range(trials):
        x = make_points(sampler, n, d, randomize=randomize, seed=seed, trial=trial, device=dev)
        for mth in methods:
            rows.append((sampler, randomize, d, n, trial, mth, discrepancy(x, mth, device=dev)))
        rows.append((sampler, randomize, d, n, trial, "t_value", t_net))
    return pd.DataFrame(rows, columns=QUALITY_COLUMNS)
