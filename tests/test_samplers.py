"""The sampler catalogue beyond random / jittered / plain Halton and Sobol: Latin
hypercube, correlated multi-jittered, Hammersley, rank-1 lattices, and the randomizations
lms, faure, owen (base b), shift and shift_baker.

Exact things are pinned exactly (formulas with NumPy oracles in exact integer
arithmetic; the per-trial randomization parameters through a Python copy of the
kernel's hash), structure by counting (strata, elementary intervals). The checks every
(sampler, randomize) pair shares (bounds, continuation, trials and seeds, uniformity and
unbiasedness, estimate = mean of the points, lane and slice identity, stream = direct
formula) are in test_conformance.py."""
import math

import numpy as np
import pyopencl as cl
import pytest
from scipy.stats import qmc

import mcqcl
from mcqcl import codegen
from mcqcl.catalog import tables
from mcqcl.errors import McqclError
from mcqcl.catalog.registry import SAMPLERS, cmj_columns

M64 = (1 << 64) - 1


# ---- oracles ---------------------------------------------------------------------------
def _mix64(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
    return z ^ (z >> 31)


def _hash4(seed: int, trial: int, j: int, tag: int) -> int:
    """mcq_hash4 of mcq_common.h: the randomization parameters of (seed, trial, j)."""
    h = _mix64(seed ^ 0x9E3779B97F4A7C15)
    h = _mix64(h ^ ((trial << 32) | tag))
    return _mix64(h ^ ((j * 0xD1B54A32D192ED03) & M64))


def _unit53(v: int) -> float:
    return (v >> 11) * 2.0**-53


def _cp_shift(x: np.ndarray, u: float) -> np.ndarray:
    """mcq_cp_shift: frac(x + u) with one rounding, clamped below one."""
    y = x + u
    y = np.where(y >= 1.0, y - 1.0, y)
    return np.minimum(y, 1.0 - 2.0**-53)


def _bitreverse64(i: np.ndarray) -> np.ndarray:
    i = i.astype(np.uint64)
    out = np.zeros_like(i)
    for b in range(64):
        out |= ((i >> np.uint64(b)) & np.uint64(1)) << np.uint64(63 - b)
    return out


def _lattice_oracle(n, d, start=0, shifts=None, baker=False):
    """frac(phi_2(i) z + Delta) in 64-bit fixed point: (rev(i) z + Delta) mod 2^64."""
    z = tables.lattice_generating_vector(d)
    rev = _bitreverse64(np.arange(start, start + n, dtype=np.uint64))
    with np.errstate(over="ignore"):
        x = rev[:, None] * z[None, :]
        if shifts is not None:
            x = x + np.array(shifts, dtype=np.uint64)[None, :]
    u = (x >> np.uint64(11)).astype(np.float64) * 2.0**-53
    if baker:
        u = np.minimum(2.0 * np.minimum(u, 1.0 - u), 1.0 - 2.0**-53)
    return u


def _faure(b: int) -> list[int]:
    """Faure's permutation sigma_b by its recursive definition (Faure 1992)."""
    if b == 1:
        return [0]
    c = b // 2
    if b % 2 == 0:
        s = _faure(c)
        return [2 * v for v in s] + [2 * v + 1 for v in s]
    s = [v + (v >= c) for v in _faure(2 * c)]
    return s[:c] + [c] + s[c:]


def _halton_digits(i: int, b: int, digit=lambda d: d) -> float:
    """scipy's van der Corput loop (x += r * b2r; b2r /= b), with a digit map."""
    x, b2r = 0.0, 1.0 / b
    while i:
        x += digit(i % b) * b2r
        b2r /= b
        i //= b
    return min(x, 1.0 - 2.0**-53)


def _net_ok(points: np.ndarray, m: int, base: int = 2) -> bool:
    """One point in every elementary interval of volume base^-m of [0,1)^2."""
    n = base**m
    for a in range(m + 1):
        bx, by = base**a, base ** (m - a)
        cells = np.floor(points[:, 0] * bx).astype(np.int64) * by + np.floor(
            points[:, 1] * by).astype(np.int64)
        if np.bincount(cells, minlength=n).max() != 1:
            return False
    return True


def _one_per_row(x: np.ndarray, n: int, grid: bool = False) -> bool:
    """One value in each [k/n, (k+1)/n). grid: deterministic sets, whose values sit on a
    grid that includes the left ends k/n, computed in floating point (a hair below)."""
    k = np.floor(x * n + 1e-7) if grid else np.floor(x * n)
    return np.array_equal(np.sort(k.astype(np.int64)), np.arange(n))


# ---- Latin hypercube and multi-jittered ------------------------------------------------------
@pytest.mark.parametrize("n", [1, 2, 7, 64, 1000, 4099])
@pytest.mark.parametrize("d", [1, 3, 8])
def test_latin_hypercube_one_point_per_row(dev, n, d):
    for trial in range(3):
        pts = mcqcl.points("latin_hypercube", n, d, seed=5, trial=trial, device=dev)
        for j in range(d):
            assert _one_per_row(pts[:, j], n), (n, d, trial, j)
    other = mcqcl.points("latin_hypercube", n, d, seed=5, trial=3, device=dev)
    assert n == 1 or not np.array_equal(pts, other)


@pytest.mark.parametrize("n", [1, 16, 97, 100, 1000, 4096, 6000])
@pytest.mark.parametrize("d", [2, 3, 5])
def test_multi_jittered_cells_and_rooks(dev, n, d):
    m = cmj_columns(n)
    rows = n // m
    assert m * rows == n and m <= rows
    for trial in range(3):
        pts = mcqcl.points("multi_jittered", n, d, seed=8, trial=trial, device=dev)
        for q in range(d // 2):
            x, y = pts[:, 2 * q], pts[:, 2 * q + 1]
            assert _one_per_row(x, n) and _one_per_row(y, n), (n, d, trial, q)
            cells = np.floor(x * m).astype(np.int64) * rows + np.floor(y * rows).astype(np.int64)
            np.testing.assert_array_equal(np.sort(cells), np.arange(n))
        if d % 2:
            assert _one_per_row(pts[:, -1], n)
        # independent patterns on the pairs
        if d >= 4 and n > 16:
            assert not np.array_equal(pts[:, 0], pts[:, 2])


def test_multi_jittered_grid_is_near_square():
    assert cmj_columns(2**18) == 512 and cmj_columns(1000) == 25 and cmj_columns(97) == 1
    assert cmj_columns(2**17) == 256 and cmj_columns(12) == 3


def test_stratified_designs_reject_impossible_n(dev):
    with pytest.raises(McqclError, match="below 2\\^31"):
        SAMPLERS["multi_jittered"].design(2**31, 2)
    with pytest.raises(McqclError, match="below 2\\^32"):
        SAMPLERS["latin_hypercube"].design(2**32, 2)
    with pytest.raises(McqclError, match="start must be 0|from start 0"):
        mcqcl.points("latin_hypercube", 16, 2, start=3, device=dev)


# ---- Hammersley -----------------------------------------------------------------------
@pytest.mark.parametrize("n,d", [(1, 1), (1000, 1), (4096, 2), (1000, 8), (777, 40)])
def test_hammersley_equals_formula(dev, n, d):
    pts = mcqcl.points("hammersley", n, d, device=dev)
    np.testing.assert_array_equal(pts[:, 0], np.arange(n) / n)
    if d > 1:
        np.testing.assert_array_equal(pts[:, 1:], qmc.Halton(d - 1, scramble=False).random(n))


def test_hammersley_shift_equals_formula(dev):
    n, d, seed, trial = 500, 4, 3, 2
    pts = mcqcl.points("hammersley", n, d, randomize="shift", seed=seed, trial=trial,
                       device=dev)
    ref = np.empty((n, d))
    ref[:, 0] = _cp_shift(np.arange(n) / n, _unit53(_hash4(seed, trial, 0, 15)))
    halton = qmc.Halton(d - 1, scramble=False).random(n)
    for j in range(1, d):
        ref[:, j] = _cp_shift(halton[:, j - 1], _unit53(_hash4(seed, trial, j - 1, 5)))
    np.testing.assert_array_equal(pts, ref)


def test_hammersley_faure_equals_formula(dev):
    n, d = 600, 5
    pts = mcqcl.points("hammersley", n, d, randomize="faure", device=dev)
    np.testing.assert_array_equal(pts[:, 0], np.arange(n) / n)
    for j, b in zip(range(1, d), tables.first_primes(d - 1)):
        sigma = _faure(int(b))
        ref = [_halton_digits(i, int(b), sigma.__getitem__) for i in range(n)]
        np.testing.assert_array_equal(pts[:, j], ref, err_msg=f"dimension {j}")


@pytest.mark.parametrize("randomize", ["permute_digits", "owen", "faure", "shift"])
def test_hammersley_randomizations_keep_strata(dev, randomize):
    n, d = 3**6, 4
    for trial in range(3):
        pts = mcqcl.points("hammersley", n, d, randomize=randomize, seed=4, trial=trial,
                           device=dev)
        if randomize == "faure":
            np.testing.assert_array_equal(pts[:, 0], np.arange(n) / n)
        else:
            assert _one_per_row(pts[:, 0], n)
        for j, b in zip(range(1, d), [2, 3, 5]):
            k = int(np.floor(np.log(n) / np.log(b) + 1e-9))
            assert _one_per_row(pts[: b**k, j], b**k, randomize == "faure"), (randomize, j)


# ---- Halton: faure, owen, shift -------------------------------------------------------------
def test_faure_permutations_published_values(dev):
    published = {2: [0, 1], 3: [0, 1, 2], 4: [0, 2, 1, 3], 5: [0, 3, 2, 1, 4],
                 6: [0, 2, 4, 1, 3, 5], 7: [0, 2, 5, 3, 1, 4, 6], 8: [0, 4, 2, 6, 1, 5, 3, 7]}
    for b, sigma in published.items():
        assert _faure(b) == sigma
    prg = dev.program(("test_faure", codegen.kernels_version()),
                      "#define MCQ_W 1\n" + codegen.expand("selftest.cl"),
                      codegen.BUILD_OPTIONS)
    bases = np.arange(2, 260, dtype=np.uint32)
    width = int(bases.max())
    mf = cl.mem_flags
    bb = cl.Buffer(dev.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=bases)
    ob = cl.Buffer(dev.context, mf.WRITE_ONLY, size=len(bases) * width * 4)
    cl.Kernel(prg, "mcq_faure_table")(dev.queue, (width, len(bases)), None, np.uint32(width),
                                      bb, ob)
    out = np.empty((len(bases), width), dtype=np.uint32)
    cl.enqueue_copy(dev.queue, out, ob)
    for row, b in zip(out, bases):
        assert row[:b].tolist() == _faure(int(b)), b


def test_halton_faure_equals_formula(dev):
    # The first b points of the dimension of base b are sigma_b(i) / b: every prime base
    # up to 1223 (d = 200) through the direct formula, and the whole formula below.
    d = 200
    primes = tables.first_primes(d)
    pts = mcqcl.points("halton", int(primes[-1]), d, randomize="faure", device=dev)
    for j, b in enumerate(primes):
        np.testing.assert_array_equal(np.round(pts[:b, j] * b).astype(int), _faure(int(b)))
    n, d = 2000, 6
    pts = mcqcl.points("halton", n, d, randomize="faure", start=3**20, device=dev)
    for j, b in enumerate(tables.first_primes(d)):
        sigma = _faure(int(b))
        ref = [_halton_digits(i, int(b), lambda r: sigma[r]) for i in range(3**20, 3**20 + n)]
        np.testing.assert_array_equal(pts[:, j], ref)


def test_halton_shift_equals_formula(dev):
    n, d, seed, trial = 1000, 5, 9, 4
    pts = mcqcl.points("halton", n, d, randomize="shift", seed=seed, trial=trial, device=dev)
    ref = qmc.Halton(d, scramble=False).random(n)
    for j in range(d):
        ref[:, j] = _cp_shift(ref[:, j], _unit53(_hash4(seed, trial, j, 5)))
    np.testing.assert_array_equal(pts, ref)


@pytest.mark.parametrize("randomize", ["owen", "faure", "shift", "permute_digits"])
def test_halton_randomizations_keep_van_der_corput_strata(dev, randomize):
    bases = [2, 3, 5, 7, 11]
    for trial in range(3):
        pts = mcqcl.points("halton", 5**5, len(bases), randomize=randomize, seed=3,
                           trial=trial, device=dev)
        for j, b in enumerate(bases):
            for k in range(1, int(np.log(len(pts)) / np.log(b) + 1e-9) + 1):
                grid = randomize == "faure"
                assert _one_per_row(pts[: b**k, j], b**k, grid), (randomize, trial, b, k)
                # the next aligned block of b^k points too
                if 2 * b**k <= len(pts):
                    blk = pts[b**k: 2 * b**k, j]
                    assert _one_per_row(blk, b**k, grid), (randomize, trial, b, k)


def test_halton_owen_is_nested_random_and_far_indices_distinct(dev):
    a = mcqcl.points("halton", 512, 6, randomize="owen", seed=1, trial=0, device=dev)
    b = mcqcl.points("halton", 512, 6, randomize="owen", seed=1, trial=1, device=dev)
    assert not np.array_equal(a, b)
    # Beyond 2^32 the digits past K_b are hashed with the index's higher digits, so points
    # b^K apart differ.
    far = mcqcl.points("halton", 64, 4, randomize="owen", seed=1, start=2**40, device=dev)
    far2 = mcqcl.points("halton", 64, 4, randomize="owen", seed=1, start=2**40 + 3**21,
                        device=dev)
    assert len(np.unique(far[:, 1])) == 64 and not np.any(far[:, 1] == far2[:, 1])
    assert far.max() < 1.0 and far.min() >= 0.0


# ---- Sobol LMS -----------------------------------------------------------------------------
def test_sobol_lms_prefixes_are_0_m_2_nets(dev):
    for trial in range(4):
        pts = mcqcl.points("sobol", 1 << 12, 3, randomize="lms", seed=11, trial=trial,
                           device=dev)
        for m in range(13):
            assert _net_ok(pts[: 1 << m, :2], m), (trial, m)
            assert _net_ok(pts[(1 << m): (2 << m), :2], m) or m == 12, (trial, m)


def test_sobol_lms_equals_matrix_formula(dev):
    """y = M x ^ e on 64 digits, M from the columns (mix64(key + l golden) | 2^63) >> l."""
    d, n, seed, trial = 3, 64, 2, 7
    pts = mcqcl.points("sobol", n, d, randomize="lms", seed=seed, trial=trial, device=dev)
    v = tables.sobol_direction_numbers(d)
    for j in range(d):
        key = _hash4(seed, trial, j, 13)
        cols = [((_mix64((key + l * 0x9E3779B97F4A7C15) & M64) | (1 << 63)) >> l)
                for l in range(64)]
        e = _hash4(seed, trial, j, 1)
        for i in range(n):
            g, x = i ^ (i >> 1), 0
            for k in range(64):
                if g >> k & 1:
                    x ^= int(v[j, k])
            y = e
            for l in range(64):
                if x >> (63 - l) & 1:
                    y ^= cols[l]
            assert pts[i, j] == _unit53(y), (j, i)


# ---- lattice -------------------------------------------------------------------------------
@pytest.mark.parametrize("n,d,start", [(4096, 8, 0), (1000, 100, 0), (64, 3600, 0),
                                       (256, 5, 2**33 + 17), (128, 4, 2**62 + 5)])
def test_lattice_equals_formula(dev, n, d, start):
    pts = mcqcl.points("lattice", n, d, start=start, device=dev)
    np.testing.assert_array_equal(pts, _lattice_oracle(n, d, start))


@pytest.mark.parametrize("randomize", ["shift", "shift_baker"])
def test_lattice_shift_equals_formula(dev, randomize):
    n, d, seed, trial = 2048, 6, 21, 3
    pts = mcqcl.points("lattice", n, d, randomize=randomize, seed=seed, trial=trial,
                       device=dev)
    shifts = [_hash4(seed, trial, j, 14) for j in range(d)]
    np.testing.assert_array_equal(
        pts, _lattice_oracle(n, d, shifts=shifts, baker=randomize == "shift_baker"))


def test_lattice_prefixes_are_rank_1_lattices(dev):
    """The first 2^m points are {k z / 2^m mod 1 : k < 2^m} (exact integer arithmetic)."""
    d = 10
    z = tables.lattice_generating_vector(d).astype(object)
    pts = mcqcl.points("lattice", 1 << 14, d, device=dev)
    for m in range(15):
        n = 1 << m
        got = sorted(map(tuple, (pts[:n] * n).astype(np.int64).tolist()))
        ref = sorted(tuple(int(k * zj % n) for zj in z) for k in range(n))
        assert got == ref, m
        # a shift keeps every coordinate of a prefix one per 1/2^m
    sh = mcqcl.points("lattice", 1 << 12, d, randomize="shift", seed=3, device=dev)
    for m in range(13):
        for j in range(d):
            assert _one_per_row(sh[: 1 << m, j], 1 << m)


def test_lattice_vector_provenance():
    z = tables.lattice_generating_vector(tables.LATTICE_MAX_DIM)
    assert z.shape == (3600,) and (z % 2 == 1).all() and z.max() < 2**20
    # the published first components of lattice-32001-1024-1048576.3600
    assert z[:12].tolist() == [1, 182667, 469891, 498753, 110745, 446247, 250185, 118627,
                               245333, 283199, 408519, 391023]
    with pytest.raises(McqclError, match="d <= 3600"):
        SAMPLERS["lattice"].check_d(3601)


def _kronecker_oracle(n, d, start=0, shifts=None):
    """frac(i alpha_j + Delta_j) in exact integer arithmetic, alpha_j = frac(sqrt(p_j))
    from an integer square root (independent of tables.kronecker_alphas' code path)."""
    primes = [p for p in range(2, 200) if all(p % q for q in range(2, int(p**0.5) + 1))][:d]
    alphas = [math.isqrt(p * (1 << 128)) % (1 << 64) for p in primes]
    shifts = shifts or [0] * d
    return np.array([[(((i * a + s) % (1 << 64)) >> 11) * 2.0**-53
                      for a, s in zip(alphas, shifts)] for i in range(start, start + n)])


@pytest.mark.parametrize("n,d,start", [(1000, 8, 0), (64, 40, 0), (300, 3, 2**40 + 7)])
def test_kronecker_equals_formula(dev, n, d, start):
    np.testing.assert_array_equal(mcqcl.points("kronecker", n, d, start=start, device=dev),
                                  _kronecker_oracle(n, d, start))


def test_kronecker_shift_equals_formula(dev):
    n, d, seed, trial = 512, 5, 9, 2
    pts = mcqcl.points("kronecker", n, d, randomize="shift", seed=seed, trial=trial,
                       device=dev)
    shifts = [_hash4(seed, trial, j, 16) for j in range(d)]
    np.testing.assert_array_equal(pts, _kronecker_oracle(n, d, shifts=shifts))


# ---- random32: Philox4x32-10, all four words per call ----------------------------------
def _philox4x32_10(ctr: np.ndarray, key: tuple[int, int]) -> np.ndarray:
    """Philox4x32-10 of counters ctr (n, 4) uint32 under key (k0, k1), in NumPy (Salmon et
    al. 2011; checked below against Random123's known-answer vectors)."""
    c = ctr.astype(np.uint64)
    m32 = np.uint64(0xFFFFFFFF)
    k0, k1 = np.uint64(key[0]), np.uint64(key[1])
    for _ in range(10):
        p0 = c[:, 0] * np.uint64(0xD2511F53)
        p1 = c[:, 2] * np.uint64(0xCD9E8D57)
        c = np.stack([(p1 >> np.uint64(32)) ^ c[:, 1] ^ k0, p1 & m32,
                      (p0 >> np.uint64(32)) ^ c[:, 3] ^ k1, p0 & m32], axis=1)
        k0 = (k0 + np.uint64(0x9E3779B9)) & m32
        k1 = (k1 + np.uint64(0xBB67AE85)) & m32
    return c.astype(np.uint32)


def test_numpy_philox_oracle_has_random123_known_answers():
    from test_primitives import KAT
    for ctr, key, expect in KAT:
        np.testing.assert_array_equal(_philox4x32_10(np.array([ctr], np.uint32), key)[0],
                                      np.array(expect, np.uint32))


@pytest.mark.parametrize("n,d,start,seed,trial", [(300, 7, 0, 0, 0), (64, 12, 2**40 - 5, 9, 3),
                                                  (17, 1, 5, 2**63 + 11, 2**31 + 1)])
def test_random32_equals_philox_formula(dev, n, d, start, seed, trial):
    pts = mcqcl.points("random32", n, d, seed=seed, trial=trial, start=start, device=dev)
    i = np.arange(start, start + n, dtype=np.uint64)
    ref = np.empty((n, d))
    for q in range(-(-d // 4)):
        ctr = np.stack([i & np.uint64(0xFFFFFFFF), i >> np.uint64(32),
                        np.full(n, 2**31 + q, np.uint64), np.full(n, trial, np.uint64)],
                       axis=1).astype(np.uint32)
        w = _philox4x32_10(ctr, (seed & 0xFFFFFFFF, seed >> 32))
        for r in range(4):
            if 4 * q + r < d:
                ref[:, 4 * q + r] = (w[:, r].astype(np.float64) + 0.5) * 2.0**-32
    np.testing.assert_array_equal(pts, ref)
