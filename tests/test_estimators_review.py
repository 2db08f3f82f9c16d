"""Review of mcqcl/catalog/estimators.py: NumPy oracles for the cases tests/test_estimators.py
does not reach (three or more MIS strategies, counts > 1, one-sample selection with
unequal counts, beta != 2, control variates under a non-uniform proposal, antithetic on
a non-cube warp, rejection / tabulated / power / change_of_variables warps inside MIS),
lane independence of those, variance_table edge cases, and tests of the bugs the review
found (each failed before its fix)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import mcqcl
from mcqcl.catalog import estimators
from mcqcl.errors import McqclError
from mcqcl.catalog.integrands import resolve_integrand

# shared with tests/test_estimators.py: its seed, N, integrands, point and estimate helpers
from test_estimators import (CV_G, EXP2, HEMI_Z2, N, SEED,  # noqa: E402
                             cosine_hemisphere, est, pts, uniform_hemisphere)

HALF = {"expr": "x[0] * exp(-x[0])", "domain": "half_line", "exact": 1.0}
DISK = {"expr": "x[0] * x[0]", "domain": "disk", "exact": math.pi / 4}
ONE_MINUS_EPS = 1.0 - 2.0 ** -53


# ---- NumPy oracles of the warps (sample -> (y, p); pdf(y) -> p) --------------------------
def power_sample(u, a):
    x = np.minimum(u ** (1.0 / (a + 1.0)), ONE_MINUS_EPS)
    return x, np.prod((a + 1) * x ** a, axis=1)


def power_pdf(y, a):
    inside = (y >= 0) & (y < 1)
    with np.errstate(divide="ignore"):
        return np.prod(np.where(inside, (a + 1) * y ** a, 0.0), axis=1)


def tab_cdf(w):
    w = np.asarray(w, dtype=float)
    c = np.concatenate([[0.0], np.cumsum(w) / w.sum()])
    c[-1] = 1.0
    return c


def tab_sample(u, w):
    cdf, k = tab_cdf(w), len(w)
    b = np.searchsorted(cdf, u, side="right") - 1
    x = (b + (u - cdf[b]) / (cdf[b + 1] - cdf[b])) / k
    return x, np.prod((cdf[b + 1] - cdf[b]) * k, axis=1)


def tab_pdf(y, w):
    cdf, k = tab_cdf(w), len(w)
    b = np.clip(np.floor(y * k).astype(int), 0, k - 1)
    return np.prod(np.where((y >= 0) & (y < 1), (cdf[b + 1] - cdf[b]) * k, 0.0), axis=1)


def direction(z, u1):
    s = np.sqrt(np.maximum(0.0, (1 - z) * (1 + z)))
    phi = 2 * np.pi * u1
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], 1)


def cone(u, c):
    z = (1 - u[:, 0]) + u[:, 0] * c
    return direction(z, u[:, 1]), np.full(len(u), 0.5 / np.pi / (1 - c))


def cone_pdf(y, c):
    return np.where(y[:, 2] >= c - 2.0 ** -40, 0.5 / np.pi / (1 - c), 0.0)


def mis_factor(q, j, beta):
    """w_j / q_j for the weighted densities q (S, N) and the sampled strategy j."""
    return q[j] ** (beta - 1) / np.sum(q ** beta, axis=0)


# ---- MIS: three strategies, counts, beta != 2 ------------------------------------------
W3 = [1.0, 3.0, 2.0]
A_POW = 1.5


@pytest.mark.parametrize("heuristic, beta", [("balance", 1.0), ("power", 2.0),
                                             ("power", 3.0), ("power", 1.5)])
def test_multi_sample_mis_three_strategies_with_counts_matches_numpy(heuristic, beta):
    """Strategies uniform x2, power(1.5), tabulated on [0, 1]^2: the sampler dimension is
    2 (2 + 1 + 1) = 8, sample i of strategy j reading the next 2 uniforms."""
    e = {"type": "mis", "heuristic": heuristic,
         "strategies": [{"warp": "uniform", "count": 2},
                        {"warp": "power", "exponent": A_POW},
                        {"warp": "tabulated", "weights": W3}]}
    if heuristic == "power":
        e["beta"] = beta
    f = resolve_integrand(dict(EXP2, estimator=e), 2)
    assert f.dim == 8
    u = pts(N, 8)
    counts = np.array([2.0, 1.0, 1.0])[:, None]

    def q_at(y):
        return counts * np.stack([np.ones(len(y)), power_pdf(y, A_POW), tab_pdf(y, W3)])

    total = np.zeros(N)
    draws = [(0, u[:, 0:2]), (0, u[:, 2:4]), (1, power_sample(u[:, 4:6], A_POW)[0]),
             (2, tab_sample(u[:, 6:8], W3)[0])]
    for j, y in draws:
        total += np.exp(y.sum(1)) * mis_factor(q_at(y), j, beta)
    got = est(EXP2, e, 2, N).estimate[0]
    assert got == pytest.approx(total.mean(), rel=1e-12)


@pytest.mark.parametrize("heuristic, beta", [("balance", 1.0), ("power", 2.0),
                                             ("power", 3.0)])
def test_one_sample_mis_three_strategies_unequal_counts_matches_numpy(heuristic, beta):
    """counts 1, 2, 3: u[2] picks cosine (< 1/6), uniform ([1/6, 1/2)) or the cone
    (>= 1/2), every strategy reading u[0:2]; weights c = counts / 6."""
    ct = 0.6
    e = {"type": "mis", "mode": "one_sample", "heuristic": heuristic,
         "strategies": ["cosine_hemisphere", {"warp": "uniform_hemisphere", "count": 2},
                        {"warp": "cone", "cos_theta_max": ct, "count": 3}]}
    if heuristic == "power":
        e["beta"] = beta
    f = resolve_integrand(dict(HEMI_Z2, estimator=e), 2)
    assert f.dim == 3
    u = pts(N, 3)
    c = np.array([1, 2, 3]) / 6
    cum = np.cumsum(c)
    pick = np.where(u[:, 2] < cum[0], 0, np.where(u[:, 2] < cum[1], 1, 2))
    (y0, p0), (y1, p1), (y2, p2) = (cosine_hemisphere(u), uniform_hemisphere(u),
                                    cone(u, ct))
    y = np.choose(pick[:, None], [y0, y1, y2])
    own = np.choose(pick, [p0, p1, p2])
    dens = np.stack([y[:, 2] / np.pi, np.full(N, 0.5 / np.pi), cone_pdf(y, ct)])
    dens[pick, np.arange(N)] = own          # the sampled strategy uses its own density
    q = c[:, None] * dens
    fac = q[pick, np.arange(N)] ** (beta - 1) / np.sum(q ** beta, axis=0)
    want = np.mean(y[:, 2] ** 2 * fac)
    got = est(HEMI_Z2, e, 2, N).estimate[0]
    assert got == pytest.approx(want, rel=1e-12)


def test_mis_rejection_and_uniform_matches_numpy():
    """A rejection warp inside multi-sample MIS: its candidates are u[0:48] (24 pairs),
    the uniform strategy reads u[48]; the rejection pdf weights the uniform's sample."""
    k = 24
    e = {"type": "mis", "strategies": [{"warp": "rejection", "density": "2.0 * x",
                                        "bound": 2.0, "candidates": k}, "uniform"],
         "heuristic": "power", "beta": 3.0}
    f = {"expr": "x[0] * x[0]", "exact": 1.0 / 3.0}
    assert resolve_integrand(dict(f, estimator=e), 1).dim == 2 * k + 1
    u = pts(N, 2 * k + 1)
    cand = u[:, :2 * k].reshape(N, k, 2)
    ok = cand[..., 1] * 2.0 < 2.0 * cand[..., 0]
    assert ok.any(axis=1).all()
    x0 = cand[np.arange(N), ok.argmax(axis=1), 0]
    x1 = u[:, 2 * k]
    total = np.zeros(N)
    for j, x in ((0, x0), (1, x1)):
        q = np.stack([2.0 * x, np.ones(N)])
        total += x * x * mis_factor(q, j, 3.0)
    assert est(f, e, 1, N).estimate[0] == pytest.approx(total.mean(), rel=1e-12)


def test_half_line_mis_of_exponential_and_change_of_variables_matches_numpy():
    cov = {"warp": "change_of_variables", "map": "u[0] / (1.0 - u[0])",
           "density": "1.0 / ((1.0 + x[0]) * (1.0 + x[0]))"}
    e = {"type": "mis", "strategies": [{"warp": "exponential", "rate": 0.5}, cov]}
    u = pts(N, 2)
    t0 = -np.log1p(-u[:, 0]) / 0.5
    t1 = u[:, 1] / (1 - u[:, 1])
    total = np.zeros(N)
    for t in (t0, t1):
        q = 0.5 * np.exp(-0.5 * t) + 1 / (1 + t) ** 2
        total += t * np.exp(-t) / q
    assert est(HALF, e, 1, N).estimate[0] == pytest.approx(total.mean(), rel=1e-11)


# ---- control variate under a proposal, antithetic on a non-cube warp -------------------
@pytest.mark.parametrize("coefficient", ["optimal", "cross"])
def test_control_variate_with_a_power_proposal_matches_numpy(coefficient):
    """a = f/p, b = g/p - G with p the power warp's density (not 1)."""
    trials, ap = 3, 0.5
    e = {"type": "control_variate", "g": CV_G, "coefficient": coefficient,
         "warp": "power", "exponent": ap}
    df = est(EXP2, e, 2, N, trials=trials)
    a, b = [], []
    for t in range(trials):
        x, p = power_sample(pts(N, 2, t), ap)
        a.append(np.exp(x.sum(1)) / p)
        b.append((1 + x.sum(1)) / p - 2.0)
    a, b = np.array(a), np.array(b)
    want = []
    for t in range(trials):
        if coefficient == "optimal":
            aa, bb = a[t], b[t]
        else:
            aa, bb = np.delete(a, t, 0).ravel(), np.delete(b, t, 0).ravel()
        beta = np.cov(aa, bb, ddof=0)[0, 1] / np.var(bb)
        want.append(a[t].mean() - beta * b[t].mean())
    np.testing.assert_allclose(df.estimate.to_numpy(), want, rtol=1e-11)


def test_antithetic_on_the_hemisphere_matches_numpy():
    e = {"type": "antithetic", "warp": "cosine_hemisphere"}
    u = pts(N, 2)
    v = np.minimum(1 - u, ONE_MINUS_EPS)
    vals = []
    for w in (u, v):
        y, p = cosine_hemisphere(w)
        vals.append(y[:, 2] ** 2 / p)
    want = np.mean(0.5 * (vals[0] + vals[1]))
    got = est(HEMI_Z2, e, 2, N)
    assert got.estimator[0] == "antithetic:cosine_hemisphere"
    assert got.estimate[0] == pytest.approx(want, rel=1e-12)


# ---- unbiasedness of the compositions above (random points, 64 trials) ------------------
UNBIASED = [
    (EXP2, {"type": "mis", "strategies": [{"warp": "uniform", "count": 2},
                                          {"warp": "power", "exponent": A_POW},
                                          {"warp": "tabulated", "weights": W3}],
            "heuristic": "power", "beta": 3.0}, 2),
    (HEMI_Z2, {"type": "mis", "mode": "one_sample",
               "strategies": ["cosine_hemisphere", {"warp": "uniform_hemisphere", "count": 2},
                              {"warp": "cone", "cos_theta_max": 0.6, "count": 3}]}, 2),
    ({"expr": "x[2] * x[2] + x[0]", "domain": "sphere", "exact": 4 * math.pi / 3},
     {"type": "mis", "strategies": [{"warp": "cone", "cos_theta_max": 0.2, "count": 2},
                                    "uniform_sphere"], "heuristic": "power",
      "beta": 1.5}, 2),
    (DISK, {"type": "mis", "mode": "one_sample",
            "strategies": ["disk_polar", {"warp": "disk_rejection", "candidates": 12},
                           "concentric_disk"]}, 2),
    (HALF, {"type": "antithetic", "warp": "exponential", "rate": 0.8}, 1),
    (EXP2, {"type": "control_variate", "g": CV_G, "coefficient": "cross",
            "warp": "tabulated", "weights": W3}, 2),
]


@pytest.mark.parametrize("spec, estimator, d", UNBIASED,
                         ids=[str(i) for i in range(len(UNBIASED))])
def test_compositions_are_unbiased(spec, estimator, d):
    df = mcqcl.estimate(spec, "random", d=d, n=1024, trials=64, seed=SEED,
                        estimator=estimator)
    e = df.error.to_numpy()
    assert np.isfinite(e).all()
    se = e.std(ddof=1) / math.sqrt(len(e))
    assert abs(e.mean()) < 4 * se, (df.estimator[0], e.mean(), se)


# ---- lanes -------------------------------------------------------------------------------
LANES = [
    (HEMI_Z2, {"type": "mis", "heuristic": "power", "beta": 3.0,
               "strategies": [{"warp": "cone", "cos_theta_max": 0.7}, "cosine_hemisphere",
                              "uniform_hemisphere"]}, 2),
    (HEMI_Z2, {"type": "mis", "heuristic": "power", "beta": 1.5, "mode": "one_sample",
               "strategies": [{"warp": "cone", "cos_theta_max": 0.7, "count": 2},
                              "uniform_hemisphere"]}, 2),
    (EXP2, {"type": "mis", "heuristic": "power", "beta": 2.5,
            "strategies": [{"warp": "uniform", "count": 2},
                           {"warp": "power", "exponent": A_POW},
                           {"warp": "tabulated", "weights": W3}]}, 2),
    (HALF, {"type": "mis", "strategies": [{"warp": "exponential", "rate": 0.5},
                                          {"warp": "change_of_variables",
                                           "map": "u[0] / (1.0 - u[0])",
                                           "density": "1.0 / ((1.0 + x[0]) * (1.0 + x[0]))"}],
            "heuristic": "power", "beta": 3.0}, 1),
    (DISK, {"type": "mis", "mode": "one_sample",
            "strategies": ["disk_polar", {"warp": "disk_rejection", "candidates": 12}]}, 2),
    (HEMI_Z2, {"type": "antithetic", "warp": "cosine_hemisphere"}, 2),
    (EXP2, {"type": "control_variate", "g": CV_G, "warp": "power", "exponent": 0.5}, 2),
]


@pytest.mark.parametrize("spec, estimator, d", LANES, ids=[str(i) for i in range(len(LANES))])
def test_compositions_do_not_depend_on_lanes(spec, estimator, d):
    a = est(spec, estimator, d, [2 ** 13], trials=2)
    b = est(spec, estimator, d, [2 ** 13], trials=2, lanes=1)
    np.testing.assert_array_equal(a.estimate.to_numpy(), b.estimate.to_numpy())


# ---- dimension bookkeeping in a study ----------------------------------------------------
def test_study_sampler_dimension_of_three_strategy_and_one_sample_mis():
    from mcqcl.study.config import parse_study

    study = parse_study({
        "name": "dims", "trials": 2, "n": [64], "dims": [2, 3], "samplers": ["random"],
        "integrands": [{"name": "e", "expr": "exp(x[0])", "exact": math.e - 1}],
        "estimators": [
            "mc",
            {"type": "mis", "strategies": [{"warp": "uniform", "count": 2},
                                           {"warp": "power", "exponent": 1.0}, "uniform"]},
            {"type": "mis", "mode": "one_sample",
             "strategies": ["uniform", {"warp": "power", "exponent": 1.0}]}]})
    got = {(c.d, c.estimator.split(":")[0]): c.sampler_d for c in study.cells}
    assert got == {(2, "mc"): 2, (3, "mc"): 3, (2, "mis_balance"): 8,
                   (3, "mis_balance"): 12, (2, "mis_balance_one"): 3,
                   (3, "mis_balance_one"): 4}


# ---- variance_table edge cases ------------------------------------------------------------
def _frame(estimator, estimates, sampler="random", randomize="none", n=64, seconds=1e-3):
    return pd.DataFrame({"sampler": sampler, "randomize": randomize, "integrand": "f",
                         "d": 2, "n": n, "trial": np.arange(len(estimates)),
                         "estimate": estimates, "error": np.asarray(estimates) - 1.0,
                         "seconds": seconds, "estimator": estimator})


def test_variance_table_edge_cases():
    rng = np.random.default_rng(0)
    mc = rng.normal(1.0, 0.1, 16)
    # one trial: no variance, no ratio, no interval
    t = estimators.variance_table(pd.concat([_frame("mc", mc), _frame("is:x", [1.01])]))
    row = t[t.estimator == "is:x"].iloc[0]
    assert row.trials == 1 and math.isnan(row.variance) and math.isnan(row.variance_ratio)
    assert math.isnan(row.efficiency) and math.isnan(row.ratio_ci_low)
    # zero variance against a positive one: ratio 0 and infinite efficiency ratio
    t = estimators.variance_table(pd.concat([_frame("mc", mc), _frame("is:x", [1.0] * 16)]))
    row = t[t.estimator == "is:x"].iloc[0]
    assert row.variance_ratio == 0.0 and row.efficiency_ratio == math.inf
    # zero-variance baseline: no ratio
    t = estimators.variance_table(pd.concat([_frame("mc", [1.0] * 16), _frame("is:x", mc)]))
    assert math.isnan(t[t.estimator == "is:x"].iloc[0].variance_ratio)
    # no mc anywhere: nothing to compare with, an empty table with the columns
    t = estimators.variance_table(_frame("is:x", mc))
    assert t.empty and list(t.columns) == estimators.VARIANCE_COLUMNS
    # the same sampler's mc is the baseline when random/none/mc is absent
    t = estimators.variance_table(pd.concat([_frame("mc", mc, "sobol", "owen"),
                                             _frame("cv:optimal", mc / 2, "sobol", "owen")]))
    row = t[t.estimator == "cv:optimal"].iloc[0]
    assert row.baseline == "sobol/owen/mc" and row.variance_ratio == pytest.approx(0.25)


# =========================================================================================
# Bugs the review found (fixed; each test failed before the fix)
# =========================================================================================
@pytest.mark.parametrize("mode", ["multi_sample", "one_sample"])
def test_power_heuristic_beta_below_one_never_gives_nan(mode):
    """Unscrambled Sobol's first point u = 0 goes to x = 0, where power(2)'s pdf is 0
    and uniform's is 1: the power strategy's sample has q_j = 0, m = 1."""
    f = {"expr": "3.0 * x[0] * x[0]", "exact": 1.0}
    e = {"type": "mis", "heuristic": "power", "beta": 0.5, "mode": mode,
         "strategies": [{"warp": "power", "exponent": 2.0}, "uniform"]}
    df = mcqcl.estimate(f, "sobol", d=1, n=[1, 1024], estimator=e)
    assert np.isfinite(df.estimate).all()


def test_power_heuristic_label_names_beta_one():
    def lab(beta):
        e = {"type": "mis", "heuristic": "power", "beta": beta,
             "strategies": ["cosine_hemisphere", "uniform_hemisphere"]}
        return resolve_integrand(dict(HEMI_Z2, estimator=e), 2).estimator

    assert lab(1) != lab(2)


def test_mis_with_two_rejection_strategies_and_a_third_compiles():
    rej = {"warp": "rejection", "density": "2.0 * x", "bound": 2.0, "candidates": 24}
    e = {"type": "mis", "strategies": [rej, dict(rej, density="1.0", bound=1.0), "uniform"]}
    df = mcqcl.estimate({"expr": "x[0]", "exact": 0.5}, "random", d=1, n=1024, trials=32,
                        seed=SEED, estimator=e)
    err = df.error.to_numpy()
    assert abs(err.mean()) < 4 * err.std(ddof=1) / math.sqrt(len(err))


@pytest.mark.parametrize("estimator", [
    {"type": "is", "warp": "cone", "cos_theta_max": -0.5},
    {"type": "mis", "strategies": [{"warp": "cone", "cos_theta_max": -0.5},
                                   "uniform_hemisphere"]}], ids=["is", "mis"])
def test_cone_below_the_horizon_is_refused_or_unbiased(estimator):
    try:
        df = mcqcl.estimate(HEMI_Z2, "random", d=2, n=1024, trials=32, seed=SEED,
                            estimator=estimator)
    except McqclError as exc:
        assert "cos_theta_max" in str(exc)
        return
    err = df.error.to_numpy()          # measured: +0.26 = 2 pi (1/8) / 3, se ~0.01
    assert abs(err.mean()) < 4 * err.std(ddof=1) / math.sqrt(len(err))


def test_cross_coefficient_with_one_trial_is_refused_or_nan():
    e = {"type": "control_variate", "g": CV_G, "coefficient": "cross"}
    try:
        df = mcqcl.estimate(EXP2, "random", d=2, n=64, trials=1, seed=SEED, estimator=e)
    except McqclError as exc:
        assert "cross" in str(exc) or "coefficient" in str(exc)
        return
    assert np.isnan(df.estimate).all()


@pytest.mark.parametrize("weights", [[1e308, 1e308], [math.inf, 1.0]], ids=["huge", "inf"])
def test_tabulated_weights_that_overflow(weights):
    e = {"type": "is", "warp": "tabulated", "weights": weights}
    f = {"expr": "x[0]", "exact": 0.5}
    try:
        df = mcqcl.estimate(f, "random", d=1, n=4096, trials=8, seed=SEED, estimator=e)
    except McqclError as exc:
        assert "weights" in str(exc)
        return
    assert df.estimate.mean() == pytest.approx(0.5, abs=0.02)


def test_rejection_bound_below_one_is_refused():
    e = {"type": "is", "warp": "rejection", "density": "2.0 * x", "bound": 0.5}
    with pytest.raises(McqclError, match="bound"):
        mcqcl.estimate({"expr": "1.0", "exact": 1.0}, "random", d=1, n=16, estimator=e)


def test_beta_without_the_power_heuristic_is_refused():
    e = {"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"],
         "beta": 3.0}
    with pytest.raises(McqclError, match="beta"):
        resolve_integrand(dict(HEMI_Z2, estimator=e), 2)


def test_study_estimator_errors_name_the_key_once():
    from mcqcl.study.config import StudyError, parse_study

    base = {"name": "x", "n": [16, 64], "samplers": ["random"],
            "integrands": [{"name": "e", "expr": "x[0]", "exact": 0.5}]}
    with pytest.raises(StudyError) as exc:
        parse_study(dict(base, estimators=[{"type": "bogus"}]))
    assert str(exc.value).startswith("estimators[0].type:")
    with pytest.raises(StudyError) as exc:
        parse_study(dict(base, integrands=[dict(base["integrands"][0], estimators=[
            {"type": "is", "warp": "cone"}])]))
    assert str(exc.value).count("integrands[0]") == 1


@pytest.mark.parametrize("estimator, domain, key", [
    ({"type": ["is"]}, "cube", "type"),
    ({"type": "is", "warp": ["power"]}, "cube", "warp"),
    ("mc", ["disk"], "domain"),
], ids=["type", "warp", "domain"])
def test_unhashable_values_are_refused_by_name(estimator, domain, key):
    spec = dict(EXP2, estimator=estimator, domain=domain)
    with pytest.raises(McqclError, match=key):
        resolve_integrand(spec, 2)


def test_a_bad_control_variate_g_is_not_blamed_on_the_integrand():
    f = {"expr": "exp(x[0])", "exact": math.e - 1}
    e = {"type": "control_variate", "g": {"expr": "x[0] +", "exact": 0.5}}
    with pytest.raises(McqclError) as exc:
        mcqcl.estimate(f, "random", d=1, n=16, estimator=e)
    assert "integrand expression 'exp(x[0])' does not compile" not in str(exc.value)
