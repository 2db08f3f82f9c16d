"""The defensive mixture of ``is`` (``defensive: lambda``, Hesterberg 1995): the estimate
against NumPy on the same points, its default components, unbiasedness, the bound on the
weights that theory gives and the WeightWarning of issue 21 gone, and the keys' errors."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.special import ndtri

import mcqcl
from mcqcl.catalog import weights
from mcqcl.errors import McqclError
from mcqcl.catalog.integrands import resolve_integrand

SEED = 31
GAUSS = {"expr": "exp(-0.25*x[0]*x[0])", "exact": 2 * math.sqrt(math.pi),
         "domain": "real_line"}
DEF = {"type": "is", "warp": "normal", "defensive": 0.1}


def f_gauss(t):
    return np.exp(-0.25 * t * t)


def normal_pdf(t, std=1.0):
    return np.exp(-0.5 * (t / std) ** 2) / (std * math.sqrt(2 * math.pi))


def cauchy_pdf(t):
    return 1.0 / (math.pi * (1.0 + t * t))


def est(spec, sampler, n, estimator, d=1, trials=1, randomize="owen", dev=None):
    return mcqcl.estimate(spec, sampler, d=d, n=[n], trials=trials, randomize=randomize,
                          seed=SEED, estimator=estimator, device=dev)


@pytest.mark.parametrize("sampler,randomize", [("random", "none"), ("sobol", "owen")])
def test_defensive_mixture_matches_numpy_on_the_same_points(dev, sampler, randomize):
    """u[0] drives the component the last uniform u[1] picks (the normal below 0.9, the
    default Cauchy above), and every sample is f / (0.9 phi + 0.1 cauchy)."""
    n = 4096
    df = est(GAUSS, sampler, n, DEF, trials=3, randomize=randomize, dev=dev)
    assert (df.estimator == "is:normal+defensive(0.1)").all()
    for t in range(3):
        u = mcqcl.points(sampler, n, 2, randomize=randomize, seed=SEED, trial=t)
        y = np.where(u[:, 1] < 0.9, ndtri(u[:, 0]), np.tan(np.pi * (u[:, 0] - 0.5)))
        q = 0.9 * normal_pdf(y) + 0.1 * cauchy_pdf(y)
        assert df.estimate[t] == pytest.approx(np.mean(f_gauss(y) / q), rel=1e-12)


def test_defensive_components_default_and_explicit(dev):
    n = 4096
    # the cube: the uniform density is the default component
    f = {"expr": "3.0 * x[0] * x[0]", "exact": 1.0}
    e = {"type": "is", "warp": "power", "exponent": 3.0, "defensive": 0.25}
    got = est(f, "sobol", n, e, dev=dev).estimate[0]
    u = mcqcl.points("sobol", n, 2, randomize="owen", seed=SEED)
    x = np.where(u[:, 1] < 0.75, u[:, 0] ** 0.25, u[:, 0])      # density 4 x^3
    want = np.mean(3 * x * x / (0.75 * 4 * x ** 3 + 0.25))
    assert got == pytest.approx(want, rel=1e-12)
    # an explicit wider normal on the real line
    e = dict(DEF, defensive_warp={"warp": "normal", "std": 4.0})
    got = est(GAUSS, "sobol", n, e, dev=dev).estimate[0]
    u = mcqcl.points("sobol", n, 2, randomize="owen", seed=SEED)
    z = ndtri(u[:, 0])
    y = np.where(u[:, 1] < 0.9, z, 4.0 * z)
    want = np.mean(f_gauss(y) / (0.9 * normal_pdf(y) + 0.1 * normal_pdf(y, 4.0)))
    assert got == pytest.approx(want, rel=1e-12)


def test_defensive_mixture_is_unbiased(dev):
    df = est(GAUSS, "random", 1 << 12, DEF, trials=64, randomize="none", dev=dev)
    se = df.estimate.std(ddof=1) / math.sqrt(len(df))
    assert abs(df.estimate.mean() - GAUSS["exact"]) < 4 * se


def test_defensive_mixture_bounds_the_weights_and_silences_the_warning(dev):
    """f / q <= f / (0.1 cauchy) = 10 pi (1 + t^2) exp(-t^2 / 4) <= 40 pi e^-3/4 (at
    t^2 = 3): bounded weights, k-hat < 0 at large N, no WeightWarning, where the unit
    normal alone gives the issue's 1.1357e158 with a warning."""
    bound = 40 * math.pi * math.exp(-0.75)
    with warnings.catch_warnings():
        warnings.simplefilter("error", mcqcl.WeightWarning)
        for sampler, randomize in (("sobol", "none"), ("halton", "none"),
                                   ("sobol", "owen"), ("random", "none")):
            df = mcqcl.estimate(GAUSS, sampler, d=1, n=[1024, 1 << 16], trials=4,
                                randomize=randomize, seed=SEED, estimator=DEF, device=dev)
            wmax = df.weight_max_share * df.estimate * df.n      # f / q >= 0
            assert (wmax <= bound * (1 + 1e-12)).all()
            assert (df[df.n == 1 << 16].weight_khat < 0).all()
            se = df.exact * np.sqrt((1.0 / df.weight_ess - 1.0) / df.n)
            assert (np.abs(df.error) < 5 * se).all()
    with pytest.warns(mcqcl.WeightWarning):
        raw = mcqcl.estimate(GAUSS, "sobol", d=1, n=[1024],
                             estimator={"type": "is", "warp": "normal"}, device=dev)
    assert raw.estimate[0] > 1e150


def test_defensive_keys_are_checked():
    for bad in (0, 1, 1.5, -0.1, "a", True):
        with pytest.raises(McqclError, match=r"estimator\.defensive"):
            resolve_integrand(dict(GAUSS, estimator=dict(DEF, defensive=bad)), 1)
    with pytest.raises(McqclError, match=r"estimator\.defensive_warp: goes with defensive"):
        resolve_integrand(dict(GAUSS, estimator={"type": "is", "warp": "normal",
                                                 "defensive_warp": "normal"}), 1)
    with pytest.raises(McqclError, match=r"estimator\.defensive_warp"):
        resolve_integrand(dict(GAUSS, estimator=dict(DEF, defensive_warp="uniform")), 1)
    f = resolve_integrand(dict(GAUSS, estimator=dict(DEF, name="safe", smooth="psis")), 1)
    assert f.estimator == "safe" and f.smooth == "psis" and f.weight_diag
    assert f.dim == 2                                   # the last uniform picks
    g = resolve_integrand(dict(GAUSS, estimator=dict(DEF, diagnostics=False)), 1)
    assert not g.weight_diag and weights.CHANNELS == 4
