"""mcqcl.koksma_hlawka: the closed-form Hardy–Krause variation of the Genz product
families against a brute-force sum over a grid (d = 1, 2), and the Koksma–Hlawka bound
V_HK D* against the error of the same points (scipy's Sobol' points, the integrand and its
integral written out here), holding wherever D* is exact."""
import math

import numpy as np
import pytest
from scipy import special
from scipy.stats import qmc

from mcqcl.catalog import genz
from mcqcl import quality
from mcqcl import koksma_hlawka as kh
from mcqcl.errors import McqclError

CASES = [("genz_gaussian", 2.0, 0.3), ("genz_gaussian", 5.0, 0.0), ("genz_gaussian", 1.0, 1.0),
         ("genz_continuous", 3.0, 0.7), ("genz_continuous", 1.5, 0.0),
         ("genz_product_peak", 4.0, 0.25), ("genz_product_peak", 1.0, 1.0),
         ("genz_discontinuous", 1.0, 0.6), ("genz_discontinuous", -2.0, 0.3),
         ("genz_discontinuous", 1.5, 1.0)]


def _grid(u, m=4001):
    """A grid of [0, 1] with the breakpoints u and a point just above them."""
    return np.unique(np.concatenate([np.linspace(0, 1, m), np.atleast_1d(u),
                                     np.minimum(np.atleast_1d(u) + 1e-9, 1.0)]))


def _brute_hk(name, d, a, u):
    """V_HK anchored at 1 from the integrand's values on a grid: d = 1 the total variation;
    d = 2 the Vitali sum of |second differences| plus the variations along x_2 = 1 and
    x_1 = 1."""
    pa, pu = genz.broadcast_params(name, d, a, u)
    if d == 1:
        g = _grid(pu[0])
        return float(np.sum(np.abs(np.diff(genz.evaluate(name, g[:, None], pa, pu)))))
    gx, gy = _grid(pu[0], 1201), _grid(pu[1], 1201)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    F = genz.evaluate(name, np.column_stack([X.ravel(), Y.ravel()]), pa, pu).reshape(X.shape)
    vitali = np.sum(np.abs(F[1:, 1:] - F[1:, :-1] - F[:-1, 1:] + F[:-1, :-1]))
    return float(vitali + np.sum(np.abs(np.diff(F[:, -1]))) + np.sum(np.abs(np.diff(F[-1, :]))))


@pytest.mark.parametrize("name,a,u", CASES)
def test_variation_against_a_grid_sum(name, a, u):
    for d in (1, 2):
        assert kh.hardy_krause_variation(name, d, a=a, u=u) == pytest.approx(
            _brute_hk(name, d, a, u), rel=1e-8)


def test_variation_with_per_dimension_parameters():
    a, u = [2.0, 0.5], [0.2, 0.9]
    assert kh.hardy_krause_variation("genz_gaussian", 2, a=a, u=u) == pytest.approx(
        _brute_hk("genz_gaussian", 2, a, u), rel=1e-8)
    # d = 3 from the factors by hand: prod (V + |g(1)|) - prod |g(1)|
    f = kh.factors("genz_continuous", 3, a=2.0, u=0.5)
    v, e = 2 - 2 * math.exp(-1.0), math.exp(-1.0)
    assert f == [pytest.approx((v, e))] * 3
    assert kh.hardy_krause_variation("genz_continuous", 3, a=2.0, u=0.5) == pytest.approx(
        (v + e) ** 3 - e ** 3)


def test_bound_beside_the_error_of_sobol_points():
    ns = [16, 64, 256]
    a, u = 2.0, 0.3
    df = kh.koksma_hlawka("genz_gaussian", 2, "sobol", ns, a=a, u=u)
    exact = (math.sqrt(math.pi) / (2 * a) * (special.erf(a * (1 - u)) + special.erf(a * u))) ** 2
    for n, row in zip(ns, df.itertuples()):
        x = qmc.Sobol(2, scramble=False).random(n)
        err = np.mean(np.exp(-a * a * np.sum((x - u) ** 2, axis=1))) - exact
        assert row.abs_error == pytest.approx(abs(err), rel=1e-9, abs=1e-15)
        assert row.star == quality.star_discrepancy(x)[0]
        assert row.star_kind == "exact"
        assert row.bound == pytest.approx(row.variation * row.star)
        assert row.holds and row.abs_error <= row.bound
    assert (df["ratio"] > 5).all()  # loose


def test_bound_of_a_point_set():
    x = qmc.Halton(d=2, scramble=False).random(100)
    bound, kind = kh.koksma_hlawka_bound(x, "genz_continuous", a=3.0, u=0.7)
    assert kind == "exact"
    assert bound == pytest.approx(kh.hardy_krause_variation("genz_continuous", 2, a=3.0, u=0.7)
                                  * quality.star_discrepancy(x)[0])
    pa, pu = genz.broadcast_params("genz_continuous", 2, 3.0, 0.7)
    err = np.mean(genz.evaluate("genz_continuous", x, pa, pu)) - genz.exact(
        "genz_continuous", pa, pu)
    assert abs(err) <= bound
    assert kh.koksma_hlawka_bound(x, "genz_continuous", max_cells=10)[1] == "lower_bound"
    with pytest.raises(McqclError, match="coordinate must lie in"):
        kh.koksma_hlawka_bound(x + 1, "genz_continuous")


def test_bound_holds_for_every_randomized_trial():
    df = kh.koksma_hlawka("genz_discontinuous", 2, "sobol", [32, 128], a=1.0, u=0.6,
                          randomize="owen", trials=6)
    assert df["holds"].tolist() == [True, True]
    assert (df["max_abs_error"] <= df["bound"] * 3).all()
    assert (df["rmse"] < df["bound"]).all()


def test_lower_bound_discrepancy_is_labelled():
    df = kh.koksma_hlawka("genz_gaussian", 2, "sobol", [64], max_cells=100)
    assert df["star_kind"].tolist() == ["lower_bound"]
    assert df["holds"].isna().all()


@pytest.mark.parametrize("kwargs,match", [
    ({"name": "genz_oscillatory"}, "genz_oscillatory.*choose one of genz_gaussian"),
    ({"d": 0}, "d: expected an integer >= 1"),
    ({"trials": 0}, "trials: expected an integer >= 1"),
    ({"trials": 2, "star_trials": 3}, r"star_trials: expected an integer in 1 \.\. trials"),
])
def test_bad_arguments(kwargs, match):
    args = {"name": "genz_gaussian", "d": 2} | kwargs
    name, d = args.pop("name"), args.pop("d")
    with pytest.raises(McqclError, match=match):
        kh.koksma_hlawka(name, d, "sobol", [16], **args)


def test_bad_genz_parameters_are_mcqcl_errors():
    with pytest.raises(McqclError, match="u"):
        kh.hardy_krause_variation("genz_gaussian", 2, u=1.5)
