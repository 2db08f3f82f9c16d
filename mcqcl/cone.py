"""The cone-of-functions stopping criteria: a lattice's Fourier and a digital net's
Walsh coefficients, from the integrand's values.

Jiménez Rugama & Hickernell (2016) bound the error of a rank-1 lattice rule, and
Hickernell & Jiménez Rugama (2016) that of a digital net, for integrands whose Fourier
(Walsh) coefficients decay in a way the sampled coefficients reveal: a cone of functions.
On that cone the error at n = 2^m is at most ``fudge 2^-m`` times the sum of the
magnitudes of the discrete coefficients in the block [2^(m-r-1), 2^(m-r)) of the
ordering map (r = 4), a deterministic guarantee. The discrete coefficients come from
the function values at the n points (FFT in the lattice's natural order, fast Walsh
transform in the net's), so the criteria need the values, not only their sums:
:class:`ValueStream` gets them from the engine's value pass
(:func:`mcqcl.engine.run_values`) stage by stage, each stage only its new indices.

:func:`run_cone` is the stopping rule (GAIL's cubLattice_g / cubSobol_g, QMCPy 2.4's
CubQMCLatticeG / CubQMCNetG, written afresh here); :mod:`mcqcl.integrate` calls it.
Memory grows as N: see :data:`BYTES_PER_SAMPLE`.
"""
from __future__ import annotations

import numpy as np

from . import engine
from .catalog.registry import Integrand

R_LAG = 4
"""r: the bound reads the coefficients in the map's block [2^(m-r-1), 2^(m-r))."""
DEFAULT_FUDGE = 5.0
"""fudge(m) = DEFAULT_FUDGE 2^-m (GAIL's and QMCPy's default)."""
MIN_N_INIT = 1 << 8
N_LIMIT = 1 << 25
"""The largest n_max the cone criteria accept: they keep every value (see
:data:`BYTES_PER_SAMPLE`)."""
BYTES_PER_SAMPLE = 48
"""Host memory per sample at the last stage, at most: the values (8 bytes), the map
(8), the coefficients' magnitudes (8) and the transform's work arrays (up to 24:
the real FFT's complex output, the reordered copy). 2^25 samples: about 1.5 GiB."""


def gray_to_natural(y: np.ndarray) -> np.ndarray:
    """Values in a Sobol stream's Gray-code order (position p is net point p ^ (p >> 1))
    reordered to the net's natural order."""
    n = len(y)
    p = np.arange(n, dtype=np.int64)
    out = np.empty_like(y)
    out[p ^ (p >> 1)] = y
    return out


def bit_reversed_to_natural(y: np.ndarray) -> np.ndarray:
    """Values in a lattice's radical-inverse order (position i is the point j z / n with
    j the m-bit reversal of i) reordered to j = 0, 1, ..., n - 1."""
    n = len(y)
    m = n.bit_length() - 1
    if m == 0:
        return y.copy()
    return np.ascontiguousarray(y.reshape([2] * m).transpose(tuple(range(m - 1, -1, -1)))
                                ).reshape(n)


def walsh_coefficients(y: np.ndarray) -> np.ndarray:
    """(1/n) sum_i y_i (-1)^popcount(i & k), k = 0 .. n - 1 (y in natural order, n a
    power of two): the fast Walsh-Hadamard transform, in place on a copy."""
    a = np.array(y, dtype=np.float64, copy=True)
    n = len(a)
    h = 1
    while h < n:
        v = a.reshape(-1, 2, h)
        lo = v[:, 0, :].copy()
        v[:, 0, :] += v[:, 1, :]
        np.subtract(lo, v[:, 1, :], out=v[:, 1, :])
        h *= 2
    a /= n
    return a


def fourier_magnitudes(y: np.ndarray) -> np.ndarray:
    """|(1/n) sum_j y_j exp(-2 pi i j k / n)|, k = 0 .. n - 1 (y in natural lattice
    order, real): from the real FFT, the upper half by conjugate symmetry."""
    n = len(y)
    r = np.abs(np.fft.rfft(y)) / n
    if n < 2:
        return r
    return np.concatenate([r, r[1:n // 2][::-1]])


def update_map(kmap: np.ndarray, mag: np.ndarray, l_from: int, l_to: int) -> None:
    """GAIL's ordering of the wavenumbers, in place: for l = l_from down to l_to + 1,
    wherever the coefficient at map position nl + k (nl = 2^l, 1 <= k < nl) is larger
    than the one at k, the two swap, and so do the positions k + j 2^(l+1) and
    nl + k + j 2^(l+1) for every j (the same exchange in every period)."""
    n = len(kmap)
    for l in range(l_from, l_to, -1):
        nl = 1 << l
        old = mag[kmap[1:nl]]
        new = mag[kmap[nl + 1:2 * nl]]
        flip = np.flatnonzero(new > old) + 1
        if flip.size:
            starts = np.arange(0, n - 1, 2 * nl)
            a = (flip[None, :] + starts[:, None]).ravel()
            b = a + nl
            kmap[a], kmap[b] = kmap[b], kmap[a]


class ValueStream:
    """The values of one trial of (sampler, randomize, f) over [0, n), extended by
    doubling: each :meth:`extend` evaluates only the new indices (the engine's value
    pass at a start offset). ``samples`` counts the values evaluated."""

    def __init__(self, dev, sampler: str, randomize: str, f: Integrand, D: int, seed: int,
                 trial: int, **geometry):
        self.dev, self.sampler, self.randomize, self.f, self.D = dev, sampler, randomize, f, D
        self.seed, self.trial, self.geometry = seed, trial, geometry
        self.values = np.empty(0)
        self.samples = 0

    def extend(self, n: int) -> np.ndarray:
        """The values over [0, n), in stream order."""
        have = len(self.values)
        if n > have:
            new = engine.run_values(self.dev, self.sampler, self.randomize, self.f, self.D,
                                    have, n - have, 1, self.seed, trial_first=self.trial,
                                    **self.geometry)[0]
            self.samples += n - have
            self.values = np.concatenate([self.values, new])
        return self.values[:n]


def magnitudes(kind: str, values: np.ndarray) -> np.ndarray:
    """The discrete coefficients' magnitudes of stream-ordered values: ``fourier``
    (a lattice in radical-inverse order) or ``walsh`` (a Sobol stream in Gray-code
    order)."""
    if kind == "fourier":
        return fourier_magnitudes(bit_reversed_to_natural(values))
    return np.abs(walsh_coefficients(gray_to_natural(values)))


def run_cone(kind: str, extend, tol_of, n_init: int, n_max: int, fudge: float,
             on_values=None):
    """The stopping rule. ``extend(n)``: the stream-ordered values over [0, n);
    ``tol_of(x)``: the tolerance at x (max(abs_tol, rel_tol |x|)). n = n_init, 2 n_init,
    ...: the estimate is the mean of the n values, the bound ``fudge 2^-m`` x the sum
    of the magnitudes at map positions [2^(m-r-1), 2^(m-r)); stop when the interval
    [lo, hi] satisfies hi - lo <= tol(lo) + tol(hi) (the estimate then
    (lo + hi + tol(lo) - tol(hi)) / 2), or when doubling would pass n_max.
    ``on_values(values)`` checks each stage's values (non-finite ones).
    Returns (estimate, bound, n, stopped_by, [(n, estimate, bound), ...])."""
    n = n_init
    kmap = None
    history = []
    while True:
        y = extend(n)
        if on_values is not None:
            on_values(y, n)
        m = n.bit_length() - 1
        mag = magnitudes(kind, y)
        if kmap is None:
            kmap = np.arange(n, dtype=np.int64)
            update_map(kmap, mag, m - 1, 0)
        else:
            kmap = np.concatenate([kmap, kmap + n // 2])
            update_map(kmap, mag, m - 1, m - R_LAG - 1)
        lo_k = 1 << (m - R_LAG - 1)
        bound = fudge * 2.0 ** -m * float(mag[kmap[lo_k:2 * lo_k]].sum())
        mean = float(np.mean(y))
        lo, hi = mean - bound, mean + bound
        tl, th = tol_of(lo), tol_of(hi)
        est = 0.5 * (lo + hi + tl - th)
        history.append((n, est, bound))
        if hi - lo <= tl + th:
            return est, bound, n, "tolerance", history
        if 2 * n > n_max:
            return est, bound, n, "n_max", history
        n *= 2
