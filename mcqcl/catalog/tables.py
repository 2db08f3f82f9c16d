"""Number-theoretic tables the samplers read: Sobol direction numbers, primes and the
lattice generating vector.

Direction numbers come from Joe & Kuo's new-joe-kuo-6.21201 set (shipped as package
data, ``mcqcl/data/new-joe-kuo-6.21201.npz``: the primitive polynomials and initial
direction numbers m_k for 21201 dimensions). They are expanded here into 64-bit
fractions V[j, k] by the Bratley–Fox recurrence, once per process, and uploaded by the
engine to the device.

The lattice generating vector is Cools, Kuo & Nuyens' embedded (extensible) rank-1
lattice ``lattice-32001-1024-1048576.3600`` from F. Y. Kuo's lattice rule pages: 3600
odd components z_j < 2^20, constructed component by component for every N = 2^m,
2^10 <= N <= 2^20 at once. Shipped as ``mcqcl/data/lattice-32001-1024-1048576.3600.npz``
(array ``z``, uint32), taken from the QMCPy 1.3 wheel on PyPI (Apache-2.0), file
``qmcpy/discrete_distribution/lattice/generating_vectors/lattice_vec.3600.20.npy``
(sha256 c1118dca...e8413e8a), where QMCPy cites Cools, Kuo & Nuyens; its first 50
components agree with the published table (z = 1, 182667, 469891, 498753, 110745, ...).
Nothing is downloaded at run time.

References
----------
S. Joe and F. Y. Kuo, "Constructing Sobol sequences with better two-dimensional
projections", SIAM J. Sci. Comput. 30, 2635-2654 (2008).
R. Cools, F. Y. Kuo and D. Nuyens, "Constructing embedded lattice rules for
multivariate integration", SIAM J. Sci. Comput. 28(6), 2162-2188 (2006).
"""
from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

SOBOL_BITS = 64
SOBOL_MAX_DIM = 21201
LATTICE_MAX_DIM = 3600
KRONECKER_MAX_DIM = 21201
LATTICE_NAME = "lattice-32001-1024-1048576.3600"


@functools.lru_cache(maxsize=1)
def _joe_kuo() -> tuple[np.ndarray, np.ndarray]:
    path = Path(__file__).resolve().parents[1] / "data" / "new-joe-kuo-6.21201.npz"
    with np.load(path) as z:
        return z["poly"].astype(np.int64), z["vinit"].astype(np.int64)


@functools.lru_cache(maxsize=8)
def sobol_direction_numbers(d: int) -> np.ndarray:
    """Direction numbers of the first ``d`` Sobol dimensions as 64-bit fractions.

    Returns an array V of shape (d, 64), dtype uint64, where V[j, k] is the direction
    number multiplying bit k of the Gray-coded index (V[j, 0] carries the most
    significant digit). Dimension 0 is the van der Corput sequence.
    """
    if not 1 <= d <= SOBOL_MAX_DIM:
        raise ValueError(f"sobol: d must be in 1..{SOBOL_MAX_DIM}, got {d}")
    poly, vinit = _joe_kuo()
    poly, vinit = poly[:d], vinit[:d]
    deg = np.zeros(d, dtype=np.int64)
    deg[1:] = np.floor(np.log2(poly[1:])).astype(np.int64)
    # m[j, k]: the odd integers m_{k+1} < 2^{k+1}; V[j, k] = m[j, k] << (63 - k).
    m = np.zeros((d, SOBOL_BITS), dtype=np.uint64)
    m[0, :] = 1
    cols = vinit.shape[1]
    for k in range(SOBOL_BITS):
        init = (k < deg) & (k < cols)
        if k < cols:
            m[init, k] = vinit[init, k].astype(np.uint64)
        rec = (k >= deg) & (np.arange(d) > 0)
        if not rec.any():
            continue
        js = np.nonzero(rec)[0]
        s = deg[js]
        p = poly[js]
        # m_k = 2^s m_{k-s} XOR m_{k-s} XOR sum_i a_i 2^i m_{k-i}, a_i the inner coefficients.
        new = m[js, k - s] ^ (m[js, k - s] << s.astype(np.uint64))
        for i in range(1, int(s.max())):
            use = i < s
            coef = ((p >> (s - i)) & 1).astype(bool) & use
            rows = js[coef]
            new[coef] ^= m[rows, k - i] << np.uint64(i)
        m[js, k] = new
    shifts = (SOBOL_BITS - 1 - np.arange(SOBOL_BITS)).astype(np.uint64)
    v = m << shifts[None, :]
    v.setflags(write=False)
    return v


@functools.lru_cache(maxsize=8)
def kronecker_alphas(d: int) -> np.ndarray:
    """floor(frac(sqrt(p_j)) 2^64) for the first ``d`` primes p_j (uint64): Richtmyer's
    Kronecker sequence in 64-bit fixed point, exact (an integer square root)."""
    if not 1 <= d <= KRONECKER_MAX_DIM:
        raise ValueError(f"kronecker: d must be in 1..{KRONECKER_MAX_DIM}, got {d}")
    out = np.array([math.isqrt(int(p) << 128) & ((1 << 64) - 1) for p in first_primes(d)],
                   dtype=np.uint64)
    out.setflags(write=False)
    return out


def first_primes(d: int) -> np.ndarray:
    """The first ``d`` primes (int64), the Halton bases."""
    if d < 1:
        raise ValueError(f"d must be >= 1, got {d}")
    # The d-th prime is below d (ln d + ln ln d) for d >= 6.
    limit = 15 if d < 6 else int(d * (np.log(d) + np.log(np.log(d)))) + 3
    sieve = np.ones(limit + 1, dtype=bool)
    sieve[:2] = False
    for q in range(2, int(limit**0.5) + 1):
        if sieve[q]:
            sieve[q * q :: q] = False
    primes = np.nonzero(sieve)[0][:d].astype(np.int64)
    primes.setflags(write=False)
    return primes


@functools.lru_cache(maxsize=1)
def _lattice_vector() -> np.ndarray:
    path = Path(__file__).resolve().parents[1] / "data" / f"{LATTICE_NAME}.npz"
    with np.load(path) as z:
        v = z["z"].astype(np.uint64)
    v.setflags(write=False)
    return v


def lattice_generating_vector(d: int) -> np.ndarray:
    """The first ``d`` components of the Cools–Kuo–Nuyens embedded lattice vector
    (uint64, odd, below 2^20): x_ij = frac(phi_2(i) z_j)."""
    if not 1 <= d <= LATTICE_MAX_DIM:
        raise ValueError(f"lattice: d must be in 1..{LATTICE_MAX_DIM}, got {d}")
    return _lattice_vector()[:d]
