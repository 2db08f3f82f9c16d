"""1-D rules on the host: nodes and weights against scipy and exact arithmetic,
exactness up to each rule's degree, weights summing to the volume."""
import numpy as np
import pytest
from scipy.special import roots_legendre

from mcqcl.catalog.quadrature import RULES, gauss_legendre_unit


@pytest.mark.parametrize("n", [1, 2, 3, 7, 20, 64, 255, 1000])
def test_gauss_legendre_matches_scipy(n):
    x, w = gauss_legendre_unit(n)
    xr, wr = roots_legendre(n)
    np.testing.assert_allclose(x, xr, rtol=0, atol=4e-16)
    # scipy's own weights lose accuracy with n: ~1e-12 relative in the bulk and up to
    # ~2e-8 at the endpoints for n = 1000 (checked against 40-digit arithmetic, where
    # ours stay within an ulp or two; see the next test).
    bulk = slice(n // 10, n - n // 10) if n >= 20 else slice(None)
    np.testing.assert_allclose(w[bulk], wr[bulk], rtol=2e-15 * n + 1e-14)
    assert abs(w.sum() - 2.0) <= 4e-16 * max(1, np.sqrt(n))
    np.testing.assert_array_equal(x, -x[::-1])


@pytest.mark.parametrize("n", [200, 1000])
def test_gauss_legendre_endpoint_weights_to_an_ulp(n):
    """Against 40-digit arithmetic: the endpoint weight and node."""
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 40
    xm = mp.cos(mp.pi * 3 / (4 * n + 2))
    for _ in range(8):
        p0, p1 = mp.mpf(1), xm
        for j in range(2, n + 1):
            p0, p1 = p1, ((2 * j - 1) * xm * p1 - (j - 1) * p0) / j
        dp = n * (xm * p1 - p0) / (xm * xm - 1)
        xm = xm - p1 / dp
    wm = 2 / ((1 - xm * xm) * dp * dp)
    x, w = gauss_legendre_unit(n)
    assert abs(x[-1] - float(xm)) <= 1.2e-16
    assert abs(w[-1] - float(wm)) <= 4e-16 * float(wm)


@pytest.mark.parametrize("name", list(RULES))
def test_exact_to_the_rules_degree(name):
    rule = RULES[name]
    for m in [m for m in range(1, 30) if rule.valid(m)][:5]:
        x, w = rule.sizes(m)
        assert abs(w.sum() - 1.0) < 1e-15
        assert np.all((x >= 0) & (x <= 1))
        for p in range(rule.degree(m) + 1):
            assert np.dot(w, x**p) == pytest.approx(1.0 / (p + 1), rel=1e-13, abs=1e-15), (m, p)
        p = rule.degree(m) + 1
        assert abs(np.dot(w, x**p) - 1.0 / (p + 1)) > 1e-14, "degree is not the maximum"


@pytest.mark.parametrize("name,order", [("midpoint", 2), ("trapezoid", 2), ("simpson", 4),
                                        ("boole", 6), ("composite_gauss", 6)])
def test_composite_orders_in_1d(name, order):
    rule = RULES[name]
    f, exact = np.exp, np.e - 1
    # Sizes where the error is still far above rounding (composite Gauss reaches 1e-15
    # by m = 30).
    ms = [m for m in range(4, 200) if rule.valid(m)][::2][:6] if order == 6 else \
        [m for m in range(8, 200) if rule.valid(m)][::6][:6]
    errs = []
    for m in ms:
        x, w = rule.sizes(m)
        errs.append(abs(np.dot(w, f(x)) - exact))
    slope = np.polyfit(np.log(ms), np.log(errs), 1)[0]
    assert slope == pytest.approx(-order, abs=0.1)


def test_nearest_size():
    assert RULES["trapezoid"].nearest(100, 2) == (9, 100)
    assert RULES["simpson"].nearest(100, 2) == (10, 121)
    assert RULES["gauss_legendre"].nearest(1000, 3) == (10, 1000)
    m, n = RULES["boole"].nearest(10**6, 2)
    assert m % 4 == 0 and abs(np.log(n / 1e6)) < 0.2
