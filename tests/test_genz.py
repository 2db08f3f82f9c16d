"""Tests for mcqcl.catalog.genz: exact integrals, reference evaluation, validation.

The oracles are independent of the formulas under test: adaptive quadrature
(scipy.integrate.quad) on hand-written integrands in d = 1, tensor-product
composite Gauss-Legendre rules (split at the offsets u where the integrand
has a kink or jump) in d = 2, 3, and randomized QMC (scrambled Sobol) in
d = 8.  No OpenCL is needed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.stats import qmc

from mcqcl.catalog import genz
from mcqcl.catalog.genz import FAMILIES, PARAMS, broadcast_params, evaluate, exact


# ---------------------------------------------------------------------------
# independent 1-D integrands (written out by hand, not via genz.evaluate)
# ---------------------------------------------------------------------------

def _f1d(name, a, u):
    if name == "genz_oscillatory":
        return lambda x: math.cos(2 * math.pi * u + a * x)
    if name == "genz_product_peak":
        return lambda x: 1.0 / (a**-2 + (x - u) ** 2)
    if name == "genz_corner_peak":
        return lambda x: (1.0 + a * x) ** -2
    if name == "genz_gaussian":
        return lambda x: math.exp(-(a**2) * (x - u) ** 2)
    if name == "genz_continuous":
        return lambda x: math.exp(-a * abs(x - u))
    if name == "genz_discontinuous":
        return lambda x: 0.0 if x > u else math.exp(a * x)
    raise AssertionError(name)


PARAMS_1D = [(5.0, 0.5), (0.7, 0.2), (12.0, 0.85), (0.0, 0.3), (3.0, 0.0), (2.5, 1.0)]


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("a,u", PARAMS_1D)
def test_exact_vs_quad_1d(name, a, u):
    if name == "genz_product_peak" and a == 0.0:
        pytest.skip("product peak needs a > 0")
    f = _f1d(name, a, u)
    pts = [u] if 0.0 < u < 1.0 else None
    ref, err = integrate.quad(f, 0.0, 1.0, points=pts, epsabs=1e-15, epsrel=1e-12, limit=200)
    aa, uu = broadcast_params(name, 1, a, u)
    got = exact(name, aa, uu)
    assert got == pytest.approx(ref, rel=1e-12, abs=1e-15)


# ---------------------------------------------------------------------------
# tensor Gauss-Legendre in d = 2, 3
# ---------------------------------------------------------------------------

def _composite_gl(breaks, n):
    """Composite n-point Gauss-Legendre nodes/weights on [0, 1] split at breaks."""
    t, w = np.polynomial.legendre.leggauss(n)
    edges = sorted({0.0, 1.0, *[b for b in breaks if 0.0 < b < 1.0]})
    xs, ws = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        xs.append(0.5 * (hi - lo) * t + 0.5 * (hi + lo))
        ws.append(0.5 * (hi - lo) * w)
    return np.concatenate(xs), np.concatenate(ws)


def _tensor_rule(u, n):
    rules = [_composite_gl([uj], n) for uj in u]
    grids = np.meshgrid(*[r[0] for r in rules], indexing="ij")
    wgrids = np.meshgrid(*[r[1] for r in rules], indexing="ij")
    x = np.stack([g.ravel() for g in grids], axis=1)
    w = np.prod(np.stack([g.ravel() for g in wgrids], axis=1), axis=1)
    return x, w


CASES_ND = [
    # (d, a, u)
    (2, 5.0, 0.5),
    (2, [3.0, 7.5], [0.2, 0.7]),
    (3, 4.0, 0.35),
    (3, [1.2, 6.0, 2.5], [0.8, 0.1, 0.55]),
    (3, [0.0, 2.0, 3.0], [0.4, 0.6, 0.5]),
]


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("d,a,u", CASES_ND)
def test_exact_vs_tensor_gauss_legendre(name, d, a, u):
    if name == "genz_product_peak" and np.any(np.asarray(a) == 0.0):
        pytest.skip("product peak needs a > 0")
    aa, uu = broadcast_params(name, d, a, u)
    n = 60 if d == 2 else 36
    x, w = _tensor_rule(uu, n)
    ref = float(w @ evaluate(name, x, aa, uu))
    got = exact(name, aa, uu)
    assert got == pytest.approx(ref, rel=1e-12, abs=1e-15)


def test_exact_vs_nquad_2d_independent_integrands():
    """A second, fully independent 2-D oracle (nquad on hand-written f)."""
    a = [2.0, 4.0]
    u = [0.3, 0.6]
    opts = [{"points": [u[0]], "epsabs": 0.0, "epsrel": 1e-12},
            {"points": [u[1]], "epsabs": 0.0, "epsrel": 1e-12}]
    funcs = {
        "genz_continuous": lambda x, y: math.exp(-a[0] * abs(x - u[0]) - a[1] * abs(y - u[1])),
        "genz_discontinuous": lambda x, y: 0.0 if (x > u[0] or y > u[1]) else math.exp(a[0] * x + a[1] * y),
        "genz_corner_peak": lambda x, y: (1.0 + a[0] * x + a[1] * y) ** -3,
    }
    for name, f in funcs.items():
        ref, _ = integrate.nquad(f, [[0, 1], [0, 1]], opts=opts)
        aa, uu = broadcast_params(name, 2, a, u)
        assert exact(name, aa, uu) == pytest.approx(ref, rel=1e-10), name


# ---------------------------------------------------------------------------
# randomized QMC in d = 8
# ---------------------------------------------------------------------------

D8 = 8
SEEDS = range(8)


@pytest.fixture(scope="module")
def sobol_replicates():
    return [qmc.Sobol(d=D8, scramble=True, seed=s).random_base2(m=16) for s in SEEDS]


QMC_PARAMS = {
    "genz_oscillatory": (np.linspace(0.2, 0.9, D8), 0.3),
    "genz_product_peak": (np.linspace(0.5, 1.5, D8), np.linspace(0.2, 0.8, D8)),
    "genz_corner_peak": (np.linspace(0.1, 0.6, D8), 0.5),
    "genz_gaussian": (np.linspace(0.3, 1.2, D8), np.linspace(0.7, 0.3, D8)),
    "genz_continuous": (np.linspace(0.5, 2.0, D8), np.linspace(0.1, 0.9, D8)),
    "genz_discontinuous": (np.linspace(0.1, 0.5, D8), [0.6, 0.4] + [0.5] * (D8 - 2)),
}


@pytest.mark.parametrize("name", FAMILIES)
def test_exact_vs_scrambled_sobol_d8(name, sobol_replicates):
    aa, uu = broadcast_params(name, D8, *QMC_PARAMS[name])
    est = np.array([evaluate(name, x, aa, uu).mean() for x in sobol_replicates])
    mean = est.mean()
    se = est.std(ddof=1) / math.sqrt(len(est))
    ref = exact(name, aa, uu)
    assert abs(mean - ref) <= 5.0 * se + 1e-14 * abs(ref), (mean, ref, se)
    # and the QMC estimate is genuinely informative
    assert se < 1e-3 * max(abs(ref), 1e-300) or se < 1e-6


# ---------------------------------------------------------------------------
# corner peak: exact rational path vs 1-D quadrature path
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("d", range(6, 13))
def test_corner_peak_fraction_vs_quad(d):
    rng = np.random.default_rng(100 + d)
    for a in (np.full(d, 5.0), rng.uniform(0.1, 10.0, d), rng.uniform(20.0, 300.0, d),
              rng.uniform(1e-3, 0.2, d)):
        fr = genz._corner_peak_fraction(a)
        qd = genz._corner_peak_quad(a)
        assert qd == pytest.approx(fr, rel=1e-12)


def test_corner_peak_known_values():
    # d = 1: int (1 + a x)^-2 dx = 1 / (1 + a)
    for a in (1e-8, 0.5, 5.0, 1e6):
        aa, uu = broadcast_params("genz_corner_peak", 1, a, None)
        assert exact("genz_corner_peak", aa, uu) == pytest.approx(1 / (1 + a), rel=1e-14)
    # d = 2: int int (1 + a x + b y)^-3 = (2 + a + b) / (2 (1 + a)(1 + b)(1 + a + b))
    a, b = 3.0, 0.25
    ref = (2 + a + b) / (2 * (1 + a) * (1 + b) * (1 + a + b))
    assert exact("genz_corner_peak", np.array([a, b]), 0.5) == pytest.approx(ref, rel=1e-14)
    # a = 0 everywhere -> integral 1 (quad path), small and large d
    for d in (3, 20, 60):
        assert exact("genz_corner_peak", np.zeros(d), 0.5) == pytest.approx(1.0, rel=1e-13)
    # mixed zero / positive a (quad path) vs reduced rational formula: with
    # a_3 = 0 the x_3 integral is trivial but the exponent stays d + 1 = 4.
    ref2, _ = integrate.dblquad(lambda y, x: (1 + a * x + b * y) ** -4, 0, 1, 0, 1,
                                epsabs=0, epsrel=1e-13)
    assert exact("genz_corner_peak", np.array([a, b, 0.0]), 0.5) == pytest.approx(ref2, rel=1e-11)


def test_corner_peak_large_d_quad_path():
    d = 20
    a = np.full(d, 0.05)
    aa, uu = broadcast_params("genz_corner_peak", d, a, None)
    xs = [qmc.Sobol(d=d, scramble=True, seed=s).random_base2(m=14) for s in range(6)]
    est = np.array([evaluate("genz_corner_peak", x, aa, uu).mean() for x in xs])
    se = est.std(ddof=1) / math.sqrt(len(est))
    assert abs(est.mean() - exact("genz_corner_peak", aa, uu)) <= 5 * se


# ---------------------------------------------------------------------------
# closed forms in numerically delicate regimes
# ---------------------------------------------------------------------------

def test_small_a_limits_are_smooth():
    u = np.array([0.3, 0.7, 0.5])
    for name in ("genz_oscillatory", "genz_gaussian", "genz_continuous",
                 "genz_discontinuous", "genz_corner_peak"):
        at0 = exact(name, np.array([0.0, 0.0, 0.0]), u)
        near = exact(name, np.array([1e-12, 1e-12, 1e-12]), u)
        assert near == pytest.approx(at0, rel=1e-10), name
    assert exact("genz_gaussian", np.zeros(4), 0.5) == 1.0
    assert exact("genz_continuous", np.zeros(4), 0.5) == 1.0
    assert exact("genz_discontinuous", np.zeros(3), np.array([0.25, 0.5, 0.9])) == pytest.approx(0.125)
    assert exact("genz_oscillatory", np.zeros(2), np.array([0.125, 0.9])) == pytest.approx(math.cos(math.pi / 4))


def test_oscillatory_matches_complex_formula():
    rng = np.random.default_rng(5)
    for d in (1, 4, 9):
        a = rng.uniform(0.1, 8.0, d)
        u = rng.uniform(0, 1, d)
        z = np.exp(2j * np.pi * u[0]) * np.prod((np.exp(1j * a) - 1) / (1j * a))
        assert exact("genz_oscillatory", a, u) == pytest.approx(z.real, rel=1e-12, abs=1e-15)


def test_discontinuous_d1_uses_only_first_cut():
    a, u = np.array([2.0]), np.array([0.4])
    assert exact("genz_discontinuous", a, u) == pytest.approx(math.expm1(0.8) / 2.0, rel=1e-15)
    x = np.array([[0.3], [0.5]])
    np.testing.assert_array_equal(evaluate("genz_discontinuous", x, a, u), [math.exp(0.6), 0.0])


# ---------------------------------------------------------------------------
# evaluate(): pointwise against hand-written formulas
# ---------------------------------------------------------------------------

def test_evaluate_pointwise():
    rng = np.random.default_rng(7)
    d = 4
    x = rng.uniform(size=(50, d))
    a = rng.uniform(0.5, 4.0, d)
    u = rng.uniform(0.2, 0.8, d)
    for name in FAMILIES:
        got = evaluate(name, x, a, u)
        assert got.shape == (50,) and got.dtype == np.float64
        for i in range(x.shape[0]):
            xi = x[i]
            if name == "genz_oscillatory":
                ref = math.cos(2 * math.pi * u[0] + sum(a[j] * xi[j] for j in range(d)))
            elif name == "genz_product_peak":
                ref = math.prod(1 / (a[j] ** -2 + (xi[j] - u[j]) ** 2) for j in range(d))
            elif name == "genz_corner_peak":
                ref = (1 + sum(a[j] * xi[j] for j in range(d))) ** -(d + 1)
            elif name == "genz_gaussian":
                ref = math.exp(-sum(a[j] ** 2 * (xi[j] - u[j]) ** 2 for j in range(d)))
            elif name == "genz_continuous":
                ref = math.exp(-sum(a[j] * abs(xi[j] - u[j]) for j in range(d)))
            else:
                ref = 0.0 if (xi[0] > u[0] or xi[1] > u[1]) else math.exp(sum(a * xi))
            assert got[i] == pytest.approx(ref, rel=1e-13, abs=0.0), name


def test_evaluate_shape_errors():
    a, u = broadcast_params("genz_gaussian", 3, 1.0, 0.5)
    with pytest.raises(ValueError, match=r"shape \(n, d\)"):
        evaluate("genz_gaussian", np.zeros(3), a, u)
    with pytest.raises(ValueError, match="must have shape"):
        evaluate("genz_gaussian", np.zeros((5, 2)), a, u)
    with pytest.raises(ValueError, match="unknown Genz family"):
        evaluate("genz_nope", np.zeros((5, 3)), a, u)


# ---------------------------------------------------------------------------
# broadcast_params
# ---------------------------------------------------------------------------

def test_broadcast_defaults_and_shapes():
    a, u = broadcast_params("genz_gaussian", 4, None, None)
    assert a.dtype == np.float64 and u.dtype == np.float64
    np.testing.assert_array_equal(a, np.full(4, 5.0))
    np.testing.assert_array_equal(u, np.full(4, 0.5))
    lst = [1, 2, 3]
    a, u = broadcast_params("genz_continuous", 3, lst, 0.25)
    np.testing.assert_array_equal(a, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(u, [0.25] * 3)
    a[0] = 99.0
    assert lst[0] == 1  # returned arrays are fresh copies
    src = np.array([0.1, 0.2])
    a2, _ = broadcast_params("genz_continuous", 2, src, None)
    a2[0] = 7.0
    assert src[0] == 0.1
    assert set(PARAMS) == {"a", "u"}


def test_broadcast_errors():
    with pytest.raises(ValueError, match=r"'a'.*length d=3.*length 2"):
        broadcast_params("genz_gaussian", 3, [1.0, 2.0], 0.5)
    with pytest.raises(ValueError, match=r"'u'.*length d=2.*length 3"):
        broadcast_params("genz_gaussian", 2, 1.0, [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match=r"'u'.*\[0, 1\]"):
        broadcast_params("genz_gaussian", 2, 1.0, [0.1, 1.5])
    with pytest.raises(ValueError, match=r"'u'.*\[0, 1\]"):
        broadcast_params("genz_gaussian", 1, 1.0, -0.01)
    with pytest.raises(ValueError, match=r"'a'.*finite"):
        broadcast_params("genz_gaussian", 2, [1.0, np.nan], 0.5)
    with pytest.raises(ValueError, match=r"'u'.*finite"):
        broadcast_params("genz_gaussian", 2, 1.0, np.inf)
    with pytest.raises(ValueError, match=r"'a'.*> 0"):
        broadcast_params("genz_product_peak", 2, [1.0, 0.0], 0.5)
    with pytest.raises(ValueError, match=r"'a'.*>= 0"):
        broadcast_params("genz_corner_peak", 2, [1.0, -0.5], 0.5)
    with pytest.raises(ValueError, match=r"'a'"):
        broadcast_params("genz_gaussian", 2, "abc", 0.5)
    with pytest.raises(ValueError, match=r"'a'.*shape"):
        broadcast_params("genz_gaussian", 2, [[1.0, 2.0]], 0.5)
    with pytest.raises(ValueError, match=r"unknown Genz family 'genz_foo'.*genz_oscillatory"):
        broadcast_params("genz_foo", 2, 1.0, 0.5)
    with pytest.raises(ValueError, match="positive integer"):
        broadcast_params("genz_gaussian", 0, 1.0, 0.5)
    with pytest.raises(ValueError, match="unknown Genz family"):
        exact("oscillatory", np.ones(2), np.full(2, 0.5))
