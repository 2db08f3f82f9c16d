"""Quality measures against their oracles: scipy.stats.qmc.discrepancy and exact rational
arithmetic for the L2-type discrepancies, brute force for the star discrepancy, the net
property of Sobol points for t-values, and the iid expectation for power spectra."""
import itertools
import math
from fractions import Fraction

import numpy as np
import pytest
from scipy.stats import qmc

import mcqcl
from mcqcl import quality

SCIPY_NAMES = {"l2_star": "L2-star", "centered": "CD", "wrap_around": "WD", "mixture": "MD"}
CONSTANT_TERM = {"l2_star": lambda d: 1.0, "centered": lambda d: (13 / 12) ** d,
                 "wrap_around": lambda d: (4 / 3) ** d, "mixture": lambda d: (19 / 12) ** d}


def _point_set(kind, n, d, dev):
    if kind == "random":
        return np.random.default_rng(n * 31 + d).random((n, d))
    return mcqcl.points(kind, n, d, device=dev)


# ---- L2-type discrepancies ------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["random", "sobol", "halton"])
@pytest.mark.parametrize("n", [64, 100, 1024])
@pytest.mark.parametrize("d", [1, 2, 5])
def test_discrepancy_matches_scipy(dev, kind, n, d):
    x = _point_set(kind, n, d, dev)
    for method, name in SCIPY_NAMES.items():
        ours = quality.discrepancy(x, method, device=dev)
        ref = qmc.discrepancy(x, method=name)
        # scipy adds the n^2 pair terms in a plain running sum: where the result is tiny
        # next to its constant term (low-discrepancy sets, d = 1) scipy's own rounding,
        # ~1e-14 of that term, exceeds 1e-10 of the result (test_discrepancy_is_exact pins
        # ours against exact arithmetic instead).
        tol = 1e-10 * abs(ref) + 1e-12 * CONSTANT_TERM[method](d)
        assert abs(ours - ref) <= tol, (method, ours, ref)


def _exact_discrepancy(x, method):
    """The scipy formulas in rational arithmetic (exact for dyadic points)."""
    pts = [[Fraction(v) for v in row] for row in x]
    n, d = len(pts), len(pts[0])
    half = Fraction(1, 2)

    def prod(values):
        out = Fraction(1)
        for v in values:
            out *= v
        return out

    def pair(a, b):
        if method == "l2_star":
            return prod(1 - max(p, q) for p, q in zip(a, b))
        if method == "centered":
            return prod(1 + abs(p - half) / 2 + abs(q - half) / 2 - abs(p - q) / 2
                        for p, q in zip(a, b))
        if method == "wrap_around":
            return prod(Fraction(3, 2) - abs(p - q) + (p - q) ** 2 for p, q in zip(a, b))
        return prod(Fraction(15, 8) - abs(p - half) / 4 - abs(q - half) / 4
                    - 3 * abs(p - q) / 4 + (p - q) ** 2 / 2 for p, q in zip(a, b))

    s2 = sum(pair(a, b) for a in pts for b in pts) / n**2
    if method == "l2_star":
        s1 = sum(prod(1 - p * p for p in a) for a in pts)
        return math.sqrt(Fraction(1, 3**d) - Fraction(2, 2**d) * s1 / n + s2)
    if method == "centered":
        s1 = sum(prod(1 + abs(p - half) / 2 - abs(p - half) ** 2 / 2 for p in a) for a in pts)
        return float(Fraction(13, 12) ** d - 2 * s1 / n + s2)
    if method == "wrap_around":
        return float(s2 - Fraction(4, 3) ** d)
    s1 = sum(prod(Fraction(5, 3) - abs(p - half) / 4 - abs(p - half) ** 2 / 4 for p in a)
             for a in pts)
    return float(Fraction(19, 12) ** d - 2 * s1 / n + s2)


@pytest.mark.parametrize("method", quality.DISCREPANCIES)
def test_discrepancy_is_exact(dev, method):
    x = mcqcl.points("sobol", 64, 3, randomize="owen", seed=3, device=dev)
    x = np.floor(x * 2**20) / 2**20  # dyadic, so the rational oracle is exact
    assert quality.discrepancy(x, method, device=dev) == pytest.approx(
        _exact_discrepancy(x, method), rel=1e-12)


def test_discrepancy_is_deterministic_and_symmetric(dev):
    x = np.random.default_rng(5).random((777, 20))  # the runtime-dimension kernel too
    for method in quality.DISCREPANCIES:
        a = quality.discrepancy(x, method, device=dev)
        assert quality.discrepancy(x, method, device=dev) == a
        assert quality.discrepancy(x[::-1], method, device=dev) == pytest.approx(a, rel=1e-13)
        assert a == pytest.approx(qmc.discrepancy(x, method=SCIPY_NAMES[method]), rel=1e-10)


def test_discrepancy_rejects_bad_input(dev):
    with pytest.raises(ValueError, match="in \\[0, 1\\]"):
        quality.discrepancy(np.array([[0.5, 1.5]]), device=dev)
    with pytest.raises(ValueError, match="in \\[0, 1\\]"):
        quality.discrepancy(np.array([[0.5, np.nan]]), device=dev)
    with pytest.raises(ValueError, match="shape"):
        quality.discrepancy(np.array([0.5, 0.2]), device=dev)
    with pytest.raises(ValueError, match="choose one of"):
        quality.discrepancy(np.array([[0.5]]), "CD", device=dev)
    # the closed cube is allowed, as in scipy
    x = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, 0.5]])
    assert quality.discrepancy(x, "mixture", device=dev) == pytest.approx(
        qmc.discrepancy(x, method="MD"), rel=1e-12)


# ---- star discrepancy ------------------------------------------------------------------------
def _star_brute_force(x):
    n, d = x.shape
    grids = [sorted(set(x[:, j]) | {1.0}) for j in range(d)]
    best = 0.0
    for y in itertools.product(*grids):
        y = np.array(y)
        vol = float(np.prod(y))
        open_count = np.sum(np.all(x < y, axis=1))
        closed_count = np.sum(np.all(x <= y, axis=1))
        best = max(best, vol - open_count / n, closed_count / n - vol)
    return best


@pytest.mark.parametrize("n,d", [(7, 2), (12, 2), (6, 3), (9, 3)])
def test_star_discrepancy_exact_equals_brute_force(n, d):
    rng = np.random.default_rng(n + d)
    for x in (rng.random((n, d)), np.round(rng.random((n, d)) * 4) / 4):  # ties too
        value, kind = quality.star_discrepancy(x)
        assert kind == "exact"
        assert value == pytest.approx(_star_brute_force(x), abs=1e-14)
        # the search beyond the exact range gives a lower bound
        low, kind = quality.star_discrepancy(x, max_cells=1)
        assert kind == "lower_bound" and low <= value + 1e-15


def test_star_discrepancy_known_values():
    for n in (1, 5, 64):
        x = ((2 * np.arange(n) + 1) / (2 * n))[:, None]
        assert quality.star_discrepancy(x) == (pytest.approx(1 / (2 * n), abs=1e-15), "exact")
    # one point at the origin's corner: the box [0, 1) holds no point
    assert quality.star_discrepancy(np.ones((1, 2)))[0] == pytest.approx(1.0)
    # random anchored boxes never beat the exact value
    x = np.random.default_rng(0).random((40, 3))
    value, _ = quality.star_discrepancy(x)
    y = np.random.default_rng(1).random((4000, 3))
    local = np.abs(np.mean(np.all(x[None] < y[:, None], axis=2), axis=1) - np.prod(y, axis=1))
    assert local.max() <= value + 1e-15


def test_star_discrepancy_lower_bound_is_labelled():
    x = np.random.default_rng(2).random((300, 4))
    value, kind = quality.star_discrepancy(x)
    assert kind == "lower_bound" and 0.0 < value < 1.0


# ---- t-values and elementary intervals -------------------------------------------------------
def test_sobol_generator_matrices_generate_the_points(dev):
    m, s = 7, 4
    c = quality.sobol_generator_matrices(s, m)
    digits = (np.arange(1 << m)[:, None] >> np.arange(m)) & 1        # (n, m), k = 0 low
    out = np.einsum("jrk,ik->ijr", c.astype(np.int64), digits) % 2     # (n, s, m)
    x = out @ (0.5 ** np.arange(1, m + 1))
    ours = mcqcl.points("sobol", 1 << m, s, device=dev)
    np.testing.assert_array_equal(np.sort(x, axis=0), np.sort(ours, axis=0))


def test_t_value_of_sobol():
    for m in range(1, 13):
        assert quality.t_value(quality.sobol_generator_matrices(2, m), m) == 0
    t3 = [quality.t_value(quality.sobol_generator_matrices(3, m), m) for m in range(1, 13)]
    # Sobol's bound t <= sum_j (deg p_j - 1) = 0 + 0 + 1 for polynomials x, x + 1, x^2 + x + 1
    assert t3 == [0] + [1] * 11
    t5 = [quality.t_value(quality.sobol_generator_matrices(5, m), m) for m in range(1, 11)]
    assert all(a <= b <= min(m, 5) for a, b, m in zip(t3, t5, range(1, 11)))
    with pytest.raises(ValueError, match="max_checks"):
        quality.t_value(quality.sobol_generator_matrices(40, 12), 12, max_checks=1000)


def test_t_value_of_singular_matrices():
    c = np.zeros((2, 4, 4), dtype=np.uint8)
    c[0] = np.eye(4)
    c[1] = np.eye(4)  # the diagonal x = y: the first rows of C_1 and C_2 coincide
    assert quality.t_value(c, 4) == 3


@pytest.mark.parametrize("s", [3, 5])
def test_elementary_intervals_agree_with_t_value(dev, s):
    pts = mcqcl.points("sobol", 1 << 8, s, device=dev)
    for m in range(1, 9):
        res = quality.elementary_interval_test(pts[: 1 << m])
        assert res["t"] == quality.t_value(quality.sobol_generator_matrices(s, m), m)
        assert res["worst_deviation"][-1] == 0 and all(v > 0 for v in res["worst_deviation"][:-1])


def test_elementary_intervals_of_scrambled_and_random_points(dev):
    for trial in range(3):
        for m in (4, 8, 10):
            pts = mcqcl.points("sobol", 1 << m, 2, randomize="owen", seed=9, trial=trial,
                               device=dev)
            assert quality.elementary_interval_test(pts)["t"] == 0
    res = quality.elementary_interval_test(np.random.default_rng(0).random((1024, 2)))
    assert res["t"] > 0 and res["worst_deviation"][0] > 1
    x = ((np.arange(27) + 0.5) / 27)[:, None]
    assert quality.elementary_interval_test(x, base=3)["t"] == 0
    with pytest.raises(ValueError, match="n = 2\\^m"):
        quality.elementary_interval_test(np.random.default_rng(0).random((100, 2)))


# ---- power spectra ---------------------------------------------------------------------------
def test_power_spectrum_of_random_points():
    n, trials, r = 256, 96, 32
    sets = np.random.default_rng(4).random((trials, n, 2))
    p = quality.power_spectrum(sets, resolution=r)
    assert p.shape == (r, r)
    assert p[r // 2, r // 2] == pytest.approx(n, rel=1e-12)
    off = np.delete(p.ravel(), (r // 2) * r + r // 2)
    assert off.mean() == pytest.approx(1.0, rel=0.03)
    freqs, values = quality.radial_average(p)
    assert freqs[0] == 0 and values[0] == pytest.approx(n)
    np.testing.assert_allclose(values[2:], 1.0, rtol=0.15)
    assert values[2:].mean() == pytest.approx(1.0, rel=0.03)
    # one set (n, 2) equals a batch of one
    np.testing.assert_allclose(quality.power_spectrum(sets[0], resolution=8),
                               quality.power_spectrum(sets[:1], resolution=8))


def test_power_spectrum_of_scrambled_sobol_is_low_near_the_origin(dev):
    sets = [mcqcl.points("sobol", 256, 2, randomize="owen", trial=t, device=dev)
            for t in range(8)]
    _, values = quality.radial_average(quality.power_spectrum(sets, resolution=16))
    assert values[1:4].max() < 0.5


# ---- the table -------------------------------------------------------------------------------
def test_quality_table(dev):
    df = quality.quality_table("sobol", 256, 3, randomize="owen", trials=2, device=dev)
    assert list(df.columns) == quality.QUALITY_COLUMNS
    assert len(df) == 2 * (len(quality.DISCREPANCIES) + 1)
    wide = df.pivot_table(index="trial", columns="metric", values="value")
    assert (wide["t_value"] == 1).all()
    x = mcqcl.points("sobol", 256, 3, randomize="owen", trial=1, device=dev)
    assert wide.loc[1, "mixture"] == quality.discrepancy(x, "mixture", device=dev)
    halton = quality.quality_table("halton", 100, 2, methods=("centered",), device=dev)
    assert halton["metric"].tolist() == ["centered", "t_value"]
    assert np.isnan(halton["value"].iloc[1])
    with pytest.raises(ValueError, match="choose one of"):
        quality.quality_table("sobol", 8, 2, methods=("star",), device=dev)
