"""Importance-weight diagnostics (mcqcl/catalog/weights.py, the weight channels of estimate.cl and
the engine's tails): k-hat against an independent NumPy implementation of the same fit
and against known shapes, Kish ESS and the max share against NumPy on the same weights,
the exact largest weights, lane and slice identity, unchanged estimates, the warning and
the slopes status."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import pytest

import mcqcl
from mcqcl import analysis, engine
from mcqcl.catalog import weights
from mcqcl.catalog.integrands import resolve_integrand

SEED = 23
GAUSS = {"expr": "exp(-0.25*x[0]*x[0])", "exact": 2 * math.sqrt(math.pi),
         "domain": "real_line"}
CAUCHY = {"type": "is", "warp": "change_of_variables", "map": "tan(M_PI * (u[0] - 0.5))",
          "density": "1.0 / (M_PI * (1.0 + x[0] * x[0]))"}
IS_UNIFORM = {"type": "is", "warp": "uniform"}


def gpd_weights(k: float, u: np.ndarray) -> np.ndarray:
    """Generalized Pareto (shape k, scale 1) by inversion; every tail of it is GPD(k)."""
    return ((1.0 - u) ** (-k) - 1.0) / k


def pareto(k: float) -> dict:
    """An integrand on [0, 1) whose samples under the uniform proposal are Pareto of
    shape k: w = (1 - u)^-k, P(w > t) = t^(-1/k)."""
    return {"expr": f"pow(1.0 - x[0], -{k!r})", "exact": 1.0 / (1.0 - k) if k < 1 else None}


# ---- a reference implementation of the fit (Zhang & Stephens' own parametrization) ----
def reference_khat(w: np.ndarray, n: int) -> float:
    """PSIS's k-hat of N = n weights, written from the papers with loops: the tail is the
    ceil(min(n/5, 3 sqrt n)) largest over the next one; Zhang & Stephens (2009) fit
    theta = k_zs / sigma (their k_zs = -k) by the posterior mean over m = 30 + floor(sqrt
    n_tail) grid points, with PSIS's prior k -> (n k + 5) / (n + 10)."""
    w = np.sort(np.asarray(w, dtype=float))[::-1]
    m_tail = math.ceil(min(0.2 * n, 3 * math.sqrt(n)))
    w = w / w[0]
    cut = w[m_tail]
    x = np.sort(w[:m_tail][w[:m_tail] > cut] - cut)
    nt = len(x)
    if nt < 5:
        return float("nan")
    m = 30 + int(math.floor(math.sqrt(nt)))
    quart = x[int(math.floor(nt / 4 + 0.5)) - 1]
    thetas, logl = [], []
    for j in range(1, m + 1):
        theta = 1.0 / x[-1] + (1.0 - math.sqrt(m / (j - 0.5))) / (3.0 * quart)
        kzs = -float(np.mean(np.log(1.0 - theta * x)))
        thetas.append(theta)
        logl.append(nt * (math.log(theta / kzs) + kzs - 1.0))
    post = []
    for j in range(m):
        post.append(1.0 / sum(math.exp(logl[i] - logl[j]) for i in range(m)))
    post = np.array(post)
    keep = post >= 10 * np.finfo(float).eps
    post = post[keep] / post[keep].sum()
    theta_hat = float(np.dot(np.array(thetas)[keep], post))
    k = float(np.mean(np.log(1.0 - theta_hat * x)))    # -k_zs: the usual shape
    return (nt * k + 5.0) / (nt + 10.0)


@pytest.mark.parametrize("k", [-0.3, 0.3, 0.6, 0.9, 1.3])
def test_khat_equals_the_reference_fit_and_finds_the_shape(k):
    rng = np.random.default_rng([SEED, int(k * 10) + 5])
    n, T = 1 << 14, 24
    got, m_tail = [], math.ceil(3 * math.sqrt(n))
    for _ in range(T):
        w = gpd_weights(k, rng.random(n))
        top = np.sort(w)[-weights.tail_count(n):]
        kh = weights.pareto_khat(top, n)
        assert kh == pytest.approx(reference_khat(w, n), rel=1e-9, abs=1e-12)
        got.append(kh)
    # The maximum-likelihood sampling error of the shape from M exceedances is
    # (1 + k) / sqrt(M); the prior pulls towards 0.5 by 10 / (M + 10) of the distance.
    target = (m_tail * k + 5.0) / (m_tail + 10.0)
    se = (1.0 + k) / math.sqrt(m_tail * T)
    assert abs(np.mean(got) - target) < 4 * se


def test_khat_needs_a_tail():
    assert math.isnan(weights.pareto_khat(np.ones(8), 16))          # 4 tail weights
    assert math.isnan(weights.pareto_khat(np.ones(200), 1 << 12))   # all equal: no tail
    assert weights.tail_count(1 << 20) == 3073
    assert weights.tail_count(20) == 5


@pytest.mark.parametrize("sampler,randomize", [("random", "none"), ("sobol", "owen"),
                                               ("halton", "owen"), ("lattice", "shift")])
def test_device_diagnostics_equal_numpy_on_the_same_weights(dev, sampler, randomize):
    """Pareto weights from the kernel: ESS, max share and k-hat equal NumPy's on the
    weights of the same points at every N of the ladder, and the engine's largest weights
    are exactly the largest of those."""
    k, T = 0.6, 3
    ns = [1 << p for p in range(2, 17)]   # 2^16: the sub-blocks' groups prefilter too
    df = mcqcl.estimate(pareto(k), sampler, d=1, n=ns, trials=T, randomize=randomize,
                        seed=SEED, estimator=IS_UNIFORM, device=dev)
    one = mcqcl.estimate(pareto(k), sampler, d=1, n=[1 << 10, ns[-1]], trials=T,
                         randomize=randomize, seed=SEED, estimator=IS_UNIFORM, device=dev)
    for col in weights.COLUMNS:   # the tails of just the N asked for: the same columns
        np.testing.assert_array_equal(one[col].to_numpy(),
                                      df[df.n.isin([1 << 10, ns[-1]])][col].to_numpy())
    f = resolve_integrand(dict(pareto(k), estimator=IS_UNIFORM), 1)
    tails = engine.run_pass(dev, sampler, randomize, f, 1, ns[-1], T, SEED).tails
    for t in range(T):
        u = mcqcl.points(sampler, ns[-1], 1, randomize=randomize, seed=SEED, trial=t)[:, 0]
        w = (1.0 - u) ** (-k)
        for n in ns:
            row = df[(df.n == n) & (df.trial == t)].iloc[0]
            v = w[:n]
            assert row.weight_ess == pytest.approx(v.sum() ** 2 / (v * v).sum() / n, rel=1e-12)
            assert row.weight_max_share == pytest.approx(v.max() / v.sum(), rel=1e-12)
            ref = reference_khat(v, n)
            if math.isnan(ref):
                assert math.isnan(row.weight_khat)
            else:
                assert row.weight_khat == pytest.approx(ref, rel=1e-9, abs=1e-12)
            top = np.sort(v)[::-1][:weights.tail_count(n)]
            np.testing.assert_allclose(tails[n][t], top, rtol=1e-15, atol=0)


def test_prepare_first_launches_the_diagnostics_kernels(dev, monkeypatch):
    # their work-group functions compile at the first enqueue (0.3-0.4 s on PoCL): in
    # prepare, so that build_seconds holds them, not the first cell that needs tails
    launched = []
    real = engine._kernel

    def spy(prg, name):
        k = real(prg, name)

        def call(*args, **kw):
            launched.append(name)
            return k(*args, **kw)
        return call

    monkeypatch.setattr(engine, "_kernel", spy)
    spec = {"expr": "exp(-0.25*x[0]*x[0])", "exact": 2 * math.sqrt(math.pi),
            "domain": "real_line", "estimator": {"type": "is", "warp": "normal", "std": 3.0}}
    f = resolve_integrand(spec, 1)
    assert f.weight_diag
    engine.prepare(dev, "halton", "none", f, 1, local_size=1)
    assert {"mcq_estimate", "mcq_weights", "mcq_wtau"} <= set(launched)
    off = resolve_integrand(dict(spec, estimator=dict(spec["estimator"], diagnostics=False)), 1)
    launched.clear()
    engine.prepare(dev, "halton", "none", off, 1, local_size=1)
    assert launched == ["mcq_estimate"]


def test_tails_are_exact_with_larger_sub_blocks(dev):
    """A pass beyond 2^16 records maxima per 16 samples: the tails stay exact."""
    k, n = 0.4, 1 << 18
    assert weights.log2_sub_block(n) == 4
    f = resolve_integrand(dict(pareto(k), estimator=IS_UNIFORM), 1)
    tails = engine.run_pass(dev, "sobol", "owen", f, 1, n, 2, SEED).tails
    for t in range(2):
        u = mcqcl.points("sobol", n, 1, randomize="owen", seed=SEED, trial=t)[:, 0]
        w = (1.0 - u) ** (-k)
        for m in (n, n // 2, 1 << 12, 1 << 5):
            top = np.sort(w[:m])[::-1][:weights.tail_count(m)]
            np.testing.assert_allclose(tails[m][t], top, rtol=1e-15, atol=0)


def test_ess_survives_squares_that_overflow(dev):
    """Weights of 1e200 (squares beyond double): the ESS from the scaled sum of squares
    equals the scale-free NumPy value of the unscaled weights."""
    ns = [1 << 10, 1 << 14]
    big = {"expr": "1e200 * pow(1.0 - x[0], -0.3)"}
    df = mcqcl.estimate(big, "sobol", d=1, n=ns, trials=2, randomize="owen", seed=SEED,
                        estimator=IS_UNIFORM, device=dev)
    for t in range(2):
        u = mcqcl.points("sobol", ns[-1], 1, randomize="owen", seed=SEED, trial=t)[:, 0]
        w = (1.0 - u) ** -0.3
        for n in ns:
            row = df[(df.n == n) & (df.trial == t)].iloc[0]
            v = w[:n]
            assert row.weight_ess == pytest.approx(v.sum() ** 2 / (v * v).sum() / n, rel=1e-12)


def test_design_samplers_get_exact_tails(dev):
    """A fixed-size design (one pass per N, n_total not a power of two)."""
    f = resolve_integrand(dict(pareto(0.4), estimator=IS_UNIFORM), 1)
    n = 3000
    res = engine.run_pass(dev, "latin_hypercube", "none", f, 1, n, 2, SEED,
                          report_powers=False)
    assert set(res.tails) == {n}
    for t in range(2):
        u = mcqcl.points("latin_hypercube", n, 1, seed=SEED, trial=t)[:, 0]
        top = np.sort((1.0 - u) ** -0.4)[::-1][:weights.tail_count(n)]
        np.testing.assert_allclose(res.tails[n][t], top, rtol=1e-15, atol=0)


# ---- identity: lanes, slices, and the estimates themselves ---------------------------
def test_weight_columns_do_not_depend_on_lanes_or_launches(dev):
    e = {"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"],
         "mode": "one_sample"}
    spec = {"expr": "x[2] * x[2]", "domain": "hemisphere", "exact": 2 * math.pi / 3}
    ns = [1 << p for p in range(3, 16)]
    a = mcqcl.estimate(spec, "sobol", d=2, n=ns, trials=3, randomize="owen", seed=SEED,
                       estimator=e, device=dev)
    for kw in (dict(lanes=1), dict(lanes=4, max_blocks_per_launch=2),
               dict(max_blocks_per_launch=1)):
        b = mcqcl.estimate(spec, "sobol", d=2, n=ns, trials=3, randomize="owen", seed=SEED,
                           estimator=e, device=dev, **kw)
        for col in ("estimate", *weights.COLUMNS):
            np.testing.assert_array_equal(a[col].to_numpy(), b[col].to_numpy())
    assert a[a.n >= 32].weight_khat.notna().all() and a.weight_ess.between(0, 1).all()


def test_weight_channels_merge_exactly_from_block_slices(dev):
    f = resolve_integrand(dict(GAUSS, estimator={"type": "is", "warp": "normal",
                                                 "std": 1.5}), 1)
    n = 11 * 4096 + 5
    whole = engine.run_pass(dev, "sobol", "owen", f, 1, n, 3, SEED)
    for q in (0, 1, 2):
        slices = [engine.run_blocks(dev, "sobol", "owen", f, 1, n, 3, SEED, block_first=b,
                                    log2_blocks=q) for b in range(0, 12, 1 << q)]
        merged = engine.merge_slices(slices[::-1])
        tails = engine.merge_tails(slices)
        assert set(merged) == set(whole.sums) == set(tails)
        for k in whole.sums:
            assert merged[k].shape == (3, 1 + weights.CHANNELS)
            np.testing.assert_array_equal(merged[k], whole.sums[k])
            for t in range(3):
                np.testing.assert_array_equal(tails[k][t], whole.tails[k][t])


HEMI = {"expr": "x[2] * x[2]", "domain": "hemisphere", "exact": 2 * math.pi / 3}


@pytest.mark.parametrize("spec,d,estimator", [
    (HEMI, 2, {"type": "is", "warp": "cosine_hemisphere"}),
    (HEMI, 2, {"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"]}),
    (HEMI, 2, {"type": "mis", "strategies": ["cosine_hemisphere", "uniform_hemisphere"],
               "heuristic": "power", "mode": "one_sample"}),
    ({"expr": "x[0] * x[0]", "domain": "disk", "exact": math.pi / 4}, 2,
     {"type": "is", "warp": "disk_rejection"}),
    ({"name": "genz_gaussian", "a": 5.0, "u": 0.5}, 3,
     {"type": "is", "warp": "power", "exponent": 0.5}),
    (GAUSS, 1, {"type": "is", "warp": "normal"}),
])
@pytest.mark.parametrize("sampler,randomize", [("sobol", "owen"), ("latin_hypercube", "none")])
def test_estimates_are_bit_identical_with_diagnostics_on(dev, spec, d, estimator, sampler,
                                                         randomize):
    ns = [1000, 4096] if sampler == "latin_hypercube" else [1 << p for p in range(2, 15)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mcqcl.WeightWarning)
        on = mcqcl.estimate(spec, sampler, d=d, n=ns, trials=3, randomize=randomize,
                            seed=SEED, estimator=estimator, device=dev)
    off = mcqcl.estimate(spec, sampler, d=d, n=ns, trials=3, randomize=randomize, seed=SEED,
                         estimator=dict(estimator, diagnostics=False), device=dev)
    np.testing.assert_array_equal(on.estimate.to_numpy(), off.estimate.to_numpy())
    np.testing.assert_array_equal(on.acceptance_rate.to_numpy(), off.acceptance_rate.to_numpy())
    assert on.weight_ess.notna().all() and off[list(weights.COLUMNS)].isna().all().all()


def test_unweighted_estimators_have_nan_columns(dev):
    exp2 = {"expr": "exp(x[0] + x[1])", "exact": (math.e - 1) ** 2}
    for spec, e in [(exp2, "mc"), (exp2, "antithetic"),
                    (exp2, {"type": "control_variate", "g": {"expr": "1.0 + x[0]", "exact": 1.5}}),
                    (HEMI, "mc")]:
        df = mcqcl.estimate(spec, "sobol", d=2, n=[256, 1024], trials=2, randomize="owen",
                            seed=SEED, estimator=e, device=dev)
        assert df[list(weights.COLUMNS)].isna().all().all()


def test_diagnostics_key_is_checked():
    with pytest.raises(mcqcl.McqclError, match=r"estimator\.diagnostics: expected true or false"):
        resolve_integrand(dict(GAUSS, estimator={"type": "is", "warp": "normal",
                                                 "diagnostics": "yes"}), 1)


# ---- the case: a normal proposal for a wider integrand ------------------------
def test_light_tailed_proposal_warns_and_is_flagged(dev):
    with pytest.warns(mcqcl.WeightWarning) as rec:
        df = mcqcl.estimate(GAUSS, "sobol", d=1, n=[1024], device=dev,
                            estimator={"type": "is", "warp": "normal"})
    assert rec[0].filename == __file__          # points at the caller's line
    text = str(rec[0].message)
    for part in ("is:normal", "k-hat", "heavier tails", "defensive mixture", "mis"):
        assert part in text
    assert issubclass(mcqcl.WeightWarning, UserWarning)
    row = df.iloc[0]
    assert row.estimate > 1e150                     # the swamped estimate of the issue
    assert row.weight_ess * 1024 < 1.01             # one weight is the whole sum
    assert row.weight_max_share > 0.999
    assert row.weight_khat > weights.KHAT_UNRELIABLE


def test_light_tailed_proposal_without_the_corner_is_at_k_one_half(dev):
    """Random points never reach u = 0: the weights sqrt(2 pi) exp(t^2 / 4), t ~ N(0, 1),
    have P(w > s) ~ s^-2 (up to a log), a Pareto tail of k = 1/2: the edge of infinite
    variance, below the 0.7 of an unreliable estimate (no warning), above 0.7 never in
    most trials."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", mcqcl.WeightWarning)
        df = mcqcl.estimate(GAUSS, "random", d=1, n=[1 << 16], trials=16, seed=SEED,
                            estimator={"type": "is", "warp": "normal"}, device=dev)
    se = 1.5 / math.sqrt(weights.tail_count(1 << 16) * 16)   # (1 + k) / sqrt(M T)
    assert abs(df.weight_khat.mean() - 0.5) < 0.05 + 4 * se  # 0.05: the log's bias


@pytest.mark.parametrize("estimator", [{"type": "is", "warp": "normal", "std": 2.0}, CAUCHY])
def test_heavier_tailed_proposal_does_not_warn(dev, estimator):
    with warnings.catch_warnings():
        warnings.simplefilter("error", mcqcl.WeightWarning)
        for sampler, randomize, trials in (("sobol", "none", 1), ("sobol", "owen", 8),
                                           ("random", "none", 8)):
            df = mcqcl.estimate(GAUSS, sampler, d=1, n=[1024, 1 << 16], trials=trials,
                                randomize=randomize, seed=SEED, estimator=estimator,
                                device=dev)
            assert (df.weight_khat < weights.KHAT_SLOW).all()
            assert (df.weight_ess > 0.5).all()
            # the IS standard error I cv / sqrt(N), cv^2 = 1 / ESS - 1 (w = f/p >= 0)
            se = df.exact * np.sqrt((1.0 / df.weight_ess - 1.0) / df.n)
            assert (np.abs(df.error) < 5 * se).all()


# ---- tables --------------------------------------------------------------------------
def _trials(khat):
    rows = []
    for n in (256, 1024, 4096, 16384):
        for t, k in enumerate(khat):
            rows.append(dict(sampler="random", randomize="none", integrand="g", d=1, n=n,
                             trial=t, estimate=1.0 + (t - 1.5) / math.sqrt(n), exact=1.0,
                             error=(t - 1.5) / math.sqrt(n), seconds=1e-3, weight_ess=0.5,
                             weight_max_share=0.01, weight_khat=k))
    return pd.DataFrame(rows)


def test_slopes_status_unreliable_weights_when_most_trials_exceed_0_7():
    s = analysis.fit_slopes(_trials([0.9, 0.8, 1.2, 0.3]), n_boot=50)
    assert s.status.iloc[0] == "unreliable_weights"
    assert "k-hat" in s.note.iloc[0] and math.isfinite(s.slope.iloc[0])
    for khat in ([0.9, 0.8, 0.3, 0.2], [np.nan] * 4, [0.6] * 4):
        assert analysis.fit_slopes(_trials(khat), n_boot=50).status.iloc[0] == "ok"
    assert "unreliable_weights" in analysis.FIT_STATUSES


def test_summary_has_the_median_weight_columns():
    df = _trials([0.9, 0.8, 1.2, 0.3])
    summ = analysis.summarize(df)
    assert list(summ.columns[-7:]) == [*weights.COLUMNS, "acceptance_rate", "chain_iat",
                                       "chain_ess", "chain_batch_se"]   # appended in order
    assert (summ.weight_khat == np.median([0.9, 0.8, 1.2, 0.3])).all()
    assert (summ.weight_ess == 0.5).all()
    plain = analysis.summarize(df.drop(columns=list(weights.COLUMNS)))
    assert plain[list(weights.COLUMNS)].isna().all().all()


def test_importance_weights_study_holds_its_expectations(tmp_path):
    """configs/importance_weights.yaml: the issue's case flagged unreliable_weights with
    unscrambled Sobol and Halton, the heavier-tailed proposals and the defensive mixture
    not; the report says so."""
    from pathlib import Path

    from mcqcl.analysis.check import check_results

    path = Path(__file__).resolve().parent.parent / "configs" / "importance_weights.yaml"
    out = mcqcl.run_study(path, tmp_path / "iw", quiet=True, make_plots=False)
    checks = check_results(out)
    assert len(checks) >= 14 and checks.passed.all(), checks[~checks.passed].to_string()
    slopes = pd.read_csv(out / "slopes.csv")
    flagged = slopes[slopes.status == "unreliable_weights"]
    # Pareto smoothing keeps the raw weights' k-hat: the corner stays flagged
    assert set(flagged.estimator) == {"is:normal (light tails)", "is:normal+psis (smoothed)"}
    assert set(flagged.randomize) == {"none"} and set(flagged.sampler) == {"sobol", "halton"}
    trials = pd.read_csv(out / "trials.csv")
    corner = trials[(trials.sampler == "sobol") & (trials.randomize == "none")
                    & (trials.n == trials.n.max())].set_index("estimator").estimate
    assert corner["is:normal (light tails)"] > 1e150                 # the number
    assert np.isfinite(corner["is:normal+psis (smoothed)"]).all()    # smoothed: finite
    assert (np.abs(corner["is:normal+defensive(0.1)"] / 3.5449077018110318 - 1) < 0.01).all()
    report = (out / "report.md").read_text()
    line = next(ln for ln in report.splitlines() if ln.startswith("**Importance weights**"))
    assert "unreliable" in line and "is:normal (light tails)" in line
    assert "Pareto-smoothed (`smooth: psis`: biased but consistent" in line
    assert line.rstrip().endswith("is:normal+psis (smoothed).")


@pytest.mark.parametrize("sampler,randomize,n", [("random", "none", 1 << 12),
                                                 ("sobol", "owen", (1 << 17) + 3),
                                                 ("lattice", "shift", 1 << 14)])
def test_tails_are_exact_with_ties_zeros_and_clustered_large_weights(dev, sampler,
                                                                     randomize, n):
    """Weights 0 (most), 1 and 3 (many equal values: every sub-block's two largest may
    tie with the M-th largest) and a continuous part: the engine's largest weights, from
    the known sub-block maxima and the few sub-blocks evaluated again, equal NumPy's at
    every N of the ladder and at n, whatever the ties."""
    spec = {"expr": "3.0 * step(0.97, x[0]) + step(0.9, x[0]) + step(0.6, x[0]) * x[0]"}
    f = resolve_integrand(dict(spec, estimator=IS_UNIFORM), 1)
    res = engine.run_pass(dev, sampler, randomize, f, 1, n, 2, SEED)
    for t in range(2):
        u = mcqcl.points(sampler, n, 1, randomize=randomize, seed=SEED, trial=t)[:, 0]
        w = 3.0 * (u >= 0.97) + (u >= 0.9) + (u >= 0.6) * u
        for m in sorted(res.tails):
            top = np.sort(w[:m])[::-1][:weights.tail_count(m)]
            np.testing.assert_array_equal(res.tails[m][t], top)


def test_gpd_fit_rows_on_threads_is_the_one_thread_fit_bit_for_bit(monkeypatch):
    """The fits of many rows are split over the host's cores (3 here, uneven): the same
    values as one thread's, bit for bit."""
    rng = np.random.default_rng(SEED)
    x = gpd_weights(0.7, rng.random((16, 3072)))
    monkeypatch.setattr(weights, "cpus", lambda: 3)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        split = weights.gpd_fit_rows(x)
        monkeypatch.setattr(weights, "FIT_THREADS_FROM", 1 << 62)
        one = weights.gpd_fit_rows(x)
    for a, b in zip(split, one):
        np.testing.assert_array_equal(a, b)
    assert np.isfinite(split[0]).all() and abs(np.median(split[0]) - 0.7) < 0.1


@pytest.mark.filterwarnings("ignore::mcqcl.SingularWarning")   # the NaN estimates
def test_khat_is_nan_where_a_weight_is_nan(dev):
    """A NaN weight (sqrt of a negative number at ~0.1% of the points) makes the trial's
    k-hat NaN, like its ESS, whichever sub-blocks the tails looked at again."""
    spec = {"expr": "sqrt(0.999 - x[0]) * pow(x[0], -0.5)"}
    df = mcqcl.estimate(spec, "random", d=1, n=[1 << 12, (1 << 17) + 3], trials=3,
                        estimator=IS_UNIFORM, seed=SEED, device=dev)
    for _, row in df.iterrows():
        u = mcqcl.points("random", int(row.n), 1, seed=SEED, trial=int(row.trial))[:, 0]
        has_nan = bool((u > 0.999).any())
        assert math.isnan(row.weight_ess) == has_nan
        assert math.isnan(row.weight_khat) == has_nan
    assert df[df.n > 1 << 12].weight_khat.isna().all()


@pytest.mark.parametrize("n", [(1 << 18) + 5,     # the radix select over every maximum
                               (1 << 19) + 5])    # 128 blocks: tau bracketed first
@pytest.mark.parametrize("expr", ["step(0.9995, x[0]) * (1.0 + x[0])",   # < M nonzero
                                  "2.0 * step(0.5, x[0])",                  # M-th ties
                                  "1e300 * pow(1.0 - x[0], -0.7)",         # inf squares
                                  "pow(1.0 - x[0], -0.3)"])
def test_device_cutoff_gives_the_largest_weights(dev, expr, n):
    """One N with many sub-blocks below it (the device's cutoff, mcq_wtau): fewer
    nonzero weights than M (tau = 0, the rest copies of it; the bracket misses), ties at
    tau (the bracket holds too many), huge weights, and continuous ones."""
    f = resolve_integrand(dict({"expr": expr}, estimator=IS_UNIFORM), 1)
    res = engine.run_pass(dev, "sobol", "owen", f, 1, n, 2, SEED, report_powers=False,
                          tail_ns=[n])
    assert (n // (1 << weights.log2_sub_block(n, [n]))) > weights.tail_count(n)
    for t in range(2):
        u = mcqcl.points("sobol", n, 1, randomize="owen", seed=SEED, trial=t)[:, 0]
        w = np.abs(eval(expr.replace("step(", "_step(").replace("pow(", "np.power("),
                        {"_step": lambda a, x: (x >= a).astype(float), "np": np,
                         "x": [u]}))
        top = np.sort(w)[::-1][:weights.tail_count(n)]      # (pow: NumPy's, to 1 ulp)
        np.testing.assert_allclose(res.tails[n][t], top, rtol=1e-15, atol=0)
