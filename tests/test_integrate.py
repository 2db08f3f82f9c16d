"""mcqcl.integrate: stage continuation, coverage of each criterion, bad input.

Coverage tests run many independent seeds of a cheap d = 2 case and compare the number
of misses (|error| > tolerance) with Binomial(runs, alpha): a criterion whose coverage
is at least its nominal 1 - alpha fails such a test with probability <= 1e-3.
"""
import math

import numpy as np
import pytest
from scipy import stats

import mcqcl
from mcqcl import engine
from mcqcl.errors import McqclValueError
from mcqcl.integrate import (PointStream, guaranteed_halfwidth, guaranteed_n,
                             kurtosis_bound, pilot_for_kurtosis)
from mcqcl.catalog.integrands import resolve_integrand

GAUSS = {"name": "genz_gaussian", "a": 2.0, "u": 0.5}
HEAVY = {"name": "heavy", "expr": "pow(1.0 - x[0], -0.8)", "exact": 5.0}
"""(1 - x)^-0.8 on [0, 1): mean 5, infinite variance (1 - x > 0 for every point < 1)."""


def misses_allowed(runs: int, alpha: float) -> int:
    """The largest miss count a criterion of coverage >= 1 - alpha shows with
    probability 0.999."""
    return int(stats.binom.ppf(0.999, runs, alpha))


# ---- the point stream ------------------------------------------------------------------
@pytest.mark.parametrize("sampler,randomize", [("sobol", "owen"), ("lattice", "shift")])
def test_doubling_stream_equals_one_long_pass_bit_for_bit(dev, sampler, randomize):
    f = resolve_integrand(GAUSS, 2)
    ns = [256, 1024, 4096, 8192, 16384, 65536]
    stream = PointStream(dev, sampler, randomize, f, 2, 3, 7)
    got = {n: stream.sums(stream.prefix(n)) for n in ns}
    # Every point evaluated once: block 0 (4096) and then each doubling's new half.
    assert stream.samples == ns[-1]
    ref = engine.run_pass(dev, sampler, randomize, f, 2, ns[-1], 3, 7).sums
    for n in ns:
        np.testing.assert_array_equal(got[n], ref[n])


def test_stream_from_a_cold_start_above_one_block(dev):
    f = resolve_integrand(GAUSS, 2)
    stream = PointStream(dev, "sobol", "lms", f, 2, 2, 3)
    a = stream.sums(stream.prefix(16384))
    b = stream.sums(stream.prefix(32768))
    c = stream.sums(stream.prefix(1024))   # block 0's prefix record, nothing new run
    assert stream.samples == 32768
    ref = engine.run_pass(dev, "sobol", "lms", f, 2, 32768, 2, 3).sums
    for n, v in ((16384, a), (32768, b), (1024, c)):
        np.testing.assert_array_equal(v, ref[n])


def test_span_sums_the_blocks_after_a_start(dev):
    f = resolve_integrand(GAUSS, 2)
    stream = PointStream(dev, "random", "none", f, 2, 1, 5)
    n_end = 4096 * 3 + 1234        # blocks 1 .. 3, the last one partial
    got = stream.sums(stream.span(1, n_end))
    assert stream.samples == n_end - 4096
    ref = engine.run_pass(dev, "random", "none", f, 2, n_end, 1, 5)
    head = engine.run_pass(dev, "random", "none", f, 2, 4096, 1, 5)
    np.testing.assert_allclose(got, ref.sums[n_end] - head.sums[4096], rtol=1e-13)


def test_rqmc_t_history_matches_estimate_at_each_stage(dev):
    res = mcqcl.integrate(GAUSS, "sobol", d=2, abs_tol=1e-7, criterion="rqmc_t",
                          randomize="owen", seed=11, n_init=256, replications=8,
                          n_max=8 * 8192, device=dev)
    assert res.stopped_by == "n_max"
    ns = [st.n // 8 for st in res.history]
    assert ns == [256, 512, 1024, 2048, 4096, 8192]
    df = mcqcl.estimate(GAUSS, "sobol", d=2, n=ns, trials=8, randomize="owen", seed=11,
                        device=dev)
    means = df.groupby("n")["estimate"].mean()
    np.testing.assert_allclose([st.estimate for st in res.history], means.loc[ns],
                               rtol=1e-15)
    assert res.n == 8 * 8192 and res.bound == res.history[-1].bound
    assert res.bound > 1e-7   # n_max: the bound reached, above the tolerance


# ---- coverage ----------------------------------------------------------------------------
RUNS = 200


def _coverage(criterion, sampler, randomize, spec, tol, alpha, **kw):
    miss, ns = 0, []
    for i in range(RUNS):
        r = mcqcl.integrate(spec, sampler, d=2, abs_tol=tol, criterion=criterion,
                            randomize=randomize, seed=1000 + i, alpha=alpha, **kw)
        assert r.stopped_by == "tolerance"
        assert r.bound <= tol * (1 + 1e-12) or criterion == "clt"
        miss += abs(r.error) > tol
        ns.append(r.n)
    return miss, ns


@pytest.mark.parametrize("criterion,sampler,randomize,tol,kw", [
    ("clt", "random", "none", 1e-2, {}),
    ("mc_guaranteed", "random", "none", 1e-2, {}),
    ("rqmc_t", "random", "none", 1e-2, {"replications": 8, "n_init": 64}),
    ("rqmc_t", "sobol", "owen", 1e-5, {"replications": 8, "n_init": 64}),
    ("rqmc_t", "lattice", "shift", 1e-5, {"replications": 8, "n_init": 64}),
    ("rqmc_t", "halton", "owen", 1e-3, {"replications": 8, "n_init": 64}),
])
def test_coverage_at_least_nominal(dev, criterion, sampler, randomize, tol, kw):
    alpha = 0.05
    miss, ns = _coverage(criterion, sampler, randomize, GAUSS, tol, alpha, **kw)
    assert miss <= misses_allowed(RUNS, alpha), (criterion, miss)


def test_mc_guaranteed_relative_coverage(dev):
    alpha, miss = 0.05, 0
    for i in range(RUNS):
        r = mcqcl.integrate(GAUSS, "random", d=2, rel_tol=2e-2, criterion="mc_guaranteed",
                            seed=5000 + i, alpha=alpha, device=dev)
        assert r.stopped_by == "tolerance" and len(r.history) >= 2
        miss += abs(r.error) > 2e-2 * abs(r.exact)
    assert miss <= misses_allowed(RUNS, alpha), miss


def test_clt_under_covers_an_infinite_variance_integrand(dev):
    """The CLT's interval needs a finite variance; (1 - x)^-0.8 has none, the pilot's
    sample variance is too small most of the time, and coverage falls far below 95 %.
    Shown, not hidden: this is the known failure of the criterion."""
    alpha = 0.05
    miss, _ = _coverage("clt", "random", "none", HEAVY, 0.2, alpha)
    # Many more misses than a 95 % criterion could show (p < 1e-3 under the nominal).
    assert miss > misses_allowed(RUNS, alpha), miss


# ---- mc_guaranteed's sample size -------------------------------------------------------
def test_guaranteed_sample_size_is_the_least_meeting_the_bounds():
    r, a, k = 0.05, 0.005, 2.0
    n = guaranteed_n(r, a, k)
    assert n <= math.ceil(1 / (a * r * r))          # never above Chebyshev's
    assert guaranteed_halfwidth(n, a, k) <= r * (1 + 1e-9)
    assert guaranteed_halfwidth(n - 2, a, k) > r


def test_pilot_for_kurtosis_inverts_the_kurtosis_bound():
    n = pilot_for_kurtosis(3.0, 0.005, 1.2)
    assert kurtosis_bound(n, 0.005, 1.2) >= 3.0 > kurtosis_bound(n - 1, 0.005, 1.2)


def test_mc_guaranteed_with_a_kurtosis_bound_grows_the_pilot(dev):
    r = mcqcl.integrate(GAUSS, "random", d=2, abs_tol=2e-2, criterion="mc_guaranteed",
                        kurtosis_max=4.0, device=dev)
    assert r.history[0].n == pilot_for_kurtosis(4.0, 0.005, 1.2) > 1024


# ---- stopping and results --------------------------------------------------------------
def test_relative_tolerance_and_the_combined_rule(dev):
    r = mcqcl.integrate(GAUSS, "random", d=2, rel_tol=1e-2, criterion="clt", device=dev)
    assert r.tolerance == pytest.approx(1e-2 * abs(r.estimate))
    both = mcqcl.integrate(GAUSS, "random", d=2, abs_tol=1e-1, rel_tol=1e-2,
                           criterion="clt", device=dev)
    assert both.tolerance == 1e-1    # the looser of the two
    assert both.n < r.n


def test_clt_reaching_n_max_says_so(dev):
    r = mcqcl.integrate(GAUSS, "random", d=2, abs_tol=1e-6, criterion="clt",
                        n_max=20000, device=dev)
    assert r.stopped_by == "n_max" and r.n == 20000 and r.bound > 1e-6


def test_result_is_a_frozen_record(dev):
    r = mcqcl.integrate(GAUSS, "sobol", d=2, abs_tol=1e-3, randomize="owen", device=dev)
    assert r.criterion == "rqmc_t" and r.exact == pytest.approx(0.5577462853510334)
    with pytest.raises(AttributeError):
        r.n = 1


def test_non_finite_value_names_the_integrand(dev):
    spec = {"name": "logshift", "expr": "log(x[0] - 0.5)"}
    with pytest.raises(McqclValueError, match="integrand 'logshift'.*non-finite"):
        mcqcl.integrate(spec, "random", d=2, abs_tol=1e-2, device=dev)


# ---- bad input -----------------------------------------------------------------------
@pytest.mark.parametrize("kw,match", [
    ({}, "abs_tol, rel_tol: give at least one"),
    ({"abs_tol": 0.0}, "abs_tol: expected a finite number > 0"),
    ({"abs_tol": -1e-3}, "abs_tol: expected a finite number > 0"),
    ({"abs_tol": float("nan")}, "abs_tol: expected a finite number > 0"),
    ({"rel_tol": float("inf")}, "rel_tol: expected a finite number > 0"),
    ({"abs_tol": 1e-2, "n_init": 4096, "n_max": 2048}, "n_max: must be at least"),
    ({"abs_tol": 1e-2, "n_init": 1024, "n_max": 1500}, "n_max: clt takes a pilot"),
    ({"abs_tol": 1e-2, "criterion": "mc_guaranteed", "kurtosis_max": 10.0,
      "n_max": 20000}, "n_max: the pilot for kurtosis_max 10 needs"),
    ({"abs_tol": 1e-2, "criterion": "nope"}, "criterion: unknown criterion 'nope'; "
                                              "choose one of clt, mc_guaranteed, rqmc_t"),
    ({"abs_tol": 1e-2, "alpha": 1.5}, "alpha: expected a number in"),
    ({"abs_tol": 1e-2, "inflate": 0.5}, "inflate: expected a finite number >= 1"),
    ({"abs_tol": 1e-2, "kurtosis_max": 3.0}, "kurtosis_max: applies to criterion "
                                             "mc_guaranteed only"),
])
def test_bad_arguments(kw, match):
    with pytest.raises(McqclValueError, match=match):
        mcqcl.integrate(GAUSS, "random", d=2, **kw)


@pytest.mark.parametrize("sampler,randomize,criterion,match", [
    ("sobol", "none", "rqmc_t", "rqmc_t needs independent randomizations.*choose "
                                "randomize one of shift, owen, lms"),
    ("halton", "faure", "rqmc_t", "rqmc_t needs independent randomizations"),
    ("sobol", "owen", "clt", "clt assumes iid samples.*choose one of rqmc_t"),
    ("lattice", "shift", "mc_guaranteed", "mc_guaranteed assumes iid"),
    ("jittered", "none", "clt", "fixed-size design.*extensible sampler: random"),
])
def test_criterion_that_does_not_apply(sampler, randomize, criterion, match):
    with pytest.raises(McqclValueError, match=match):
        mcqcl.integrate(GAUSS, sampler, d=2, abs_tol=1e-3, criterion=criterion,
                        randomize=randomize)


def test_rqmc_t_needs_power_of_two_n_init_and_two_replications():
    with pytest.raises(McqclValueError, match="n_init: rqmc_t doubles N"):
        mcqcl.integrate(GAUSS, "sobol", d=2, abs_tol=1e-3, randomize="owen", n_init=300)
    with pytest.raises(McqclValueError, match="replications: expected an integer >= 2"):
        mcqcl.integrate(GAUSS, "sobol", d=2, abs_tol=1e-3, randomize="owen",
                        replications=1)


# ---- studies: the tolerances key -------------------------------------------------------
from mcqcl.study.config import TOLERANCE_CRITERIA, parse_study  # noqa: E402
from mcqcl.errors import StudyError  # noqa: E402
from mcqcl.integrate import CRITERIA  # noqa: E402

BASE = {"name": "tol", "seed": 3, "trials": 2, "n": [1024], "dims": [2],
        "samplers": ["random", {"name": "sobol", "randomize": "owen"}, "sobol"],
        "integrands": [GAUSS]}


def test_config_criteria_are_integrate_criteria():
    assert TOLERANCE_CRITERIA == CRITERIA


@pytest.mark.parametrize("extra,match", [
    ({"tolerances": {"absolute": [-1.0]}}, r"tolerances.absolute: expected a list of "
                                           r"finite numbers > 0"),
    ({"tolerances": {"relative": [float("nan")]}}, "tolerances.relative"),
    ({"tolerances": {}}, "tolerances: give at least one tolerance"),
    ({"tolerances": {"absolute": [1e-2], "oops": 1}}, "tolerances.oops: unknown key"),
    ({"tolerances": {"absolute": [1e-2], "criteria": ["fft"]}},
     "tolerances.criteria: expected a non-empty list of clt, mc_guaranteed, rqmc_t"),
    ({"tolerances": [1e-2]}, "tolerances: expected a mapping"),
    ({"replications_of_run": 5}, "replications_of_run: only with 'tolerances'"),
    ({"tolerances": {"absolute": [1e-2]}, "replications_of_run": 0}, "replications_of_run"),
])
def test_bad_tolerance_keys(extra, match):
    with pytest.raises(StudyError, match=match):
        parse_study(dict(BASE, **extra))


def test_yaml_text_tolerances_are_numbers():
    s = parse_study(dict(BASE, tolerances={"absolute": "1e-3", "relative": ["1e-2"]}))
    assert s.tolerances["absolute"] == [1e-3] and s.tolerances["relative"] == [1e-2]


def test_study_writes_tolerance_tables(dev, tmp_path):
    import pandas as pd

    study = dict(BASE, tolerances={"absolute": [1e-2], "relative": [2e-2],
                                   "replications": 4}, replications_of_run=3)
    out = mcqcl.run_study(study, tmp_path / "out", device=dev, quiet=True,
                          make_plots=False)
    t = pd.read_csv(out / "tolerance.csv")
    got = set(zip(t["sampler"], t["criterion"], t["tolerance_kind"]))
    assert got == {("random", "clt", "absolute"), ("random", "clt", "relative"),
                   ("random", "mc_guaranteed", "absolute"),
                   ("random", "mc_guaranteed", "relative"), ("random", "rqmc_t", "absolute"),
                   ("random", "rqmc_t", "relative"), ("sobol", "rqmc_t", "absolute"),
                   ("sobol", "rqmc_t", "relative")}
    assert set(t[t["sampler"] == "sobol"]["randomize"]) == {"owen"}   # not the deterministic
    np.testing.assert_allclose(t["error"], t["estimate"] - t["exact"])
    rel = t["tolerance_kind"] == "relative"
    np.testing.assert_allclose(t.loc[rel, "target"], t.loc[rel, "tolerance"]
                               * t.loc[rel, "exact"].abs())
    assert (t["covered"] == (t["error"].abs() <= t["target"])).all()
    # runs are independent randomizations: distinct estimates
    for _, g in t.groupby(["sampler", "criterion", "tolerance_kind"]):
        assert g["run"].tolist() == [0, 1, 2] and g["estimate"].nunique() == 3
    s = pd.read_csv(out / "tolerance_summary.csv")
    assert len(s) == 8 and (s["runs"] == 3).all()
    m = t.groupby(["sampler", "criterion", "tolerance_kind"])["covered"].mean()
    for _, r in s.iterrows():
        assert r["coverage"] == m[(r["sampler"], r["criterion"], r["tolerance_kind"])]
        assert r["coverage_low"] <= r["coverage"] <= r["coverage_high"]
    skipped = pd.read_csv(out / "tolerance_skipped.csv")
    assert "rqmc_t does not apply to sobol with randomize none (deterministic)" in set(
        skipped["reason"])
    assert "## Integration to a tolerance" in (out / "report.md").read_text()
    from mcqcl.report.tolerance import write_tolerance_plots

    paths = write_tolerance_plots(s, tmp_path / "plots")
    assert [p.name for p in paths] == ["tolerance_coverage.png",
                                       "tolerance_seconds_genz_gaussian_d2.png"]
    assert all(p.stat().st_size > 1000 for p in paths)


def test_coverage_interval_is_clopper_pearson():
    from mcqcl.analysis.tolerance import coverage_interval

    lo, hi = coverage_interval(190, 200)
    # the defining tail probabilities of the exact interval
    assert stats.binom.sf(189, 200, lo) == pytest.approx(0.025, rel=1e-6)
    assert stats.binom.cdf(190, 200, hi) == pytest.approx(0.025, rel=1e-6)
    assert coverage_interval(200, 200)[1] == 1.0 and coverage_interval(0, 200)[0] == 0.0


# ---- composed integrands ---------------------------------------------------------------
def test_clt_on_a_composed_estimator_integrand(dev):
    """The f^2 channel wraps generated estimator code too (antithetic on the cube)."""
    spec = dict(GAUSS, estimator="antithetic")
    r = mcqcl.integrate(spec, "random", d=2, abs_tol=5e-3, criterion="clt", seed=4,
                        device=dev)
    assert r.stopped_by == "tolerance" and abs(r.error) < 5e-3
    # the pilot's estimate is the estimator's own mean over the same points
    df = mcqcl.estimate(spec, "random", d=2, n=1024, seed=4, device=dev)
    assert r.history[0].estimate == pytest.approx(df["estimate"].iloc[0], rel=1e-14)


def test_multi_channel_estimator_takes_rqmc_t_not_clt(dev):
    cv = dict(GAUSS, estimator={"type": "control_variate",
                                "g": {"expr": "x[0]", "exact": 0.5}})
    with pytest.raises(McqclValueError, match="one-channel integrand.*use criterion rqmc_t"):
        mcqcl.integrate(cv, "random", d=2, abs_tol=1e-3, criterion="clt", device=dev)
    r = mcqcl.integrate(cv, "sobol", d=2, abs_tol=1e-4, criterion="rqmc_t",
                        randomize="owen", device=dev)
    assert r.stopped_by == "tolerance" and abs(r.error) < 1e-4


def test_guaranteed_n_matches_qmcpy_where_installed():
    """QMCPy's CubMCG._nchebe (an optional cross-check: QMCPy is no dependency)."""
    qp = pytest.importorskip("qmcpy")
    sc = qp.CubMCG(qp.CustomFun(qp.Uniform(qp.IIDStdUniform(2, seed=1)),
                                lambda x: x.sum(-1)), abs_tol=1e-2)
    alpha_mu = 1 - (1 - 0.01) / (1 - 0.005)
    for r in (0.3, 0.05, 0.01, 0.002):
        n_q, _ = sc._nchebe(r, alpha_mu, sc.kurtmax, 2 ** 40, 1.0)
        assert guaranteed_n(r, alpha_mu, sc.kurtmax) == int(n_q)
    assert kurtosis_bound(1024, 0.005, 1.2) == pytest.approx(sc.kurtmax, rel=1e-15)


def test_study_skips_criteria_a_multi_channel_estimator_cannot_take(dev, tmp_path):
    import pandas as pd

    cv = dict(GAUSS, estimator={"type": "control_variate",
                                "g": {"expr": "x[0]", "exact": 0.5}})
    study = dict(BASE, samplers=["random"], integrands=[cv],
                 tolerances={"absolute": [2e-2], "replications": 4}, replications_of_run=2)
    out = mcqcl.run_study(study, tmp_path / "out", device=dev, quiet=True,
                          make_plots=False)
    t = pd.read_csv(out / "tolerance.csv")
    assert set(t["criterion"]) == {"rqmc_t"} and (t["stopped_by"] == "tolerance").all()
    k = pd.read_csv(out / "tolerance_skipped.csv")
    assert set(k["criterion"]) == {"clt", "mc_guaranteed"}
    assert all("one-channel integrand" in r for r in k["reason"])


@pytest.mark.parametrize("sampler,randomize,criterion", [
    ("random", "none", "clt"), ("random", "none", "mc_guaranteed"),
    ("lattice", "shift", "rqmc_t"), ("lattice", "shift", "fourier_cone"),
    ("sobol", "lms", "walsh_cone")])
def test_prepare_programs_builds_what_integrate_runs(dev, sampler, randomize, criterion):
    # the tolerance study calls it before a cell's first run, so that no run's seconds
    # hold a compile: integrate afterwards builds nothing more
    from mcqcl.device import Device
    from mcqcl.integrate import integrate, prepare_programs

    fresh = Device(dev.context, dev.queue)   # an empty program memo
    spec = {"name": "genz_gaussian", "a": 2.0, "u": 0.5}
    prepare_programs(spec, sampler, d=2, criterion=criterion, randomize=randomize,
                     device=fresh)
    built = fresh.builds
    assert built >= 1
    integrate(spec, sampler, d=2, criterion=criterion, randomize=randomize,
              abs_tol=1e-3, device=fresh)
    assert fresh.builds == built
