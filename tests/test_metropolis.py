"""Metropolis-Hastings chains (mcqcl/catalog/metropolis.py, kernels/metropolis.cl).

Oracles: a NumPy chain with the same random numbers (the random sampler's points, which
mcqcl.points gives), step for step; the acceptance rate of a Gaussian random walk on a
Gaussian target, (2/pi) arctan(2/sigma); its lag-1 autocorrelation by quadrature; the
stationary distribution by a Kolmogorov-Smirnov test; Sokal's window and the batch means
against direct NumPy implementations on the same trace, and against an AR(1) process's
closed-form autocorrelation time."""
import math

import numpy as np
import pytest
from scipy import integrate, special, stats

import mcqcl
from mcqcl import engine
from mcqcl.catalog import metropolis
from mcqcl.errors import McqclError
from mcqcl.catalog.integrands import resolve_integrand

GAUSS = "exp(-0.5 * x[0] * x[0])"
X2 = {"expr": "x[0] * x[0]", "exact": 1.0, "domain": "real_line"}


def chain_spec(step=1.0, burn_in=0, **kw):
    return dict({"type": "metropolis", "target": GAUSS,
                 "proposal": {"type": "random_walk", "step": step}, "burn_in": burn_in}, **kw)


def run(dev, spec, d, n, trials, seed=1, **kw):
    f = resolve_integrand(spec, d, device=dev)
    return f, engine.run_blocks(dev, "random", "none", f, f.dim, n, trials, seed, **kw)


def reference_chain(density, g, start, propose, U, burn_in, n, seed, trial, inside=None,
                    thin=1):
    """The same chain in NumPy (scipy's ndtri for the kernel's AS241: the states agree to
    rounding, the accept decisions exactly): step s reads point s of the random sampler (U)
    for the trial; accept iff u pi(x) q(y) < pi(y) q(x). Returns (g trace, accepted)."""
    u = mcqcl.points("random", burn_in + n * thin, U, seed=seed, trial=trial)
    x = np.array(start, dtype=np.float64)
    px, qx = density(x), propose(x, None)[1]
    trace, acc = [], 0
    for s in range(burn_in + n * thin):
        if s >= burn_in and (s - burn_in) % thin == 0:
            trace.append(g(x))
        y, qy = propose(x, u[s])
        ok = inside is None or inside(y)
        py = density(y) if ok else 0.0
        take = ok and u[s, U - 1] * px * qy < py * qx
        if take:
            x, px, qx = y, py, qy
        acc += s >= burn_in and take
    return np.array(trace), acc


def rw(step, xd):
    def propose(x, u):
        if u is None:
            return x, 1.0
        return x + step * special.ndtri(u[:xd]), 1.0
    return propose


@pytest.mark.parametrize("lanes, thin", [(1, 1), (16, 1), (4, 3)])
def test_chain_equals_numpy_reference_random_walk(dev, lanes, thin):
    spec = dict(X2, estimator=chain_spec(step=1.7, burn_in=37, thin=thin))
    n, trials = 300, 3
    f, sl = run(dev, spec, 1, n, trials, seed=5, lanes=lanes)
    sums = engine.merge_slices([sl])[n]
    for t in range(trials):
        tr, acc = reference_chain(lambda x: math.exp(-0.5 * x[0] * x[0]),
                                  lambda x: x[0] * x[0], [0.0], rw(1.7, 1), 2, 37, n, 5, t,
                                  thin=thin)
        np.testing.assert_allclose(sl.trace[t], tr, rtol=1e-12, atol=1e-13)
        assert sums[t, 1] == acc
        assert sums[t, 0] == pytest.approx(tr.sum(), rel=1e-12)


def test_chain_equals_numpy_reference_cube_and_independence(dev):
    # 2-D cube target with a random walk: moves outside [0, 1]^2 are rejected
    spec = {"expr": "x[0] + x[1]", "exact": 0.0, "estimator": {
        "type": "metropolis", "target": "x[0] * x[1] * x[1]",
        "proposal": {"type": "random_walk", "step": 0.3}}}
    n = 200
    _, sl = run(dev, spec, 2, n, 2, seed=9, lanes=4)
    sums = engine.merge_slices([sl])[n]
    for t in range(2):
        tr, acc = reference_chain(lambda x: x[0] * x[1] * x[1], lambda x: x[0] + x[1],
                                  [0.5, 0.5], rw(0.3, 2), 3, 0, n, 9, t,
                                  inside=lambda y: bool(np.all((y >= 0) & (y <= 1))))
        np.testing.assert_allclose(sl.trace[t], tr, rtol=1e-12, atol=1e-13)
        assert sums[t, 1] == acc
    # independence proposal N(0, 1.5^2) on the Gaussian target
    spec = dict(X2, estimator={"type": "metropolis", "target": GAUSS, "proposal": {
        "type": "independence", "warp": "normal", "std": 1.5}})
    _, sl = run(dev, spec, 1, n, 2, seed=2)
    sums = engine.merge_slices([sl])[n]

    def indep(x, u):
        y = x if u is None else 1.5 * special.ndtri(u[:1])
        return y, stats.norm.pdf(y[0], scale=1.5)
    for t in range(2):
        tr, acc = reference_chain(lambda x: math.exp(-0.5 * x[0] * x[0]),
                                  lambda x: x[0] * x[0], [0.0], indep, 2, 0, n, 2, t)
        np.testing.assert_allclose(sl.trace[t], tr, rtol=1e-11, atol=1e-13)
        assert sums[t, 1] == acc


def test_bit_identical_across_lanes_slices_and_trial_ranges(dev):
    spec = dict(X2, estimator=chain_spec(step=0.8, burn_in=10))
    n, trials = 3 * engine.BLOCK + 123, 5
    ref = {}
    for lanes in (1, 4, 16):
        _, sl = run(dev, spec, 1, n, trials, lanes=lanes)
        sums = engine.merge_slices([sl])
        if not ref:
            ref, trace = sums, sl.trace
        assert sums.keys() == ref.keys()
        for k in ref:
            np.testing.assert_array_equal(sums[k], ref[k])
        np.testing.assert_array_equal(sl.trace, trace)
    # aligned block slices (each replays its chain to its first block) and trial ranges
    pieces = [run(dev, spec, 1, n, trials, block_first=b, log2_blocks=0)[1] for b in range(4)]
    merged = engine.merge_slices(pieces)
    for k in ref:
        np.testing.assert_array_equal(merged[k], ref[k])
    np.testing.assert_array_equal(engine.merge_tails(pieces)[n], trace)
    _, part = run(dev, spec, 1, n, 3, trial_first=2)
    np.testing.assert_array_equal(engine.merge_slices([part])[n], ref[n][2:])


def test_estimate_frame_columns_and_diagnostics_off(dev):
    kw = dict(d=1, n=[1024, 4096], trials=4, seed=3, device=dev)
    on = mcqcl.estimate(X2, "random", estimator=chain_spec(step=2.0), **kw)
    off = mcqcl.estimate(X2, "random", estimator=chain_spec(step=2.0, diagnostics=False), **kw)
    np.testing.assert_array_equal(on["estimate"], off["estimate"])
    np.testing.assert_array_equal(on["acceptance_rate"], off["acceptance_rate"])
    for c in metropolis.COLUMNS:
        assert on[c].notna().all() and off[c].isna().all()
    np.testing.assert_allclose(on["chain_ess"], on["n"] / on["chain_iat"])
    assert on["estimator"].iloc[0] == "metropolis:rw(step=2)"
    # other estimators: NaN
    mc = mcqcl.estimate({"expr": "x[0]", "exact": 0.5}, "random", **kw)
    assert mc[list(metropolis.COLUMNS)].isna().all().all()


def test_acceptance_rate_of_a_gaussian_random_walk(dev):
    # x ~ N(0, 1), y = x + sigma z: E min(1, pi(y)/pi(x)) = (2/pi) arctan(2/sigma)
    n, trials = 1 << 13, 32
    for sigma in (0.5, 2.4, 8.0):
        spec = dict(X2, estimator=chain_spec(step=sigma, burn_in=200))
        f, sl = run(dev, spec, 1, n, trials, seed=11)
        rate = engine.merge_slices([sl])[n][:, 1].sum() / (n * trials)
        theory = 2 / math.pi * math.atan(2 / sigma)
        # the indicator's own autocorrelation is short; 4 binomial sigmas x sqrt(10)
        tol = 4 * math.sqrt(theory * (1 - theory) * 10 / (n * trials))
        assert abs(rate - theory) < tol, (sigma, rate, theory)


def test_lag1_autocorrelation_of_a_gaussian_random_walk(dev):
    # g(x) = x on N(0, 1): rho_1 = 1 - E[(X1 - X0)^2] / 2 with
    # E[(X1 - X0)^2] = sigma^2 E[z^2 min(1, exp((x^2 - y^2) / 2))], by quadrature
    sigma = 1.0
    spec = {"expr": "x[0]", "exact": 0.0, "domain": "real_line",
            "estimator": chain_spec(step=sigma, burn_in=500)}
    n, trials = 1 << 14, 32
    _, sl = run(dev, spec, 1, n, trials, seed=4)

    def inner(z, x):
        y = x + sigma * z
        return (sigma * z) ** 2 * min(1.0, math.exp((x * x - y * y) / 2)) * \
            stats.norm.pdf(z) * stats.norm.pdf(x)
    jump, _ = integrate.dblquad(inner, -10, 10, -12, 12, epsabs=1e-11)
    rho1 = 1 - jump / 2
    tr = sl.trace
    rho = np.mean([np.dot(t[:-1] - t.mean(), t[1:] - t.mean()) / np.dot(t - t.mean(), t - t.mean())
                   for t in tr])
    # spread over 32 chains of 2^14: ~0.005 per chain / sqrt(32)
    assert abs(rho - rho1) < 0.006, (rho, rho1)


def test_stationary_distribution_ks(dev):
    # 512 chains' states after 300 steps of burn-in: independent draws of pi
    spec = {"expr": "x[0]", "exact": 0.0, "domain": "real_line",
            "estimator": chain_spec(step=2.4, burn_in=300, start=3.0)}
    _, sl = run(dev, spec, 1, 1, 512, seed=8)
    assert stats.kstest(sl.trace[:, 0], "norm").pvalue > 1e-3
    # a Gamma(3) target on the half line, from the independence sampler (exponential)
    spec = {"expr": "x[0]", "exact": 3.0, "domain": "half_line",
            "estimator": {"type": "metropolis", "target": "x[0] * x[0] * exp(-x[0])",
                          "proposal": {"type": "independence", "warp": "exponential",
                                       "rate": 0.4}, "burn_in": 300}}
    _, sl = run(dev, spec, 1, 1, 512, seed=8)
    assert stats.kstest(sl.trace[:, 0], stats.gamma(3).cdf).pvalue > 1e-3


def sokal_direct(x, c=5.0):
    """Sokal's window, lag by lag (no FFT)."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    y = x - x.mean()
    g0 = np.dot(y, y) / n
    tau = 1.0
    for m in range(1, n):
        tau += 2 * np.dot(y[:n - m], y[m:]) / n / g0
        if m >= c * tau:
            return tau, m
    return tau, n - 1


def test_integrated_time_against_direct_and_ar1(dev):
    spec = dict(X2, estimator=chain_spec(step=0.3))
    _, sl = run(dev, spec, 1, 4096, 3, seed=6)
    tau, window = metropolis.integrated_time(sl.trace)
    for t in range(3):
        ref_tau, ref_m = sokal_direct(sl.trace[t])
        assert window[t] == ref_m
        assert tau[t] == pytest.approx(ref_tau, rel=1e-10)
    # AR(1) with phi: tau = (1 + phi) / (1 - phi) = 19 at phi = 0.9
    rng = np.random.default_rng(0)
    phi, n = 0.9, 1 << 15
    e = rng.standard_normal((16, n))
    x = np.zeros((16, n))
    x[:, 0] = e[:, 0] / math.sqrt(1 - phi * phi)
    for i in range(1, n):
        x[:, i] = phi * x[:, i - 1] + e[:, i]
    est, _ = metropolis.integrated_time(x)
    assert np.mean(est) == pytest.approx(19.0, rel=0.05)
    # batch means: direct, and its mean agrees with the true SE sqrt(tau var / n)
    bm = metropolis.batch_means_se(x)
    b = math.isqrt(n)
    a = n // b
    direct = [np.std([row[i * b:(i + 1) * b].mean() for i in range(a)], ddof=1) / math.sqrt(a)
              for row in x[:2]]
    np.testing.assert_allclose(bm[:2], direct, rtol=1e-12)
    true_se = math.sqrt(19.0 / (1 - phi * phi) / n)
    assert np.mean(bm) == pytest.approx(true_se, rel=0.15)
    assert np.isnan(metropolis.integrated_time(np.ones((1, 64)))[0][0])
    # a chain shorter than 50 autocorrelation times: no estimate
    short = x[:, :400]
    assert np.isnan(metropolis.integrated_time(short)[0]).mean() > 0.5
    assert np.isnan(metropolis.integrated_time(short, reliable=0)[0]).sum() == 0
    assert np.isnan(metropolis.batch_means_se(np.ones((1, 1)))[0])


@pytest.mark.parametrize("est, key, words", [
    ({"proposal": {"type": "random_walk", "step": 0.0}}, "estimator.proposal.step", "> 0"),
    ({"proposal": {"type": "random_walk", "step": -1}}, "estimator.proposal.step", "> 0"),
    ({"burn_in": -1}, "estimator.burn_in", "integer >= 0"),
    ({"burn_in": 2.5}, "estimator.burn_in", "integer >= 0"),
    ({"thin": 0}, "estimator.thin", "integer >= 1"),
    ({"proposal": {"type": "gibbs"}}, "estimator.proposal", "random_walk, independence"),
    ({"proposal": {"type": "independence"}}, "estimator.proposal.warp", "required"),
    ({"proposal": {"type": "independence", "warp": "cone"}}, "estimator.proposal.warp",
     "normal"),
    ({"proposal": {"type": "random_walk", "stp": 1}}, "estimator.proposal", "type, step"),
    ({"start": [1.0, 2.0]}, "estimator.start", "1 finite number"),
    ({"target": "-exp(-x[0] * x[0])"}, "estimator.target", "0 < pi < inf"),
    ({"target": "log(x[0])"}, "estimator.target", "0 < pi < inf"),
    ({"target": "exp(-y)"}, "estimator.target", ""),
    ({"diagnostics": "yes"}, "estimator.diagnostics", "true or false"),
])
def test_bad_input_names_the_key(dev, est, key, words):
    spec = dict(chain_spec(), **est)
    with pytest.raises(McqclError) as err:
        mcqcl.estimate(X2, "random", d=1, n=16, device=dev, estimator=spec)
    assert key in str(err.value) and words in str(err.value)


def test_density_negative_or_nan_where_the_chain_goes(dev):
    # positive at the start, negative for x > 1: the kernel counts it and the host refuses
    est = chain_spec(step=1.0, target="1.0 - x[0]")
    with pytest.raises(McqclError, match=r"estimator\.target: the density is negative or not "
                                         r"finite at \d+ point"):
        mcqcl.estimate(X2, "random", d=1, n=256, device=dev, estimator=est)
    est = chain_spec(step=1.0, target="sqrt(1.0 - x[0] * x[0])")   # NaN for |x| > 1
    with pytest.raises(McqclError, match="negative or not finite"):
        mcqcl.estimate(X2, "random", d=1, n=256, device=dev, estimator=est)
    # zero outside a support is a density (moves there are rejected)
    est = chain_spec(step=1.0, target="fabs(x[0]) < 1.0 ? 1.0 : 0.0")
    df = mcqcl.estimate({"expr": "x[0] * x[0]", "exact": 1 / 3, "domain": "real_line"},
                        "random", d=1, n=4096, trials=4, device=dev, estimator=est)
    assert abs(df["error"]).max() < 0.05


def test_other_samplers_are_refused(dev):
    with pytest.raises(McqclError, match="use sampler random"):
        mcqcl.estimate(X2, "sobol", d=1, n=16, randomize="owen", device=dev,
                       estimator=chain_spec())
    with pytest.raises(McqclError, match="flat domain"):
        mcqcl.estimate({"expr": "x[2]", "exact": 0.0, "domain": "sphere"}, "random", d=2,
                       n=16, device=dev, estimator=chain_spec())


def test_unbiased_and_rmse_inflated_by_the_autocorrelation_time(dev):
    # over 64 chains the chain average is within its standard error of E[x^2] = 1, and
    # the spread of the chain averages is sqrt(var(x^2) iat / N) (var = 2)
    n = 1 << 14
    df = mcqcl.estimate(X2, "random", d=1, n=n, trials=64, seed=21, device=dev,
                        estimator=chain_spec(step=0.5, burn_in=500))
    err = df["error"].to_numpy()
    iat = df["chain_iat"].median()
    assert iat > 5          # a small step: strongly correlated
    se = math.sqrt(2.0 * iat / n)
    assert abs(err.mean()) < 4 * se / math.sqrt(64)
    assert math.sqrt(np.mean(err ** 2)) == pytest.approx(se, rel=0.3)
    assert df["chain_batch_se"].median() == pytest.approx(se, rel=0.3)


def test_study_refuses_other_samplers_and_checks_expectations():
    from mcqcl.study.config import parse_study
    from mcqcl.errors import StudyError

    base = {"name": "m", "n": [64, 128], "samplers": ["random", {"name": "sobol",
                                                                   "randomize": "owen"}],
            "integrands": [dict(X2, name="x2", estimator=chain_spec())]}
    # (the integrand's one `estimator:` is named as written)
    with pytest.raises(StudyError, match=r"samplers\[1\]: integrands\[0\]\.estimator "
                                         r"is a metropolis estimator.*samplers: \[random\]"):
        parse_study(base)
    one = dict(base, samplers=["random"])
    parse_study(dict(one, expect=[{"estimator": "x", "iat": [1, 5]}]))
    for bad, key in [({"iat": [5, 1]}, r"expect\[0\]\.iat"),
                     ({"acceptance": 0.5}, r"expect\[0\]\.acceptance"),
                     ({"iat_inflation": [0.5, 2]}, r"expect\[0\]\.baseline"),
                     ({"iat": [1, 2], "baseline": {"estimator": "a"}}, r"expect\[0\]\.baseline"),
                     ({"iat_inflation": [0.5, 2], "baseline": {"foo": 1}},
                      r"expect\[0\]\.baseline")]:
        with pytest.raises(StudyError, match=key):
            parse_study(dict(one, expect=[bad]))


def test_chain_expectation_conditions():
    import pandas as pd
    from mcqcl.analysis import check_expectations

    # RMSE = C N^-1/2: C = 2 for the chain, 1 for independent draws; IAT 4 -> inflation 1
    slopes = pd.DataFrame([
        {"sampler": "random", "randomize": "none", "integrand": "a", "d": 1,
         "estimator": "chain", "slope": -0.5, "intercept": math.log(2.0), "ci_low": -0.6,
         "ci_high": -0.4, "n_hi": 4096, "status": "ok", "acceptance_rate": 0.44,
         "chain_iat": 4.0},
        {"sampler": "random", "randomize": "none", "integrand": "b", "d": 1,
         "estimator": "iid", "slope": -0.5, "intercept": 0.0, "ci_low": -0.6,
         "ci_high": -0.4, "n_hi": 4096, "status": "ok", "acceptance_rate": np.nan,
         "chain_iat": np.nan}])
    chk = check_expectations(slopes, [
        {"estimator": "chain", "acceptance": [0.4, 0.5]},
        {"estimator": "chain", "acceptance": [0.5, 0.6]},
        {"estimator": "chain", "iat": [3, 5]},
        {"estimator": "iid", "iat": [0, 100]},
        {"estimator": "chain", "iat_inflation": [0.9, 1.1], "baseline": {"estimator": "iid"}},
        {"estimator": "chain", "iat_inflation": [1.5, 3], "baseline": {"estimator": "iid"}},
        {"estimator": "chain", "iat_inflation": [0.9, 1.1], "baseline": {"estimator": "no"}},
    ])
    assert list(chk["passed"]) == [True, False, True, False, True, False, False]
    assert "not a metropolis cell" in chk["note"][3]
    assert "chain_iat 4: 1" in chk["note"][4]
    assert "matches 0 cells" in chk["note"][6]


@pytest.mark.slow
def test_metropolis_study_holds_its_expectations(tmp_path):
    """configs/metropolis.yaml (~1 min on 2 cores): slopes -1/2 for chains and direct
    sampling, (RMSE ratio)^2 = IAT, the step-size trade-off; the report's line."""
    from pathlib import Path

    from mcqcl.analysis.check import check_results

    path = Path(__file__).resolve().parent.parent / "configs" / "metropolis.yaml"
    out = mcqcl.run_study(path, tmp_path / "mh", quiet=True, make_plots=True)
    assert (out / "plots" / "chains_x2_chain_d1.png").is_file()
    assert not (out / "plots" / "chains_x2_direct_d1.png").exists()
    checks = check_results(out)
    assert len(checks) == 20 and checks.passed.all(), checks[~checks.passed].to_string()
    report = (out / "report.md").read_text()
    line = next(ln for ln in report.splitlines() if ln.startswith("**Metropolis chains**"))
    assert "rw step 0.25 (too small): acceptance 0.92" in line


def test_split_cells_equal_run_cell(dev):
    """The Dask executor's units (trial ranges, block slices that replay their chains)
    give a metropolis cell's trials.csv rows bit for bit, diagnostics included."""
    from mcqcl.execute import executor
    from mcqcl.study.config import parse_study
    from mcqcl.results.schema import TIMING_COLUMNS
    import pandas as pd

    data = {"name": "m", "seed": 4, "trials": 3, "n": {"powers_of_two": [0, 14]},
            "samplers": ["random"],
            "integrands": [dict(X2, name="x2", estimator=chain_spec(step=1.5, burn_in=50))]}
    cell, = parse_study(data).cells
    ref = executor.run_cell(cell, 4, dev)
    assert ref["chain_iat"].notna().sum() > 0
    for unit_samples in (4096, 3 * 4096):
        units = executor.plan_units(cell, unit_samples)
        assert len(units) > 1
        pieces = [(u.pass_index, executor.run_unit(u, 4, None)[0]) for u in units]
        got = executor.assemble_cell(cell, pieces[::-1])
        cols = [c for c in ref.columns if c not in TIMING_COLUMNS]
        pd.testing.assert_frame_equal(ref[cols], got[cols], check_exact=True)


def test_trace_counts_in_the_memory_limit(dev):
    from mcqcl.errors import McqclValueError
    with pytest.raises(McqclValueError, match="host memory"):
        mcqcl.estimate(X2, "random", d=1, n=1 << 22, trials=64, device=dev,
                       estimator=chain_spec(), max_memory=1 << 30)


def test_raw_opencl_target_only_as_trusted_code(dev):
    from mcqcl.study.config import parse_study
    from mcqcl.errors import StudyError

    est = chain_spec(step=2.0, target={"opencl": "exp(-0.5 * x[0] * x[0])"})
    study = {"name": "m", "n": [1024], "samplers": ["random"], "trials": 2,
             "integrands": [dict(X2, name="x2", estimator=est)]}
    with pytest.raises(StudyError, match="trusted"):
        parse_study(study)
    parse_study(study, trusted_code=True)
    raw = mcqcl.estimate(X2, "random", d=1, n=1024, trials=2, seed=1, device=dev, estimator=est)
    ours = mcqcl.estimate(X2, "random", d=1, n=1024, trials=2, seed=1, device=dev,
                          estimator=chain_spec(step=2.0))
    np.testing.assert_array_equal(raw["acceptance_rate"], ours["acceptance_rate"])
    np.testing.assert_allclose(raw["estimate"], ours["estimate"], rtol=1e-12)
    # the kernel checks a raw target at the start (the host cannot evaluate it)
    bad = chain_spec(target={"opencl": "x[0] - 1.0"})
    with pytest.raises(McqclError, match="negative or not finite"):
        mcqcl.estimate(X2, "random", d=1, n=16, device=dev, estimator=bad)


def test_chain_plot(tmp_path):
    import pandas as pd
    from mcqcl.report import plots

    rows = [{"sampler": "random", "randomize": "none", "integrand": "a", "d": 1, "n": n,
             "estimator": e, "rmse": 0.1, "acceptance_rate": acc, "chain_iat": iat}
            for e, acc, iat in [("small", 0.9, 40.0), ("mid", 0.44, 4.6), ("big", 0.05, 37.0)]
            for n in (64, 1024)]
    rows.append(dict(rows[0], estimator="is", acceptance_rate=np.nan, chain_iat=np.nan))
    summary = pd.DataFrame(rows)
    fig = plots.chain_plot(summary, integrand="a", d=1, path=tmp_path / "c.png")
    assert (tmp_path / "c.png").is_file()
    labels = sorted(t.get_text() for t in fig.axes[0].texts)
    assert labels == ["big", "mid", "small"]
    assert plots.chain_plot(summary[summary.estimator == "is"], integrand="a", d=1) is None


def test_non_finite_integrand_on_the_chain_warns(dev):
    est = chain_spec(step=1.0)
    with pytest.warns(mcqcl.SingularWarning, match="not finite at a state of the chain"):
        df = mcqcl.estimate({"expr": "log(x[0])", "exact": 0.0, "domain": "real_line"},
                            "random", d=1, n=64, device=dev, estimator=est)
    assert not np.isfinite(df["estimate"]).all()
