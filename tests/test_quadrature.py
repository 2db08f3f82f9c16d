"""Tensor quadrature on the device: exactness to each rule's degree in 1-D and 3-D,
the O(N^-r/s) slopes of trapezoid and Simpson, the points as the tensor grid of the
host rule's nodes, and the design mapping of N."""
import numpy as np
import pytest

import mcqcl
from mcqcl.analysis import fit_slopes
from mcqcl.catalog.quadrature import RULES
from mcqcl.catalog.registry import SAMPLERS


def monomial(powers):
    # Products, not pown(): PoCL's pown(0.0, 0) is NaN (it goes through log).
    expr = " * ".join(["1.0"] + [f"x[{j}]" for j, p in enumerate(powers) for _ in range(p)])
    return {"expr": expr, "exact": float(np.prod([1.0 / (p + 1) for p in powers]))}


@pytest.mark.parametrize("name", list(RULES))
def test_exact_on_polynomials_1d_and_3d(dev, name):
    rule = RULES[name]
    m = next(m for m in range(3, 40) if rule.valid(m))
    deg = rule.degree(m)
    k = rule.nodes_for(m)
    for powers in [(deg,), (deg, 0, 1), (deg // 2, deg, deg - 1 if deg else 0)]:
        d = len(powers)
        df = mcqcl.estimate(monomial(powers), name, d=d, n=k**d, device=dev)
        assert df.n.item() == k**d
        assert df.error.item() == pytest.approx(0.0, abs=4e-16), (powers, df.estimate.item())
    # ... and not beyond it (the degree is sharp for every rule here).
    df = mcqcl.estimate(monomial((deg + 1,)), name, d=1, n=k, device=dev)
    assert abs(df.error.item()) > 1e-15


@pytest.mark.parametrize("name", [n for n, s in SAMPLERS.items() if s.weighted])
@pytest.mark.parametrize("d", [1, 2, 3])
def test_points_are_the_tensor_grid_of_the_nodes(dev, name, d):
    """Point i = sum_j i_j k^j (dimension 0 fastest) has coordinates node[i_j] of the
    host rule, bit for bit (the conformance suite's pin for every tensor rule)."""
    for n in (1, 50, 400):
        design = SAMPLERS[name].design(n, d)
        x, _ = RULES[name].sizes(design.size)
        assert len(x) == design.k
        i = np.arange(design.n)
        ref = np.stack([x[(i // design.k**j) % design.k] for j in range(d)], axis=1)
        np.testing.assert_array_equal(mcqcl.points(name, design.n, d, device=dev), ref)


# Windows: errors stay above 1e-11 (far from rounding) and the grids are past their
# first few sizes, where N = (m+1)^s is not yet ~m^s and the log-log slope is skewed.
@pytest.mark.parametrize("name,order,s,lo,hi", [
    ("trapezoid", 2, 1, 2**6, 2**12), ("trapezoid", 2, 2, 2**8, 2**16),
    ("trapezoid", 2, 3, 2**10, 2**18),
    ("simpson", 4, 1, 2**4, 2**8), ("simpson", 4, 2, 2**8, 2**14),
    ("simpson", 4, 3, 2**10, 2**18),
])
def test_tensor_slopes_are_minus_r_over_s(dev, name, order, s, lo, hi):
    ns = sorted({int(v) for v in np.geomspace(lo, hi, 9)})
    df = mcqcl.estimate({"name": "genz_gaussian", "a": 1.0, "u": 0.3}, name, d=s, n=ns,
                        device=dev)
    df = df.drop_duplicates("n")
    assert df.error.abs().min() > 1e-12
    fit = fit_slopes(df).iloc[0]
    assert fit.method == "ols"
    assert fit.slope == pytest.approx(-order / s, abs=0.1), fit.slope


def test_gauss_converges_geometrically(dev):
    """On an analytic f the Gauss error falls faster than any power: the local
    log-log slope keeps steepening."""
    ms = [2, 3, 4, 5, 6, 7, 8]
    df = mcqcl.estimate({"name": "genz_gaussian", "a": 1.0, "u": 0.3}, "gauss_legendre",
                        d=2, n=[m * m for m in ms], device=dev)
    err = df.error.abs().to_numpy()
    local = np.diff(np.log(err)) / np.diff(np.log(df.n.to_numpy()))
    assert np.all(np.diff(local) < 0) and local[-1] < -5


def test_requested_n_maps_to_reachable_sizes(dev):
    df = mcqcl.estimate({"name": "genz_gaussian"}, "simpson", d=2, n=[100, 1000], device=dev)
    assert df.n.tolist() == [121, 961] and df.n_requested.tolist() == [100, 1000]
    with pytest.raises(mcqcl.McqclError, match="nearest design has n = 121"):
        mcqcl.points("simpson", 100, 2, device=dev)
