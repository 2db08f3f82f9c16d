"""Estimators (mcqcl/catalog/estimators.py): each against a NumPy oracle on the same points,
unbiasedness at a fixed seed, the zero-variance case, the control-variate variance ratio,
and the errors a user sees."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import mcqcl
from mcqcl import engine
from mcqcl.catalog import estimators
from mcqcl.errors import McqclError
from mcqcl.catalog.integrands import resolve_integrand

SEED = 11
HEMI_Z2 = {"name": "z2", "expr": "x[2] * x[2]", "domain": "hemisphere",
           "exact": 2 * math.pi / 3}
COS = {"name": "cos", "expr": "x[2]", "domain": "hemisphere", "exact": math.pi}
EXP2 = {"name": "exp2", "expr": "exp(x[0] + x[1])", "exact": (math.e - 1) ** 2}
CV_G = {"expr": "1.0 + x[0] + x[1]", "exact": 2.0}


# ---- NumPy oracles of the warps --------------------------------------------------------
def concentric(u0, u1):
    a, b = 2 * u0 - 1, 2 * u1 - 1
    xm = np.abs(a) > np.abs(b)
    r = np.where(xm, a, b)
    other = np.where(xm, b, a)
    ratio = other / np.where(r == 0, 1.0, r)
    t = np.where(xm, 0.25 * ratio, 0.5 - 0.25 * ratio) * np.pi
    return r * np.cos(t), r * np.sin(t)


def cosine_hemisphere(u):
    x, y = concentric(u[:, 0], u[:, 1])
    z = np.sqrt(np.maximum(0.0, 1 - x * x - y * y))
    return np.stack([x, y, z], 1), z / np.pi


def uniform_hemisphere(u):
    z = u[:, 0]
    s = np.sqrt(np.maximum(0.0, (1 - z) * (1 + z)))
    phi = 2 * np.pi * u[:, 1]
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], 1), np.full(len(u), 0.5 / np.pi)


def pts(n, D, trial=0, sampler="sobol", randomize="owen"):
    return mcqcl.points(sampler, n, D, randomize=randomize, seed=SEED, trial=trial)


def est(spec, estimator, d, n, sampler="sobol", randomize="owen", trials=1, **kw):
    return mcqcl.estimate(spec, sampler, d=d, n=n, trials=trials, randomize=randomize,
                          seed=SEED, estimator=estimator, **kw)


N = 4096


def test_importance_sampling_matches_numpy():
    u = pts(N, 2)
    y, p = cosine_hemisphere(u)
    want = np.mean(y[:, 2] ** 2 / p)
    got = est(HEMI_Z2, {"type": "is", "warp": "cosine_hemisphere"}, 2, N).estimate[0]
    assert got == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("heuristic", ["balance", "power"])
def test_multi_sample_mis_matches_numpy(heuristic):
    beta = 1 if heuristic == "balance" else 2

    def w(a, b):
        return a ** beta / (a ** beta + b ** beta)

    e = {"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"],
         "heuristic": heuristic}
    f = resolve_integrand(dict(HEMI_Z2, estimator=e), 2)
    assert f.dim == 4
    u = pts(N, 4)                   # strategy 0: u[0:2], strategy 1: u[2:4]
    y0, p00 = cosine_hemisphere(u[:, 0:2])
    y1, p11 = uniform_hemisphere(u[:, 2:4])
    p01, p10 = np.full(N, 0.5 / np.pi), y1[:, 2] / np.pi
    f0, f1 = y0[:, 2] ** 2, y1[:, 2] ** 2
    want = np.mean(f0 * w(p00, p01) / p00 + f1 * w(p11, p10) / p11)
    got = est(HEMI_Z2, e, 2, N).estimate[0]
    assert got == pytest.approx(want, rel=1e-12)


def test_one_sample_mis_matches_numpy():
    e = {"type": "mis", "strategies": ["cosine_hemisphere",
                                       {"warp": "uniform_hemisphere", "count": 3}],
         "mode": "one_sample"}
    u = pts(N, 3)
    c = np.array([0.25, 0.75])
    yc, pc = cosine_hemisphere(u[:, :2])
    yu, pu = uniform_hemisphere(u[:, :2])
    pick_u = u[:, 2] >= 0.25
    y = np.where(pick_u[:, None], yu, yc)
    q_cos = c[0] * np.where(pick_u, y[:, 2] / np.pi, pc)
    q_uni = c[1] * np.full(N, 0.5 / np.pi)
    want = np.mean(y[:, 2] ** 2 / (q_cos + q_uni))      # balance: f / sum_k c_k p_k
    got = est(HEMI_Z2, e, 2, N).estimate[0]
    assert got == pytest.approx(want, rel=1e-12)


def test_antithetic_matches_numpy():
    u = pts(N, 2)
    v = np.minimum(1 - u, 1 - 2.0 ** -53)
    want = np.mean(0.5 * (np.exp(u.sum(1)) + np.exp(v.sum(1))))
    got = est(EXP2, "antithetic", 2, N).estimate[0]
    assert got == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("coefficient", ["optimal", "cross", 0.7])
def test_control_variate_matches_numpy(coefficient):
    trials = 4
    df = est(EXP2, {"type": "control_variate", "g": CV_G, "coefficient": coefficient}, 2,
             N, trials=trials)
    a = np.stack([np.exp(pts(N, 2, t).sum(1)) for t in range(trials)])
    b = np.stack([1 + pts(N, 2, t).sum(1) - 2.0 for t in range(trials)])
    if coefficient == "optimal":
        beta = [np.cov(a[t], b[t], ddof=0)[0, 1] / np.var(b[t]) for t in range(trials)]
    elif coefficient == "cross":
        beta = []
        for t in range(trials):
            aa, bb = np.delete(a, t, 0).ravel(), np.delete(b, t, 0).ravel()
            beta.append(np.cov(aa, bb, ddof=0)[0, 1] / np.var(bb))
    else:
        beta = [coefficient] * trials
    want = [a[t].mean() - beta[t] * b[t].mean() for t in range(trials)]
    np.testing.assert_allclose(df.estimate.to_numpy(), want, rtol=1e-12)


def test_cube_warps_match_numpy():
    u = pts(N, 2)
    a = -0.3
    x = u ** (1 / (a + 1))
    p = np.prod((a + 1) * x ** a, axis=1)
    want = np.mean(np.exp(x.sum(1)) / p)
    got = est(EXP2, {"type": "is", "warp": "power", "exponent": a}, 2, N).estimate[0]
    assert got == pytest.approx(want, rel=1e-12)
    w = np.array([1.0, 2.0, 3.0, 2.0])
    cdf = np.concatenate([[0], np.cumsum(w) / w.sum()])
    b = np.searchsorted(cdf, u, side="right") - 1
    x = (b + (u - cdf[b]) / (cdf[b + 1] - cdf[b])) / 4
    p = np.prod((cdf[b + 1] - cdf[b]) * 4, axis=1)
    want = np.mean(np.exp(x.sum(1)) / p)
    got = est(EXP2, {"type": "is", "warp": "tabulated", "weights": w.tolist()}, 2,
              N).estimate[0]
    assert got == pytest.approx(want, rel=1e-12)


def test_half_line_exponential_matches_numpy():
    spec = {"expr": "x[0] * exp(-x[0])", "domain": "half_line", "exact": 1.0}
    u = pts(N, 1)
    t = -np.log1p(-u[:, 0]) / 0.5
    want = np.mean(t * np.exp(-t) / (0.5 * np.exp(-0.5 * t)))
    got = est(spec, {"type": "is", "warp": "exponential", "rate": 0.5}, 1, N).estimate[0]
    assert got == pytest.approx(want, rel=1e-12)


# ---- statistical properties -------------------------------------------------------------
UNBIASED = [
    (HEMI_Z2, "mc", 2),
    (HEMI_Z2, {"type": "is", "warp": "cosine_hemisphere"}, 2),
    (HEMI_Z2, {"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"]}, 2),
    (HEMI_Z2, {"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"],
               "heuristic": "power"}, 2),
    (HEMI_Z2, {"type": "mis", "strategies": [{"warp": "cone", "cos_theta_max": 0.5},
                                             "uniform_hemisphere"],
               "heuristic": "power", "mode": "one_sample"}, 2),
    (HEMI_Z2, {"type": "control_variate", "g": {"expr": "x[2]", "exact": math.pi},
               "coefficient": "cross"}, 2),
    (EXP2, "antithetic", 2),
    (EXP2, {"type": "is", "warp": "power", "exponent": 0.8}, 2),
    (EXP2, {"type": "control_variate", "g": CV_G}, 2),
    ({"name": "genz_gaussian", "a": 3.0, "u": 0.4},
     {"type": "mis", "strategies": ["uniform", {"warp": "power", "exponent": 0.5}]}, 3),
    ({"expr": "x[0] * x[0]", "domain": "disk", "exact": math.pi / 4}, "mc", 2),
    ({"expr": "x[0] * x[0]", "domain": "disk", "exact": math.pi / 4},
     {"type": "is", "warp": "disk_polar"}, 2),
    ({"expr": "x[2] * x[2]", "domain": "sphere", "exact": 4 * math.pi / 3}, "mc", 2),
    ({"expr": "x[0] * exp(-x[0])", "domain": "half_line", "exact": 1.0},
     {"type": "is", "warp": "exponential", "rate": 0.7}, 1),
    ({"expr": "x[0] * exp(-x[0])", "domain": "half_line", "exact": 1.0},
     {"type": "is", "warp": "change_of_variables", "map": "u[0] / (1.0 - u[0])",
      "density": "1.0 / ((1.0 + x[0]) * (1.0 + x[0]))"}, 1),
    ({"expr": "x[0] * x[0]", "domain": "disk", "exact": math.pi / 4},
     {"type": "is", "warp": "disk_rejection"}, 2),
]


@pytest.mark.parametrize("spec, estimator, d", UNBIASED,
                         ids=[f"{i}" for i in range(len(UNBIASED))])
def test_estimators_are_unbiased(spec, estimator, d):
    df = mcqcl.estimate(spec, "random", d=d, n=1024, trials=64, seed=SEED,
                        estimator=estimator)
    e = df.error.to_numpy()
    assert np.isfinite(e).all()
    se = e.std(ddof=1) / math.sqrt(len(e))
    assert abs(e.mean()) < 4 * se, (df.estimator[0], e.mean(), se)


def test_a_pdf_with_a_hole_is_biased_and_mis_repairs_it():
    """A proposal that is zero where f is not (a cone) misses that part of the integral;
    MIS with a strategy that covers the rest is unbiased (tested above)."""
    df = mcqcl.estimate(HEMI_Z2, "random", d=2, n=1024, trials=32, seed=SEED,
                        estimator={"type": "is", "warp": "cone", "cos_theta_max": 0.5})
    # the cone z >= 1/2 holds int z^2 dw = 2 pi (1 - 1/8) / 3 of the 2 pi / 3
    assert df.estimate.mean() == pytest.approx(2 * math.pi / 3 * 7 / 8, rel=0.01)


@pytest.mark.parametrize("sampler, randomize", [("random", "none"), ("sobol", "owen"),
                                                ("halton", "permute_digits")])
def test_pdf_proportional_to_f_has_zero_variance(sampler, randomize):
    """Cosine sampling of int cos(theta) dw over the hemisphere gives pi at every N."""
    df = mcqcl.estimate(COS, sampler, d=2, n=[2 ** k for k in range(0, 13)], trials=4,
                        randomize=randomize, seed=SEED,
                        estimator={"type": "is", "warp": "cosine_hemisphere"})
    assert np.abs(df.error).max() < 1e-12


def test_control_variate_variance_ratio_is_one_minus_rho_squared():
    e1 = math.e - 1
    cov = 1 - e1 / 2                     # cov(e^x, x), x ~ U(0, 1)
    var_f = (math.e ** 2 - 1) / 2 - e1 ** 2
    rho2 = cov ** 2 / (var_f / 12)
    spec = {"name": "exp", "expr": "exp(x[0])", "exact": e1}
    frames = [mcqcl.estimate(spec, "random", d=1, n=256, trials=256, seed=SEED,
                             estimator=e) for e in
              ("mc", {"type": "control_variate", "g": {"expr": "x[0]", "exact": 0.5}})]
    table = estimators.variance_table(pd.concat(frames), seed=SEED)
    row = table[table.estimator == "cv:optimal"].iloc[0]
    assert row.baseline == "random/none/mc"
    assert row.ratio_ci_low < 1 - rho2 < row.ratio_ci_high
    assert row.variance_ratio == pytest.approx(1 - rho2, rel=0.3)
    # efficiency = 1 / (variance x seconds): its ratio carries the (noisy) timings, so it
    # is checked against its definition, not a speed threshold (a loaded machine once
    # measured 5.7 where an idle one gives > 10).
    base = table[(table.estimator == "mc") & (table.n == row.n)].iloc[0]
    assert row.efficiency == pytest.approx(1 / (row.variance * row.seconds))
    assert row.efficiency_ratio == pytest.approx(row.efficiency / base.efficiency)


def test_variance_table_zero_variance_and_baseline():
    frames = [mcqcl.estimate(COS, "random", d=2, n=[64, 256], trials=8, seed=SEED,
                             estimator=e)
              for e in ("mc", {"type": "is", "warp": "cosine_hemisphere"})]
    table = estimators.variance_table(pd.concat(frames))
    isrow = table[(table.estimator == "is:cosine_hemisphere") & (table.n == 256)].iloc[0]
    assert isrow.variance_ratio < 1e-25
    mc = table[(table.estimator == "mc") & (table.n == 256)].iloc[0]
    assert mc.variance_ratio == 1.0


# ---- engine: channels and lanes ---------------------------------------------------------
def test_channels_merge_like_one_channel_and_ignore_lanes():
    e = {"type": "control_variate", "g": CV_G}
    a = est(EXP2, e, 2, [1024, 2 ** 15], trials=3)
    b = est(EXP2, e, 2, [1024, 2 ** 15], trials=3, lanes=1, max_blocks_per_launch=2)
    np.testing.assert_array_equal(a.estimate.to_numpy(), b.estimate.to_numpy())
    m = {"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"],
         "heuristic": "power", "mode": "one_sample"}
    a = est(HEMI_Z2, m, 2, [2 ** 13], trials=2)
    b = est(HEMI_Z2, m, 2, [2 ** 13], trials=2, lanes=1)
    np.testing.assert_array_equal(a.estimate.to_numpy(), b.estimate.to_numpy())


def test_block_slices_of_a_channelled_pass_merge_exactly():
    from mcqcl.device import get_device

    dev = get_device()
    f = resolve_integrand(dict(EXP2, estimator={"type": "control_variate", "g": CV_G}), 2)
    n = 5 * 4096 + 17
    whole = engine.run_pass(dev, "sobol", "owen", f, 2, n, 3, SEED).sums
    slices = [engine.run_blocks(dev, "sobol", "owen", f, 2, n, 3, SEED, block_first=b,
                                log2_blocks=1) for b in (0, 2, 4)]
    merged = engine.merge_slices(slices)
    assert set(merged) == set(whole)
    for k in whole:
        assert merged[k].shape == (3, 4)
        np.testing.assert_array_equal(merged[k], whole[k])


def test_generated_source_holds_only_the_estimator_used():
    from mcqcl import codegen

    def source(e):
        f = resolve_integrand(dict(HEMI_Z2, estimator=e), 2)
        return codegen.estimate_variant("sobol", "owen", f, f.dim).source()

    plain = source({"type": "is", "warp": "cosine_hemisphere"})
    assert "mcq_est_mis_" not in plain and "#define MCQ_K 4" not in plain
    assert "mcq_integrand_channels(const" not in plain
    mis = source({"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"]})
    assert "mcq_est_mis_" in mis
    cv = source({"type": "control_variate", "g": {"expr": "x[2]", "exact": math.pi}})
    assert "#define MCQ_K 4" in cv


# ---- errors --------------------------------------------------------------------------------
@pytest.mark.parametrize("spec, estimator, d, match", [
    (HEMI_Z2, {"type": "is", "warp": "power", "exponent": 1}, 2,
     "not a warp of the hemisphere domain; choose one of uniform_hemisphere, "
     "cosine_hemisphere, cone"),
    ({"expr": "exp(-x[0])", "domain": "half_line", "exact": 1.0}, "mc", 1,
     "half_line domain has not; use"),
    (EXP2, {"type": "control_variate"}, 2, r"estimator\.g: expected"),
    (EXP2, {"type": "control_variate", "g": CV_G, "coefficient": "best"}, 2,
     "coefficient: expected a number"),
    (EXP2, {"type": "mis", "strategies": ["uniform"]}, 2, "two or more strategies"),
    (EXP2, {"type": "mis", "strategies": ["uniform", "power"], "heuristic": "max"}, 2,
     "heuristic: expected one of balance, power"),
    (EXP2, {"type": "is", "warp": "power"}, 2, r"exponent: required"),
    (EXP2, {"type": "ratio"}, 2, "unknown estimator 'ratio'"),
    (EXP2, {"type": "is", "warp": "uniform", "rate": 2}, 2, r"unknown key\(s\) \['rate'\]"),
    (HEMI_Z2, "mc", 3, "hemisphere domain has dimension 2"),
    ({"name": "genz_gaussian", "domain": "disk"}, "mc", 2, "needs an 'expr'"),
    (EXP2, {"type": "is", "warp": "change_of_variables", "map": ["u[0]"],
            "density": "1.0"}, 2, r"map: expected 2 expression"),
    ({"expr": "x[0]", "domain": "disk", "exact": 0.0},
     {"type": "is", "warp": "disk_rejection", "candidates": 4}, 2, "8 .. 32"),
])
def test_errors_name_the_argument(spec, estimator, d, match):
    with pytest.raises(McqclError, match=match):
        mcqcl.estimate(spec, "random", d=d, n=16, estimator=estimator)


# ---- studies ---------------------------------------------------------------------------
STUDY = {
    "name": "vr", "seed": 3, "trials": 8, "n": {"powers_of_two": [6, 10]},
    "samplers": ["random", {"name": "sobol", "randomize": "owen"}],
    "integrands": [
        {"name": "cos", "expr": "x[2]", "domain": "hemisphere", "exact": math.pi,
         "estimators": ["mc", {"type": "is", "warp": "cosine_hemisphere"},
                        {"type": "mis", "strategies": ["cosine_hemisphere",
                                                       "uniform_hemisphere"],
                         "heuristic": "power"}]},
        {"name": "exp2", "expr": "exp(x[0] + x[1])", "exact": (math.e - 1) ** 2}],
    "estimators": ["mc", {"type": "control_variate", "g": CV_G}],
}


def test_study_with_estimators(tmp_path):
    from mcqcl.study.config import parse_study

    study = parse_study(STUDY)
    assert {(c.integrand, c.estimator) for c in study.cells} == {
        ("cos", "mc"), ("cos", "is:cosine_hemisphere"),
        ("cos", "mis_power:cosine_hemisphere+uniform_hemisphere"),
        ("exp2", "mc"), ("exp2", "cv:optimal")}
    mis = next(c for c in study.cells if c.estimator.startswith("mis"))
    assert (mis.d, mis.sampler_d) == (2, 4)
    out = mcqcl.run_study(study, tmp_path / "vr", quiet=True, make_plots=False)
    trials = pd.read_csv(out / "trials.csv")
    assert set(trials.estimator) == {"mc", "is:cosine_hemisphere", "cv:optimal",
                                     "mis_power:cosine_hemisphere+uniform_hemisphere"}
    assert (trials[trials.estimator == "is:cosine_hemisphere"].error.abs() < 1e-12).all()
    slopes = pd.read_csv(out / "slopes.csv")
    assert "estimator" in slopes.columns and len(slopes) == len(study.cells)
    var = pd.read_csv(out / "variance.csv")
    row = var[(var.estimator == "cv:optimal") & (var.sampler == "random") & (var.n == 1024)]
    assert row.variance_ratio.iloc[0] < 0.1


@pytest.mark.parametrize("patch, match", [
    ({"estimators": ["mc", {"type": "is", "warp": "cosine_hemisphere"}]},
     r"integrands\[1\]\.estimators\[1\].*not a warp of the cube domain"),
    ({"estimators": ["mc", "mc"]}, "two estimators have the label 'mc'"),
    ({"estimator": "mc"}, "give 'estimator' or 'estimators', not both"),
])
def test_study_estimator_errors(patch, match):
    from mcqcl.study.config import StudyError, parse_study

    bad = dict(STUDY, **patch)
    with pytest.raises(StudyError, match=match):
        parse_study(bad)


def test_domain_key_errors():
    from mcqcl.study.config import StudyError, parse_study

    bad = dict(STUDY, integrands=[{"name": "x", "expr": "1.0", "domain": "torus"}])
    with pytest.raises(StudyError, match=r"integrands\[0\]\.domain: unknown domain 'torus'"):
        parse_study(bad)


def test_zero_densities_contribute_zero_never_nan():
    """Unscrambled Sobol starts at u = 0, which the power warps (a > 0) map to x = 0, where
    their pdfs are exactly 0 and so is f = 3 x^2: 0/0 for IS and all-zero densities for
    MIS. The sample must contribute 0 there (documented), not NaN."""
    f = {"expr": "3.0 * x[0] * x[0]", "exact": 1.0}
    for e in ({"type": "is", "warp": "power", "exponent": 2.0},
              {"type": "mis", "strategies": [{"warp": "power", "exponent": 2.0},
                                             {"warp": "power", "exponent": 3.0}],
               "heuristic": "power"},
              {"type": "mis", "strategies": [{"warp": "power", "exponent": 2.0},
                                             {"warp": "power", "exponent": 3.0}],
               "mode": "one_sample"}):
        df = mcqcl.estimate(f, "sobol", d=1, n=[1, 2, 4, 1024], estimator=e)
        assert np.isfinite(df.estimate).all(), df.estimator[0]
        assert df.estimate.iloc[0] == 0.0          # the one sample is the 0/0 point
        assert abs(df.error.iloc[-1]) < 0.01


def test_cosine_sampling_of_a_constant_has_infinite_variance():
    """Not every pdf is good: int 1^2 / p dw = int pi / cos(theta) dw diverges, and a
    point near the horizon (here u = 0 of unscrambled Sobol, z ~ 1e-8) carries a huge
    weight. Finite, but a lecture case for the heavy-tail flags."""
    one = {"expr": "1.0", "domain": "hemisphere", "exact": 2 * math.pi}
    df = mcqcl.estimate(one, "sobol", d=2, n=[1], estimator={"type": "is",
                                                             "warp": "cosine_hemisphere"})
    assert np.isfinite(df.estimate).all() and df.estimate.iloc[0] > 1e6


def test_rejection_warp_matches_numpy():
    """A bounded 1-D pdf by rejection, per coordinate: candidate k of coordinate j is the
    pair u[32 j + 2k], u[32 j + 2k + 1] (16 candidates); the first accepted x is used."""
    e = {"type": "is", "warp": "rejection", "density": "6.0 * x * (1.0 - x)", "bound": 1.5}
    f = {"expr": "x[0] * x[1]", "exact": 0.25}
    u = pts(N, 64)
    x = np.empty((N, 2))
    for j in range(2):
        cand = u[:, 32 * j:32 * j + 32].reshape(N, 16, 2)
        ok = cand[..., 1] * 1.5 < 6 * cand[..., 0] * (1 - cand[..., 0])
        assert ok.any(axis=1).all()
        x[:, j] = cand[np.arange(N), ok.argmax(axis=1), 0]
    p = np.prod(6 * x * (1 - x), axis=1)
    want = np.mean(x[:, 0] * x[:, 1] / p)
    assert est(f, e, 2, N).estimate[0] == pytest.approx(want, rel=1e-12)
    df = mcqcl.estimate(f, "random", d=2, n=1024, trials=64, seed=SEED, estimator=e)
    assert abs(df.error.mean()) < 4 * df.error.std(ddof=1) / 8
    with pytest.raises(McqclError, match="raise candidates or lower the bound"):
        mcqcl.estimate(f, "random", d=2, n=16, estimator=dict(e, bound=10.0))


@pytest.mark.slow  # whole study / several processes: the full suite runs it
def test_variance_reduction_study_holds_its_expectations(tmp_path):
    """configs/variance_reduction.yaml: the lecture's points as verdicts (zero variance,
    plateau of a pdf with a hole, infinite variance flagged, MC and CV rates)."""
    from pathlib import Path

    from mcqcl.analysis.check import check_results

    path = Path(__file__).resolve().parent.parent / "configs" / "variance_reduction.yaml"
    out = mcqcl.run_study(path, tmp_path / "vr", quiet=True, make_plots=False)
    checks = check_results(out)
    assert len(checks) >= 9 and checks.passed.all(), checks[~checks.passed].to_string()
    var = pd.read_csv(out / "variance.csv")
    bad = var[(var.estimator == "is:p=x^-1/2/2 (bad)") & (var.sampler == "random")
              & (var.n >= 1024)]
    assert (bad.ratio_ci_low > 1).all()          # a bad pdf increases the variance


def test_rejection_records_its_acceptance_rate():
    """accepted / drawn candidates per trial: pi/4 for the disk from the square, 1/m for a
    normalized pdf under the bound m; NaN for estimators without rejection."""
    disk = {"expr": "x[0] * x[0]", "domain": "disk", "exact": math.pi / 4}
    df = mcqcl.estimate(disk, "random", d=2, n=1 << 14, trials=8, seed=SEED,
                        estimator={"type": "is", "warp": "disk_rejection"})
    p = math.pi / 4   # geometric draws: variance of the mean count (1 - p) / p^2 / N
    se = math.sqrt((1 - p) / p ** 2 / (1 << 14)) * p ** 2
    assert np.abs(df.acceptance_rate - p).max() < 5 * se
    e = {"type": "is", "warp": "rejection", "density": "6.0 * x * (1.0 - x)", "bound": 1.5}
    df = mcqcl.estimate({"expr": "x[0] * x[1]", "exact": 0.25}, "sobol", d=2, n=[1 << 14],
                        trials=4, randomize="owen", seed=SEED, estimator=e)
    assert np.abs(df.acceptance_rate - 1 / 1.5).max() < 0.01
    b = mcqcl.estimate({"expr": "x[0] * x[1]", "exact": 0.25}, "sobol", d=2, n=[1 << 14],
                       trials=4, randomize="owen", seed=SEED, estimator=e, lanes=1)
    np.testing.assert_array_equal(df.estimate, b.estimate)
    np.testing.assert_array_equal(df.acceptance_rate, b.acceptance_rate)
    assert est(EXP2, "mc", 2, 64).acceptance_rate.isna().all()


def test_mcqcl_source_prints_the_program_the_engine_builds(tmp_path, capsys):
    import yaml

    from mcqcl import cli

    path = tmp_path / "vr.yaml"
    path.write_text(yaml.safe_dump(STUDY))
    from mcqcl.study.config import load_study

    cells = load_study(path).cells
    k = next(i for i, c in enumerate(cells) if c.estimator.startswith("mis"))
    assert cli.main(["source", str(path), "--cell", str(k)]) == 0
    src = capsys.readouterr().out
    assert "#define MCQ_D 4" in src and "#define MCQ_W 16" in src   # 2 strategies x 2
    assert "mcq_est_mis_" in src


def test_real_line_normal_warp_matches_scipy():
    """The standard normal by Wichura's inverse CDF, shifted and scaled, against
    scipy.stats.norm on the same points; the proposal proportional to f is exact."""
    from scipy import stats

    f = {"expr": "exp(-x[0] * x[0])", "domain": "real_line", "exact": math.sqrt(math.pi)}
    e = {"type": "is", "warp": "normal", "mean": 1.0, "std": 2.0}
    u = pts(N, 1)[:, 0]
    y = 1.0 + 2.0 * stats.norm.ppf(u)
    want = np.mean(np.exp(-y * y) / (stats.norm.pdf((y - 1.0) / 2.0) / 2.0))
    assert est(f, e, 1, N).estimate[0] == pytest.approx(want, rel=1e-12)
    df = mcqcl.estimate(f, "random", d=1, n=4096, trials=64, seed=SEED, estimator=e)
    assert abs(df.error.mean()) < 4 * df.error.std(ddof=1) / 8
    exact = mcqcl.estimate(f, "random", d=1, n=[16, 4096], trials=4, seed=SEED,
                           estimator={"type": "is", "warp": "normal",
                                      "std": math.sqrt(0.5)})
    assert np.abs(exact.error).max() < 1e-12     # p proportional to f
    with pytest.raises(McqclError, match="real_line domain has not"):
        mcqcl.estimate(f, "random", d=1, n=16)


def test_a_single_estimator_is_named_as_written():
    # an integrand's one `estimator:` is named so in errors, not as estimators[0]
    from mcqcl.study.config import StudyError, parse_study

    study = {"name": "one", "n": [16, 32], "dims": [2], "samplers": ["random"],
             "integrands": [{"name": "genz_gaussian",
                             "estimator": {"type": "is", "warp": "bogus"}}]}
    with pytest.raises(StudyError, match=r"^integrands\[0\]\.estimator\.warp: 'bogus'"):
        parse_study(study)
    study["integrands"][0] = {"name": "genz_gaussian",
                              "estimators": ["mc", {"type": "is", "warp": "bogus"}]}
    with pytest.raises(StudyError, match=r"^integrands\[0\]\.estimators\[1\]\.warp"):
        parse_study(study)
