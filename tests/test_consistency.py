"""mcqcl.consistency: the device SNIS and shrinking-ball density estimators against NumPy
on the same points, their theory (delta-method SNIS constants against scipy's quad;
the exact binomial moments of the ball count against scipy's normal CDF and a sampled
check), the decomposition MSE = bias^2 + variance (T - 1) / T, bad input, and a small
``kind: bias_variance`` study through ``mcqcl run`` and ``mcqcl check``."""
import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy import integrate, special, stats

from mcqcl import api, cli
from mcqcl.execute import lecture
from mcqcl import consistency as cs
from mcqcl.errors import StudyError


def _snis(target="exp(-20*x[0])", g="x[0]", d=1):
    return cs.parse_estimator({"type": "snis", "target": target, "g": g, "d": d},
                              "estimators[0]")[0]


def _density(d=1, point=None, radius=1.0, alpha=0.2):
    return cs.parse_estimator({"type": "density", "d": d, "point": point or [0.0] * d,
                               "radius": radius, "radius_exponent": alpha},
                              "estimators[0]")[0]


@pytest.mark.parametrize("sampler,randomize", [("random", "none"), ("sobol", "owen")])
def test_snis_on_the_device_equals_numpy(dev, sampler, randomize):
    est = _snis("exp(-3*(x[0]-0.2)^2 - x[1])", "x[0]*x[1] + 1", d=2)
    df = cs.run_estimator(dev, est, sampler, randomize, [64, 1000], 3, 5)
    for n in (64, 1000):
        for t in range(3):
            x = api.points(sampler, n, 2, randomize=randomize, seed=5, trial=t, device=dev)
            got = df[(df.n == n) & (df.trial == t)].estimate.iloc[0]
            assert got == pytest.approx(cs.reference_estimates(x, est), rel=1e-12)


@pytest.mark.parametrize("d,point", [(1, [0.3]), (2, [0.5, -0.2]), (3, [0.0, 0.0, 0.0])])
def test_density_on_the_device_equals_numpy(dev, d, point):
    est = _density(d, point, radius=1.2, alpha=0.5 / d)
    df = cs.run_estimator(dev, est, "random", "none", [100, 2048], 2, 9)
    for n in (100, 2048):
        r = 1.2 * n ** -(0.5 / d)
        for t in range(2):
            x = api.points("random", n, d, seed=9, trial=t, device=dev)
            got = df[(df.n == n) & (df.trial == t)].estimate.iloc[0]
            # the same count: Wichura's inverse CDF and scipy's ndtri agree to a few ulp
            assert got == pytest.approx(cs.reference_estimates(x, est, r), rel=1e-12)
            assert got > 0


def test_snis_constants_against_quad():
    a = 20.0
    est = _snis(f"exp(-{a}*x[0])", "x[0]")
    c = est.constants
    pi = lambda x: math.exp(-a * x)
    Z = integrate.quad(pi, 0, 1)[0]
    mu = integrate.quad(lambda x: x * pi(x), 0, 1)[0] / Z
    assert c["Z"] == pytest.approx(Z, rel=1e-12)
    assert est.exact == pytest.approx(mu, rel=1e-12)
    assert c["bias_n"] == pytest.approx(
        -integrate.quad(lambda x: pi(x) ** 2 * (x - mu), 0, 1)[0] / Z ** 2, rel=1e-9)
    assert c["variance_n"] == pytest.approx(
        integrate.quad(lambda x: pi(x) ** 2 * (x - mu) ** 2, 0, 1)[0] / Z ** 2, rel=1e-9)


def test_snis_bias_and_variance_match_the_delta_method(dev):
    """Many trials at N = 1024 (ESS ~ N/10: asymptotic): the measured bias and variance
    lie within 4 standard errors of -E[w^2 (g - mu)] / (Z^2 N) and E[w^2 (g - mu)^2] /
    (Z^2 N) (the O(N^-2) remainder is ~10% of the bias here, well inside)."""
    est = _snis()
    n, T = 1024, 8192
    df = cs.run_estimator(dev, est, "random", "none", [n], T, 1)
    err = df.error.to_numpy()
    se = err.std(ddof=1) / math.sqrt(T)
    assert abs(err.mean() - est.constants["bias_n"] / n) < 4 * se
    assert err.mean() > 3 * se                     # and the bias is really there
    var_se = err.var(ddof=1) * math.sqrt(2 / (T - 1)) * 1.5   # kurtosis allowance
    assert abs(err.var(ddof=1) - est.constants["variance_n"] / n) < 4 * var_se


def test_density_theory_is_exact():
    est = _density(1, [0.7], radius=0.9, alpha=0.2)
    t = cs.density_theory(est, [16, 4096])
    for row in t.itertuples():
        P = special.ndtr(0.7 + row.radius) - special.ndtr(0.7 - row.radius)
        assert row.ball_probability == pytest.approx(P, rel=1e-10)
        vol = 2 * row.radius
        assert row.mean_exact == pytest.approx(P / vol, rel=1e-10)
        assert row.variance_exact == pytest.approx(P * (1 - P) / (row.n * vol * vol))
    assert est.exact == pytest.approx(stats.norm.pdf(0.7))
    # the leading term r^2 p'' / 6 takes over as r shrinks
    small = cs.density_theory(_density(1, [0.7], radius=0.05, alpha=0.1), [1 << 20])
    assert small.bias_leading[0] == pytest.approx(small.bias_exact[0], rel=1e-3)
    # in d = 2 the ball probability is the noncentral chi-square CDF: a sampled check
    est2 = _density(2, [0.5, -0.2], radius=0.6, alpha=0.2)
    t2 = cs.density_theory(est2, [1])
    y = np.random.default_rng(0).standard_normal((400_000, 2)) - [0.5, -0.2]
    frac = np.mean(np.sum(y * y, axis=1) < 0.36)
    assert t2.ball_probability[0] == pytest.approx(frac, abs=4 * math.sqrt(frac / 4e5))


def test_density_mean_matches_the_exact_mean(dev):
    est = _density(2, [0.0, 0.0], radius=1.0, alpha=0.3)
    df = cs.run_estimator(dev, est, "random", "none", [256], 2048, 4)
    exact = cs.density_theory(est, [256]).iloc[0]
    e = df.estimate.to_numpy()
    assert abs(e.mean() - exact.mean_exact) < 4 * e.std(ddof=1) / math.sqrt(len(e))
    assert e.var(ddof=1) == pytest.approx(exact.variance_exact, rel=0.15)


def test_decomposition_identity_and_intervals():
    rng = np.random.default_rng(3)
    est = _density(1, [0.0], 1.0, 0.2)
    rows = [{"estimator": est.name, "n": n, "trial": t, "error": e, "seconds": 0.0}
            for n in (64, 128, 256, 512) for t, e in
            enumerate(0.1 / n + rng.standard_normal(50) / math.sqrt(n))]
    trials = pd.DataFrame(rows)
    tab = cs.decompose(trials, [est], n_boot=400, seed=1)
    T = 50
    assert np.allclose(tab.mse, tab.bias2 + tab.variance * (T - 1) / T, rtol=1e-12)
    for c in ("bias2", "variance", "mse"):
        assert (tab[f"{c}_ci_low"] <= tab[c]).all() and (tab[c] <= tab[f"{c}_ci_high"]).all()
    slopes = cs.fit_components(trials, [est], tab, sampler="random", randomize="none",
                               n_boot=200)
    var = slopes[slopes.component == "variance"].iloc[0]
    assert var.ci_low <= var.slope <= var.ci_high
    assert var.slope == pytest.approx(-1.0, abs=0.5)


@pytest.mark.parametrize("entry,match", [
    ({"type": "density", "d": 2, "radius": 1.0, "radius_exponent": 0.6},
     r"estimators\[0\]\.radius_exponent: 0\.6 is outside \(0, 1/d\) = \(0, 0\.5\) for d = 2"),
    ({"type": "density", "d": 1, "radius": 1.0, "radius_exponent": [0.2, 0.0]},
     r"estimators\[0\]\.radius_exponent\[1\]: 0\.0 is outside \(0, 1/d\) = \(0, 1\)"),
    ({"type": "density", "d": 1, "radius": -1.0, "radius_exponent": 0.2},
     r"estimators\[0\]\.radius: expected a number > 0"),
    ({"type": "density", "d": 2, "point": [0.0], "radius": 1.0, "radius_exponent": 0.2},
     r"estimators\[0\]\.point: expected a list of 2 numbers"),
    ({"type": "snis", "target": "x[0] - 0.5", "g": "x[0]"},
     r"estimators\[0\]\.target: a density must be finite and >= 0 wherever it is evaluated"),
    ({"type": "snis", "target": "1/x[0]^2 - 1/x[0]^2", "g": "x[0]"},
     r"estimators\[0\]\.target: .*(finite|integrates to 0)"),
    ({"type": "snis", "target": "exp(x[0])"},
     r"estimators\[0\]\.g: missing"),
    ({"type": "kde"}, r"estimators\[0\]\.type: 'kde' .*choose one of snis, density"),
    ({"type": "snis", "target": "x[0]", "g": "x[0]", "radius": 1},
     r"estimators\[0\]\.radius: unknown key for type snis"),
])
def test_bad_estimators(entry, match):
    with pytest.raises(StudyError, match=match):
        cs.parse_estimator(entry, "estimators[0]")


STUDY = {"name": "bv_small", "kind": "bias_variance", "seed": 2, "trials": 64,
         "n": [64, 128, 256, 512, 1024], "bootstrap": 200,
         "estimators": [
             {"name": "snis", "type": "snis", "target": "exp(-20*x[0])", "g": "x[0]",
              "trials": 1024},
             {"name": "dens", "type": "density", "d": 1, "radius": 1.5,
              "radius_exponent": [0.1, 0.5]}],
         "expect": [{"estimator": "snis", "component": "variance", "slope": [-1.2, -0.8]},
                    {"estimator": "dens_a0.5", "component": "mse", "slope": [-0.8, -0.2]},
                    {"estimator": "dens_a0.1", "component": "mse", "slope_below": -2.0}]}


def test_a_study_through_mcqcl_run_and_check(tmp_path, dev):
    import yaml

    path = tmp_path / "bv.yaml"
    path.write_text(yaml.safe_dump(STUDY))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    for f in ("run.json", "trials.csv", "bias_variance.csv", "slopes.csv", "checks.csv",
              "study.yaml", "report.md", "report.html", "plots/bias_variance_snis.png",
              "plots/bias_variance_dens_a0.1.png", "plots/bias_variance_alpha_d1.png"):
        assert (out / f).exists(), f
    assert json.loads((out / "run.json").read_text())["status"] == "complete"
    tab = pd.read_csv(out / "bias_variance.csv")
    assert set(tab.estimator) == {"snis", "dens_a0.1", "dens_a0.5"}
    assert (tab[tab.estimator == "snis"].trials == 1024).all()
    checks = pd.read_csv(out / "checks.csv")
    assert checks.passed.tolist() == [True, True, False]   # the last one cannot hold
    assert cli.main(["check", str(out)]) == 1
    assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == 2  # no overwrite
    assert cli.main(["run", str(path), "--out", str(out), "--quiet", "--resume"]) == 2


def test_bad_study_writes_nothing(tmp_path):
    bad = dict(STUDY, estimators=[{"type": "density", "d": 3, "radius": 1.0,
                                   "radius_exponent": 0.5}])
    with pytest.raises(StudyError, match=r"estimators\[0\]\.radius_exponent: 0\.5 is "
                                         r"outside \(0, 1/d\) = \(0, 0\.3333\) for d = 3"):
        lecture.run(bad, tmp_path / "o")
    assert not (tmp_path / "o").exists()
    with pytest.raises(StudyError, match="kind: 'nope' is not a study kind; choose one of "
                                         "bias_variance, koksma_hlawka"):
        lecture.run(dict(STUDY, kind="nope"), tmp_path / "o")
    with pytest.raises(StudyError, match=r"expect\[0\]\.component: 'bias'; choose one of "
                                         "bias2, variance, mse"):
        lecture.run(dict(STUDY, expect=[{"component": "bias", "slope": [-1, 0]}]),
                    tmp_path / "o")
    with pytest.raises(StudyError, match=r"sampler\.randomize: 'lms' is not available for "
                                         "'halton'"):
        lecture.run(dict(STUDY, sampler={"name": "halton", "randomize": "lms"}),
                    tmp_path / "o")


@pytest.mark.parametrize("kind", ["snis", "density"])
def test_bit_identical_whatever_the_lanes_and_launches(dev, kind):
    from mcqcl import engine

    est = _snis() if kind == "snis" else _density(2, [0.1, 0.2], 1.0, 0.2)
    f = cs.integrand_of(est, None if kind == "snis" else 0.7)
    # vector widths and launch slices; not lanes=1: PoCL's scalar exp differs from its
    # vector exp by an ulp, for any expression integrand (mcqcl.estimate too)
    runs = [engine.run_pass(dev, "sobol", "owen", f, est.d, 20000, 3, 7, lanes=lanes,
                            max_blocks_per_launch=mb).sums
            for lanes, mb in ((16, 1 << 14), (2, 1), (4, 2))]
    for other in runs[1:]:
        assert set(other) == set(runs[0])
        for n in runs[0]:
            assert np.array_equal(other[n], runs[0][n])


def test_run_study_dispatches_a_kind(tmp_path, dev):
    import mcqcl

    small = dict(STUDY, n=[64, 128, 256], trials=8, bootstrap=100,
                 estimators=[STUDY["estimators"][1]], expect=[])
    out = mcqcl.run_study(small, tmp_path / "o", quiet=True, make_plots=False)
    assert (out / "bias_variance.csv").exists() and not (out / "plots").exists()
    assert not (out / "checks.csv").exists()
