"""The cone-of-functions criteria (fourier_cone, walsh_cone): the value pass, the
transforms against NumPy oracles, the stopping rule against QMCPy's on the same values,
coverage where the theory guarantees it and under-coverage outside the cone."""
import math

import numpy as np
import pytest
import scipy.linalg

import mcqcl
from mcqcl import cone, engine
from mcqcl.catalog import genz
from mcqcl.errors import McqclValueError
from mcqcl.catalog.integrands import resolve_integrand
from mcqcl.integrate import CONE_CRITERIA

GAUSS = {"name": "genz_gaussian", "a": 2.0, "u": 0.5}
SPIKE = {"name": "genz_gaussian", "a": 200.0, "u": [0.3, 0.7]}
"""A peak of width ~0.004 at (0.3, 0.7), integral pi / 200^2 = 7.9e-5: 1024 points of
a lattice or net (spacing ~0.03) mostly miss it, so the first coefficients look like
those of a function near 0 -- outside the cone the criteria assume."""
CONE_CELLS = [("fourier_cone", "lattice", "shift"), ("fourier_cone", "lattice", "shift_baker"),
              ("walsh_cone", "sobol", "shift"), ("walsh_cone", "sobol", "lms")]


# ---- the value pass ------------------------------------------------------------------
@pytest.mark.parametrize("sampler,randomize", [("sobol", "lms"), ("lattice", "shift_baker"),
                                               ("random", "none"), ("halton", "owen")])
def test_values_are_the_integrand_at_the_points(dev, sampler, randomize):
    d = 3
    f = resolve_integrand(GAUSS, d)
    v = engine.run_values(dev, sampler, randomize, f, d, 0, 8192, 2, 7)
    a, u = genz.broadcast_params("genz_gaussian", d, 2.0, 0.5)
    for t in range(2):
        x = mcqcl.points(sampler, 8192, d, randomize=randomize, seed=7, trial=t, device=dev)
        np.testing.assert_allclose(v[t], genz.evaluate("genz_gaussian", x, a, u),
                                   rtol=1e-14, atol=0)
    # what the estimation kernel sums
    ref = engine.run_pass(dev, sampler, randomize, f, d, 8192, 2, 7).sums
    np.testing.assert_allclose(v.sum(axis=1), ref[8192], rtol=1e-13)


@pytest.mark.parametrize("sampler,randomize", [("sobol", "shift"), ("lattice", "shift")])
def test_values_continue_the_stream_at_a_start_offset(dev, sampler, randomize):
    f = resolve_integrand(GAUSS, 2)
    whole = engine.run_values(dev, sampler, randomize, f, 2, 0, 1 << 14, 1, 5, trial_first=3)
    for start, n in ((256, 256), (4096, 4096), (8192, 8192), (1000, 24)):
        part = engine.run_values(dev, sampler, randomize, f, 2, start, n, 1, 5,
                                 trial_first=3)
        np.testing.assert_array_equal(part[0], whole[0, start:start + n])


def test_value_stream_evaluates_each_index_once(dev):
    f = resolve_integrand(GAUSS, 2)
    vs = cone.ValueStream(dev, "lattice", "shift", f, 2, 9, 0)
    for n in (1024, 2048, 4096, 8192):
        vs.extend(n)
    assert vs.samples == 8192
    np.testing.assert_array_equal(
        vs.extend(8192), engine.run_values(dev, "lattice", "shift", f, 2, 0, 8192, 1, 9)[0])


def test_value_pass_refuses_a_multi_channel_integrand(dev):
    cv = dict(GAUSS, estimator={"type": "control_variate",
                                "g": {"expr": "x[0]", "exact": 0.5}})
    with pytest.raises(McqclValueError, match="one-channel integrand.*use criterion rqmc_t"):
        mcqcl.integrate(cv, "sobol", d=2, abs_tol=1e-3, criterion="walsh_cone",
                        randomize="lms", device=dev)


# ---- the transforms, against NumPy oracles -------------------------------------------
def test_walsh_coefficients_equal_the_hadamard_matrix_product():
    rng = np.random.default_rng(1)
    for m in (0, 1, 3, 8):
        y = rng.standard_normal(1 << m)
        np.testing.assert_allclose(cone.walsh_coefficients(y),
                                   scipy.linalg.hadamard(1 << m) @ y / (1 << m),
                                   rtol=1e-12, atol=1e-15)


def test_fourier_magnitudes_equal_the_dft_sum():
    rng = np.random.default_rng(2)
    for m in (1, 3, 9):
        n = 1 << m
        y = rng.standard_normal(n)
        j, k = np.meshgrid(np.arange(n), np.arange(n))
        dft = np.exp(-2j * np.pi * j * k / n) @ y / n
        np.testing.assert_allclose(cone.fourier_magnitudes(y), np.abs(dft), rtol=1e-10,
                                   atol=1e-14)


def test_orderings_put_points_in_natural_order(dev):
    """Gray-code Sobol positions -> the net's natural order (x_(i xor j) = x_i xor x_j
    for the unrandomized net); radical-inverse lattice positions -> x_j = j z / n."""
    n, d = 1024, 3
    x = mcqcl.points("sobol", n, d, device=dev)
    nat = np.stack([cone.gray_to_natural(x[:, j]) for j in range(d)], axis=1)
    bits = (nat * 2.0 ** 30).astype(np.int64)
    for i, j in ((3, 5), (17, 600), (1023, 512)):
        np.testing.assert_array_equal(bits[i ^ j], bits[i] ^ bits[j])
    lat = mcqcl.points("lattice", n, d, device=dev)
    nat = np.stack([cone.bit_reversed_to_natural(lat[:, j]) for j in range(d)], axis=1)
    step = nat[1]
    expect = (np.arange(n)[:, None] * step[None, :]) % 1.0
    np.testing.assert_allclose(nat, expect, atol=1e-9)


def test_update_map_orders_each_period_by_magnitude():
    """After the map update, in every pair of positions (k, k + 2^l) compared at level
    l = 1 (the last one), the first holds the larger magnitude."""
    rng = np.random.default_rng(3)
    mag = rng.random(64)
    kmap = np.arange(64)
    cone.update_map(kmap, mag, 5, 0)
    assert sorted(kmap) == list(range(64))      # a permutation
    assert mag[kmap[1]] >= mag[kmap[3]]


# ---- against QMCPy, fed the same values ----------------------------------------------
def _qmcpy_on_values(qp, kind, vals, d, tol, n_limit):
    """QMCPy's CubQMCLatticeG / CubQMCNetG on mcqcl's values: the integrand ignores its
    points and hands out the next values, in QMCPy's natural order (the lattice's
    radical-inverse order is mcqcl's stream order; the net's is the Gray-code order
    undone)."""
    import warnings

    y = vals if kind == "fourier" else cone.gray_to_natural(vals)
    at = [0]

    def g(x):
        a = at[0]
        at[0] = a + x.shape[0]
        return y[a:at[0]].copy()

    if kind == "fourier":
        f = qp.CustomFun(qp.Uniform(qp.Lattice(d, seed=1)), g)
        sc = qp.CubQMCLatticeG(f, abs_tol=tol, n_init=1024, n_limit=n_limit,
                               ptransform="none")
    else:
        f = qp.CustomFun(qp.Uniform(qp.DigitalNetB2(d, seed=1)), g)
        sc = qp.CubQMCNetG(f, abs_tol=tol, n_init=1024, n_limit=n_limit)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol, data = sc.integrate()
    return float(sol), int(data.n_total), float(np.asarray(data.comb_bound_diff)) / 2


@pytest.mark.parametrize("criterion,sampler,randomize", CONE_CELLS)
def test_same_n_as_qmcpy_on_the_same_values(dev, criterion, sampler, randomize):
    qp = pytest.importorskip("qmcpy")
    kind = CONE_CRITERIA[criterion]
    n_limit = 1 << 18
    for spec, d in ((GAUSS, 2), ({"name": "genz_continuous", "a": 1.0, "u": 0.5}, 8),
                    ({"name": "genz_oscillatory", "a": 1.0, "u": 0.5}, 8)):
        f = resolve_integrand(spec, d)
        vals = cone.ValueStream(dev, sampler, randomize, f, d, 4, 0).extend(n_limit)
        for tol in (1e-3, 1e-5, 1e-6):
            r = mcqcl.integrate(spec, sampler, d=d, abs_tol=tol, criterion=criterion,
                                randomize=randomize, seed=4, n_max=n_limit, device=dev)
            est, n, bound = _qmcpy_on_values(qp, kind, vals, d, tol, n_limit)
            assert r.n == n, (spec["name"], d, tol)
            assert r.estimate == pytest.approx(est, rel=1e-13, abs=1e-15)
            assert r.bound == pytest.approx(bound, rel=1e-8)


# ---- coverage -------------------------------------------------------------------------
@pytest.mark.parametrize("criterion,sampler,randomize", CONE_CELLS)
def test_bound_covers_a_smooth_integrand(dev, criterion, sampler, randomize):
    """A smooth integrand: every run meets the tolerance (the claim is deterministic,
    alpha 0). The claimed bound itself holds in every run on the lattice and the
    shifted net; with LMS a few runs' errors exceed the bound (still below the
    tolerance): measured 2 and 1 of 200 runs at 1e-3 and 1e-5, error / bound up to 1.9,
    so for those randomizations the Gaussian is not inside the cone fudge = 5 defines."""
    tol = 1e-5
    over = 0
    for i in range(100):
        r = mcqcl.integrate(GAUSS, sampler, d=2, abs_tol=tol, criterion=criterion,
                            randomize=randomize, seed=1000 + i, device=dev)
        assert r.stopped_by == "tolerance" and r.bound <= tol and r.alpha == 0.0
        assert abs(r.error) <= tol, (i, r.error)
        over += abs(r.error) > r.bound
    assert over <= (5 if randomize == "lms" else 0), over


@pytest.mark.parametrize("criterion,sampler,randomize", CONE_CELLS)
def test_a_spike_outside_the_cone_under_covers(dev, criterion, sampler, randomize):
    """Shown, not hidden: the spike's first coefficients say 'nearly constant', the
    criterion stops at n_init claiming a bound below the tolerance, and the error is
    the missed peak. Most runs miss (measured: 80-95 % of 200 runs)."""
    tol, runs = 1e-5, 60
    exact = math.pi / 200.0 ** 2
    misses = 0
    for i in range(runs):
        r = mcqcl.integrate(SPIKE, sampler, d=2, abs_tol=tol, criterion=criterion,
                            randomize=randomize, seed=1000 + i, device=dev)
        assert r.exact == pytest.approx(exact, rel=1e-9)
        assert r.stopped_by == "tolerance"          # it claims success ...
        misses += abs(r.error) > tol                # ... and is wrong
    assert misses > runs // 2, misses


# ---- arguments -------------------------------------------------------------------------
@pytest.mark.parametrize("kw,match", [
    ({"n_init": 128}, "n_init: walsh_cone doubles N from n_init, which must be a power "
                      "of two >= 256"),
    ({"n_init": 1000}, "power of two >= 256"),
    ({"n_max": 1 << 26}, "n_max: walsh_cone keeps every function value.*choose n_max <= "
                         "33554432"),
    ({"inflate": 1.2}, "inflate: applies to criteria clt, mc_guaranteed and rqmc_t; "
                       "walsh_cone takes fudge"),
    ({"fudge": 0.0}, "fudge: expected a finite number > 0"),
    ({"n_max": 512}, "n_max: must be at least n_init"),
])
def test_cone_arguments(kw, match):
    with pytest.raises(McqclValueError, match=match):
        mcqcl.integrate(GAUSS, "sobol", d=2, abs_tol=1e-3, criterion="walsh_cone",
                        randomize="lms", **kw)


def test_fudge_applies_to_cone_criteria_only():
    with pytest.raises(McqclValueError, match="fudge: applies to criteria fourier_cone "
                                              "and walsh_cone only, not rqmc_t"):
        mcqcl.integrate(GAUSS, "sobol", d=2, abs_tol=1e-3, randomize="lms", fudge=3.0)


def test_a_larger_fudge_never_stops_sooner(dev):
    a = mcqcl.integrate(GAUSS, "lattice", d=2, abs_tol=1e-6, criterion="fourier_cone",
                        randomize="shift", seed=2, device=dev)
    b = mcqcl.integrate(GAUSS, "lattice", d=2, abs_tol=1e-6, criterion="fourier_cone",
                        randomize="shift", seed=2, fudge=50.0, device=dev)
    assert b.n >= a.n and b.history[0].bound == pytest.approx(10 * a.history[0].bound)


def test_reaching_n_max_says_so(dev):
    r = mcqcl.integrate(GAUSS, "sobol", d=2, abs_tol=1e-12, criterion="walsh_cone",
                        randomize="lms", n_max=8192, device=dev)
    assert r.stopped_by == "n_max" and r.n == 8192 and r.bound > 1e-12
    assert [s.n for s in r.history] == [1024, 2048, 4096, 8192]


def test_non_finite_value_names_the_integrand(dev):
    spec = {"name": "logshift", "expr": "log(x[0] - 0.5)"}
    with pytest.raises(McqclValueError, match="integrand 'logshift'.*non-finite"):
        mcqcl.integrate(spec, "lattice", d=2, abs_tol=1e-2, criterion="fourier_cone",
                        randomize="shift", device=dev)


# ---- a criterion that does not apply ---------------------------------------------------
@pytest.mark.parametrize("sampler,randomize,criterion,match", [
    ("lattice", "shift", "walsh_cone",
     r"criterion: walsh_cone reads the discrete Walsh coefficients of a digital net.*needs "
     r"sampler 'sobol' with randomize one of shift, lms; 'lattice' is not that point set\. "
     r"For 'lattice' with randomize 'shift' choose one of rqmc_t, fourier_cone"),
    ("halton", "owen", "fourier_cone",
     r"criterion: fourier_cone reads the discrete Fourier coefficients of a rank-1 "
     r"lattice.*needs sampler 'lattice' with randomize one of shift, shift_baker; 'halton' "
     r"is not that point set\. For 'halton' with randomize 'owen' choose one of rqmc_t$"),
    ("sobol", "owen", "walsh_cone", r"randomize 'owen' is a nested scramble, not linear"),
    ("lattice", "none", "fourier_cone", r"randomize 'none' is deterministic.*choose one of "
                                        r"\(none: randomize it\)"),
    ("sobol", "none", "rqmc_t", r"rqmc_t needs independent randomizations"),
])
def test_cone_criterion_that_does_not_apply(sampler, randomize, criterion, match):
    with pytest.raises(McqclValueError, match=match):
        mcqcl.integrate(GAUSS, sampler, d=2, abs_tol=1e-3, criterion=criterion,
                        randomize=randomize)


STUDY = {"name": "cone", "seed": 3, "trials": 2, "n": [1024], "dims": [2],
         "samplers": [{"name": "lattice", "randomize": "shift"}, "sobol"],
         "integrands": [GAUSS]}


@pytest.mark.parametrize("criteria,match", [
    (["rqmc_t", "walsh_cone"], r"tolerances.criteria\[1\]: 'walsh_cone' applies to none of "
                               r"this study's samplers \(it needs sampler sobol with "
                               r"randomize one of shift, lms\); samplers here: "
                               r"lattice/shift, sobol/none; choose from rqmc_t, "
                               r"fourier_cone"),
    (["clt"], r"tolerances.criteria\[0\]: 'clt' applies to none.*iid points"),
])
def test_study_criterion_that_applies_to_no_cell(criteria, match):
    from mcqcl.study.config import parse_study
    from mcqcl.errors import StudyError

    with pytest.raises(StudyError, match=match):
        parse_study(dict(STUDY, tolerances={"absolute": [1e-3], "criteria": criteria}))


def test_cli_refuses_it_with_exit_2_and_writes_nothing(tmp_path, capsys):
    import yaml

    from mcqcl import cli
    from mcqcl.errors import EXIT_USAGE

    study = dict(STUDY, tolerances={"absolute": [1e-3], "criteria": ["walsh_cone"]})
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == EXIT_USAGE
    assert "tolerances.criteria[0]: 'walsh_cone' applies to none" in capsys.readouterr().err
    assert not out.exists()


def test_default_criteria_run_the_cone_criteria_where_they_apply(dev, tmp_path):
    import pandas as pd

    study = dict(STUDY, samplers=[{"name": "lattice", "randomize": "shift"},
                                  {"name": "sobol", "randomize": "lms"},
                                  {"name": "sobol", "randomize": "owen"}],
                 tolerances={"absolute": [1e-4]}, replications_of_run=3)
    out = mcqcl.run_study(study, tmp_path / "out", device=dev, quiet=True,
                          make_plots=False)
    t = pd.read_csv(out / "tolerance.csv")
    got = set(zip(t["sampler"], t["randomize"], t["criterion"]))
    assert got == {("lattice", "shift", "rqmc_t"), ("lattice", "shift", "fourier_cone"),
                   ("sobol", "lms", "rqmc_t"), ("sobol", "lms", "walsh_cone"),
                   ("sobol", "owen", "rqmc_t")}
    cone_rows = t[t["criterion"].str.endswith("_cone")]
    assert (cone_rows["alpha"] == 0).all() and cone_rows["covered"].all()
    s = pd.read_csv(out / "tolerance_summary.csv")
    assert (s.loc[s["criterion"].str.endswith("_cone"), "nominal"] == 1.0).all()
