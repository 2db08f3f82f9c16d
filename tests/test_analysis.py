"""Tests of mcqcl.analysis (pure pandas/numpy; no OpenCL)."""

import math
import time

import numpy as np
import pandas as pd
import pytest

from mcqcl.analysis import (
    CELL_KEYS,
    accuracy_vs_time,
    check_expectations,
    efficiency,
    fit_slopes,
    summarize,
    theory_rate,
)

NS = 2 ** np.arange(4, 17)


def power_law_trials(p, *, C=1.0, T=64, ns=NS, seed=0, sampler="random",
                     randomize="none", integrand="gauss", d=2, exact=1.0,
                     common_z=False, seconds_scale=1e-9):
    """error_t(N) = C N^p z_t with z iid N(0,1) (independent per N unless common_z)."""
    rng = np.random.default_rng(seed)
    z_common = rng.standard_normal(T)
    rows = []
    for n in ns:
        z = z_common if common_z else rng.standard_normal(T)
        err = C * float(n) ** p * z
        for t in range(T):
            rows.append((sampler, randomize, integrand, d, int(n), t,
                         exact + err[t], exact, err[t], seconds_scale * n))
    return pd.DataFrame(rows, columns=CELL_KEYS + ["n", "trial", "estimate", "exact",
                                                   "error", "seconds"])


def deterministic_trials(fn, ns=NS, sampler="sobol", randomize="none",
                         integrand="smooth", d=3, exact=2.0):
    rows = []
    for n in ns:
        e = fn(float(n))
        rows.append((sampler, randomize, integrand, d, int(n), 0, exact + e, exact, e, 1e-8 * n))
    return pd.DataFrame(rows, columns=CELL_KEYS + ["n", "trial", "estimate", "exact",
                                                   "error", "seconds"])


# ----------------------------------------------------------------------------
# fit_slopes
# ----------------------------------------------------------------------------
@pytest.mark.parametrize("p", [-0.5, -1.0, -1.5])
def test_power_law_slope_recovered(p):
    tr = power_law_trials(p, seed=1)
    s = fit_slopes(tr)
    assert len(s) == 1
    r = s.iloc[0]
    assert r["method"] == "bootstrap"
    assert abs(r["slope"] - p) < 0.05
    # CI brackets the estimate with a plausible width (coverage of p itself
    # is a 95% event per data set and is tested over many sets below)
    assert r["ci_low"] < r["slope"] < r["ci_high"]
    assert 0.005 < r["ci_high"] - r["ci_low"] < 0.2
    assert r["n_points"] == len(NS) and r["n_lo"] == NS[0] and r["n_hi"] == NS[-1]
    assert r["note"] == ""


def test_common_z_gives_exact_slope():
    # the same z_t at every N: RMSE(N) is exactly C N^p sqrt(mean z^2)
    tr = power_law_trials(-1.0, common_z=True, seed=3)
    r = fit_slopes(tr).iloc[0]
    assert r["slope"] == pytest.approx(-1.0, abs=1e-12)
    assert r["r2"] == pytest.approx(1.0)


def test_bootstrap_ci_coverage():
    p = -1.0
    cover = 0
    n_sets = 40
    frames = [power_law_trials(p, seed=100 + k, d=k + 1) for k in range(n_sets)]
    s = fit_slopes(pd.concat(frames, ignore_index=True), n_boot=500)
    assert len(s) == n_sets
    cover = int(((s["ci_low"] <= p) & (p <= s["ci_high"])).sum())
    assert cover / n_sets >= 0.85


def test_bootstrap_reproducible_and_seeded():
    tr = power_law_trials(-0.5, seed=5)
    a = fit_slopes(tr, seed=7)
    b = fit_slopes(tr, seed=7)
    c = fit_slopes(tr, seed=8)
    pd.testing.assert_frame_equal(a, b)
    assert a["ci_low"].iloc[0] != c["ci_low"].iloc[0]
    # a cell's CI does not depend on other cells in the frame
    other = power_law_trials(-1.0, seed=6, sampler="jittered")
    both = fit_slopes(pd.concat([tr, other], ignore_index=True), seed=7)
    row = both[both["sampler"] == "random"].iloc[0]
    assert row["ci_low"] == a["ci_low"].iloc[0]


def test_confidence_level_width():
    tr = power_law_trials(-0.5, seed=9)
    w90 = fit_slopes(tr, confidence=0.90).eval("ci_high - ci_low").iloc[0]
    w99 = fit_slopes(tr, confidence=0.99).eval("ci_high - ci_low").iloc[0]
    assert w99 > w90 > 0
    with pytest.raises(ValueError):
        fit_slopes(tr, confidence=1.5)


def test_deterministic_cell_ols():
    tr = deterministic_trials(lambda n: 3.0 * n ** -2)
    r = fit_slopes(tr).iloc[0]
    assert r["method"] == "ols"
    assert abs(r["slope"] + 2.0) < 1e-10
    assert r["intercept"] == pytest.approx(math.log(3.0), abs=1e-9)
    assert abs(r["ci_low"] + 2.0) < 1e-8 and abs(r["ci_high"] + 2.0) < 1e-8


def test_deterministic_ols_ci_matches_t_interval():
    from scipy import stats
    rng = np.random.default_rng(0)
    noise = dict(zip(NS, rng.uniform(0.5, 2.0, len(NS))))
    tr = deterministic_trials(lambda n: -noise[int(n)] * n ** -1.0)
    r = fit_slopes(tr).iloc[0]
    x, y = np.log(NS.astype(float)), np.log(np.array([noise[n] for n in NS]) * NS ** -1.0)
    lr = stats.linregress(x, y)
    t = stats.t.ppf(0.975, len(NS) - 2)
    assert r["slope"] == pytest.approx(lr.slope, rel=1e-12)
    assert r["ci_low"] == pytest.approx(lr.slope - t * lr.stderr, rel=1e-10)
    assert r["ci_high"] == pytest.approx(lr.slope + t * lr.stderr, rel=1e-10)


def test_window_respected():
    # slope -0.5 for N <= 256, -1.5 beyond (continuous at 256)
    def f(n):
        return n ** -0.5 if n <= 256 else 256 ** -0.5 * (n / 256) ** -1.5
    tr = deterministic_trials(f)
    lo = fit_slopes(tr, n_max=256).iloc[0]
    hi = fit_slopes(tr, n_min=256).iloc[0]
    assert lo["slope"] == pytest.approx(-0.5, abs=1e-10)
    assert hi["slope"] == pytest.approx(-1.5, abs=1e-10)
    assert (lo["n_lo"], lo["n_hi"], lo["n_points"]) == (16, 256, 5)
    assert (hi["n_lo"], hi["n_hi"], hi["n_points"]) == (256, 2 ** 16, 9)


def test_insufficient_points():
    tr = power_law_trials(-0.5, seed=2)
    r = fit_slopes(tr, n_min=1000, n_max=2000).iloc[0]   # only N = 1024
    assert r["method"] == "insufficient" and math.isnan(r["slope"])
    r = fit_slopes(tr, n_min=10 ** 6).iloc[0]              # nothing in window
    assert r["method"] == "insufficient" and r["n_points"] == 0


def test_zero_rmse_dropped():
    tr = deterministic_trials(lambda n: 0.0 if n == 64 else 5.0 * n ** -1.0)
    r = fit_slopes(tr).iloc[0]
    assert r["method"] == "ols"
    assert r["slope"] == pytest.approx(-1.0, abs=1e-10)
    assert r["n_points"] == len(NS) - 1
    assert "zero RMSE" in r["note"] and "64" in r["note"]
    # stochastic cell where all trials hit exactly at one N
    st = power_law_trials(-0.5, seed=4, T=8)
    st.loc[st["n"] == 128, "error"] = 0.0
    r = fit_slopes(st).iloc[0]
    assert r["method"] == "bootstrap" and "zero RMSE" in r["note"]
    assert r["n_points"] == len(NS) - 1


def test_nan_error_dropped():
    tr = power_law_trials(-0.5, seed=4, T=8)
    tr["exact"] = np.nan
    tr["error"] = np.nan
    r = fit_slopes(tr).iloc[0]
    assert r["method"] == "insufficient" and "NaN" in r["note"]


def test_extra_cell_keys():
    a = power_law_trials(-0.5, seed=1).assign(estimator="plain")
    b = power_law_trials(-1.0, seed=2).assign(estimator="cv")
    tr = pd.concat([a, b], ignore_index=True)
    s = fit_slopes(tr, cell_keys=CELL_KEYS + ["estimator"])
    assert len(s) == 2 and "estimator" in s
    got = dict(zip(s["estimator"], s["slope"]))
    assert got["plain"] == pytest.approx(-0.5, abs=0.05)
    assert got["cv"] == pytest.approx(-1.0, abs=0.05)
    # absent keys are ignored
    s2 = fit_slopes(a.drop(columns=["randomize"]), cell_keys=CELL_KEYS + ["nope"])
    assert "randomize" not in s2 and "nope" not in s2 and len(s2) == 1


def test_bootstrap_speed():
    frames = [power_law_trials(-1.0, T=32, ns=2 ** np.arange(4, 14), seed=k, d=k + 1)
              for k in range(20)]
    tr = pd.concat(frames, ignore_index=True)
    t0 = time.perf_counter()
    s = fit_slopes(tr, n_boot=1000)
    dt = time.perf_counter() - t0
    assert len(s) == 20
    assert dt < 1.0, dt


# ----------------------------------------------------------------------------
# summarize
# ----------------------------------------------------------------------------
def small_frame():
    rng = np.random.default_rng(11)
    rows = []
    for sampler, d in [("random", 2), ("sobol", 3)]:
        for n in (16, 64):
            for t in range(5):
                est = 0.5 + rng.normal(scale=0.1)
                rows.append((sampler, "none", "f", d, n, t, est, 0.5, est - 0.5,
                             rng.uniform(1e-3, 2e-3)))
    return pd.DataFrame(rows, columns=CELL_KEYS + ["n", "trial", "estimate", "exact",
                                                   "error", "seconds"])


def test_summarize_matches_numpy():
    tr = small_frame()
    s = summarize(tr)
    assert len(s) == 4
    for _, r in s.iterrows():
        g = tr[(tr["sampler"] == r["sampler"]) & (tr["n"] == r["n"])]
        est, err, sec = g["estimate"].to_numpy(), g["error"].to_numpy(), g["seconds"].to_numpy()
        T = len(g)
        rmse = np.sqrt(np.mean(err ** 2))
        assert r["trials"] == T
        assert r["mean"] == pytest.approx(est.mean(), rel=1e-14)
        assert r["bias"] == pytest.approx(est.mean() - 0.5, rel=1e-12, abs=1e-15)
        assert r["std"] == pytest.approx(np.std(est, ddof=1), rel=1e-12)
        assert r["rmse"] == pytest.approx(rmse, rel=1e-14)
        se = np.std(err ** 2, ddof=1) / np.sqrt(T) / (2 * rmse)
        assert r["rmse_se"] == pytest.approx(se, rel=1e-12)
        assert r["rel_rmse"] == pytest.approx(rmse / 0.5, rel=1e-14)
        assert r["abs_error_median"] == pytest.approx(np.median(np.abs(err)), rel=1e-14)
        assert r["seconds_per_trial"] == pytest.approx(sec.mean(), rel=1e-14)
        assert r["samples_per_second"] == pytest.approx(r["n"] / sec.mean(), rel=1e-14)
        assert r["exact"] == 0.5
    assert list(s.columns[:5]) == CELL_KEYS + ["n"]


def test_summarize_no_cancellation():
    rng = np.random.default_rng(3)
    noise = rng.normal(scale=1e-3, size=1000)
    x = 1e9 + noise
    tr = pd.DataFrame({"sampler": "random", "randomize": "none", "integrand": "f", "d": 1,
                       "n": 8, "trial": np.arange(x.size), "estimate": x, "exact": 1e9,
                       "error": x - 1e9, "seconds": 1.0})
    s = summarize(tr).iloc[0]
    ref = np.std(x - 1e9, ddof=1)          # x - 1e9 is exact in floating point
    assert s["std"] == pytest.approx(ref, rel=1e-8)
    naive = math.sqrt(abs(np.mean(x ** 2) - np.mean(x) ** 2) * x.size / (x.size - 1))
    assert abs(naive - ref) > 1e-2 * ref   # the naive formula would fail this test


def test_summarize_edge_cases():
    tr = small_frame().query("trial == 0 and n == 16 and sampler == 'random'").copy()
    s = summarize(tr).iloc[0]
    assert s["trials"] == 1 and math.isnan(s["std"]) and math.isnan(s["rmse_se"])
    tr2 = small_frame()
    tr2["exact"] = 0.0
    assert summarize(tr2)["rel_rmse"].isna().all()
    tr3 = small_frame()
    tr3["exact"] = np.nan
    tr3["error"] = np.nan
    s3 = summarize(tr3)
    assert s3["rmse"].isna().all() and s3["rel_rmse"].isna().all()
    assert s3["mean"].notna().all()


# ----------------------------------------------------------------------------
# theory_rate
# ----------------------------------------------------------------------------
def test_theory_rate_table():
    assert theory_rate("random", "none", "f", 4) == (-0.5, "MC: N^-1/2")
    assert theory_rate("jittered", "none", "f", 4)[0] == pytest.approx(-0.75)
    # Kensler's correlated multi-jittering has no proven rate (shared sub-cell offsets);
    # the padded pairs of d > 2 give N^-1/2
    rate, desc = theory_rate("multi_jittered", "none", "f", 2)
    assert math.isnan(rate) and "correlated" in desc
    assert theory_rate("multi_jittered", "none", "f", 4)[0] == -0.5
    assert theory_rate("lattice", "shift_baker", "f", 3)[0] == -2.0
    assert theory_rate("latin_hypercube", "none", "f", 5)[0] == -0.5
    for s in ("halton", "sobol", "hammersley", "lattice"):
        assert theory_rate(s, "none", "f", 3)[0] == -1.0
        assert "QMC" in theory_rate(s, None, "f", 3)[1]
    for r in ("shift", "permute_digits"):
        rate, desc = theory_rate("halton", r, "f", 3)
        assert rate == -1.0 and desc.startswith("RQMC")
    # Faure's permutations are deterministic: the QMC theory of a fixed point set
    rate, desc = theory_rate("halton", "faure", "f", 3)
    assert rate == -1.0 and desc.startswith("QMC")
    assert theory_rate("sobol", "owen", "f", 3)[0] == -1.5
    assert theory_rate("sobol", "lms", "f", 3)[0] == -1.5
    rate, desc = theory_rate("sobol", "owen", "genz_continuous", 3)
    assert rate == -1.0 and "smoothness" in desc
    rate, desc = theory_rate("sobol", "owen", "genz_discontinuous", 4)
    assert rate == pytest.approx(-0.5 - 1 / 8) and "1/(2d)" in desc
    r, desc = theory_rate("nope", "none", "f", 2)
    assert math.isnan(r) and desc == "unknown"


# ----------------------------------------------------------------------------
# accuracy_vs_time / efficiency
# ----------------------------------------------------------------------------
def test_accuracy_vs_time_power_law():
    # rmse = 2 N^-1 exactly (common z scaled), seconds = 1e-6 N^0.8
    ns = 2 ** np.arange(4, 13)
    rows = []
    for n in ns:
        for t, z in enumerate([-1.0, 1.0]):
            rows.append(("sobol", "owen", "f", 2, int(n), t, 2.0 / n * z + 1, 1.0,
                         2.0 / n * z, 1e-6 * n ** 0.8))
    tr = pd.DataFrame(rows, columns=CELL_KEYS + ["n", "trial", "estimate", "exact",
                                                 "error", "seconds"])
    summ = summarize(tr)
    slopes = fit_slopes(tr)
    assert slopes["slope"].iloc[0] == pytest.approx(-1.0, abs=1e-12)
    targets = (1e-2, 1e-3, 1e-4, 1.0)
    acc = accuracy_vs_time(summ, slopes, targets=targets)
    assert len(acc) == len(targets)
    for _, r in acc.iterrows():
        n_exp = 2.0 / r["target_rmse"]
        if n_exp < ns[0]:
            # Met at the smallest N already (issue 16): that N, marked an upper bound,
            # not a backward extrapolation to N = 2 that nobody measured.
            assert r["n_needed"] == ns[0] and r["upper_bound"] and not r["extrapolated"]
            assert r["seconds_needed"] == pytest.approx(1e-6 * ns[0] ** 0.8, rel=1e-10)
            continue
        assert not r["upper_bound"]
        assert r["n_needed"] == pytest.approx(n_exp, rel=1e-10)
        if n_exp > ns[-1]:   # beyond the timings: at least proportional to N
            want = 1e-6 * ns[-1] ** 0.8 * (n_exp / ns[-1])
        else:
            want = 1e-6 * n_exp ** 0.8
        assert r["seconds_needed"] == pytest.approx(want, rel=1e-10)
        inside = ns[0] <= n_exp <= ns[-1]
        assert bool(r["extrapolated"]) == (not inside)
    assert acc["extrapolated"].dtype == bool
    # no usable slope -> NaN when extrapolation needed
    bad = slopes.assign(slope=np.nan)
    acc2 = accuracy_vs_time(summ, bad, targets=(1e-5, 1e-2))
    assert math.isnan(acc2["n_needed"].iloc[0]) and acc2["extrapolated"].iloc[0]
    assert acc2["n_needed"].iloc[1] == pytest.approx(200.0)


def test_efficiency():
    s = summarize(small_frame())
    e = efficiency(s)
    assert "efficiency" not in s
    np.testing.assert_allclose(e["efficiency"], 1 / (s["rmse"] ** 2 * s["seconds_per_trial"]))


# ----------------------------------------------------------------------------
# check_expectations
# ----------------------------------------------------------------------------
def slopes_table():
    return pd.DataFrame({
        "sampler": ["random", "random", "sobol"],
        "randomize": ["none", "none", "owen"],
        "integrand": ["f", "g", "f"],
        "d": [2, 4, 2],
        "slope": [-0.50, -0.47, -1.45],
        "intercept": 0.0,
        "ci_low": [-0.53, -0.60, -1.52],
        "ci_high": [-0.47, -0.40, -1.38],
        "r2": 1.0, "n_lo": 16, "n_hi": 65536, "n_points": 13,
        "method": "bootstrap", "note": "",
    })


def test_check_expectations_pass_fail_nomatch():
    sl = slopes_table()
    res = check_expectations(sl, [
        {"sampler": "random", "slope": [-0.56, -0.44]},
        {"sampler": "sobol", "randomize": "owen", "slope_below": -1.4},
        {"sampler": "sobol", "slope_above": -1.2},
        {"sampler": "halton", "slope_below": -0.9},
        {"d": 4, "slope": [-0.56, -0.44], "use": "ci"},
        {"sampler": "random", "slope": [-0.56, -0.44], "use": "ci"},
        {"slope_below": 0},
    ])
    r0 = res[res["expectation"] == 0]
    assert len(r0) == 2 and r0["passed"].all()
    assert r0["condition"].iloc[0] == "slope in [-0.56, -0.44]"
    assert res[res["expectation"] == 1]["passed"].item()
    assert not res[res["expectation"] == 2]["passed"].item()
    r3 = res[res["expectation"] == 3]
    assert len(r3) == 1 and not r3["passed"].item() and r3["note"].item() == "matches no cell"
    # point estimate -0.47 is inside but CI [-0.60, -0.40] is not
    assert not res[res["expectation"] == 4]["passed"].item()
    r5 = res[res["expectation"] == 5].set_index("integrand")["passed"]
    assert r5["f"] and not r5["g"]
    assert len(res[res["expectation"] == 6]) == 3
    assert res["passed"].dtype == bool
    for c in ["expectation", "selector", *CELL_KEYS, "slope", "ci_low", "ci_high",
              "condition", "passed"]:
        assert c in res.columns
    assert "sampler=sobol" in res[res["expectation"] == 1]["selector"].item()


def test_check_expectations_nan_slope_fails():
    sl = slopes_table()
    sl.loc[0, ["slope", "ci_low", "ci_high"]] = np.nan
    res = check_expectations(sl, [{"sampler": "random", "integrand": "f", "slope_below": 0}])
    assert not res["passed"].item()


def test_check_expectations_validation():
    sl = slopes_table()
    with pytest.raises(ValueError, match="samplr"):
        check_expectations(sl, [{"samplr": "random", "slope_below": 0}])
    with pytest.raises(ValueError, match="slope_below"):
        check_expectations(sl, [{"slope": [-1, 0], "slope_below": 0}])
    with pytest.raises(ValueError, match="condition"):
        check_expectations(sl, [{"sampler": "random"}])
    with pytest.raises(ValueError, match="use"):
        check_expectations(sl, [{"slope_below": 0, "use": "maybe"}])
    with pytest.raises(ValueError, match="slope"):
        check_expectations(sl, [{"slope": [0]}])


def test_end_to_end_expectation_from_fit():
    tr = pd.concat([power_law_trials(-0.5, seed=21),
                    power_law_trials(-1.5, seed=22, sampler="sobol", randomize="owen")],
                   ignore_index=True)
    res = check_expectations(fit_slopes(tr), [
        {"sampler": "random", "slope": [-0.56, -0.44], "use": "ci"},
        {"sampler": "sobol", "randomize": "owen", "slope_below": -1.3},
    ])
    assert res["passed"].all()


def test_rounding_floor_is_excluded_from_fits():
    import pandas as pd

    from mcqcl.analysis import fit_slopes

    ns = [2**k for k in range(4, 12)]
    errs = [1e-2 * n**-4.0 for n in ns]  # the last N is below the rounding floor
    df = pd.DataFrame({"sampler": "gauss_legendre", "randomize": "none", "integrand": "f",
                       "d": 1, "n": ns, "trial": 0, "exact": 1.0, "error": errs,
                       "estimate": [1 + e for e in errs], "seconds": 1e-3})
    fit = fit_slopes(df).iloc[0]
    assert fit.slope == pytest.approx(-4.0, abs=1e-9) and fit.n_hi == 1024
    assert "rounding floor" in fit.note


def test_crossover_of_monte_carlo_and_a_flat_rule():
    import numpy as np
    import pandas as pd

    from mcqcl.analysis import crossover, fit_slopes, summarize

    rng = np.random.default_rng(0)
    rows = []
    for n in [2**k for k in range(4, 15)]:
        for t in range(16):
            rows.append(("random", "none", n, t, n**-0.5 * rng.standard_normal()))
        rows.append(("trapezoid", "none", n, 0, 0.05 * n**-0.25))  # flat: MC wins later
    df = pd.DataFrame(rows, columns=["sampler", "randomize", "n", "trial", "error"])
    df["integrand"], df["d"], df["exact"], df["seconds"] = "f", 8, 1.0, 1e-3
    df["estimate"] = 1.0 + df.error
    summary = summarize(df)
    cross = crossover(summary, fit_slopes(df))
    row = cross.iloc[0]
    # 0.05 N^-1/4 = N^-1/2 at N = 20^4 = 160000, beyond the data: extrapolated.
    assert row.sampler == "trapezoid" and row.extrapolated and row.baseline_wins_above
    assert 3e4 < row.n_crossover < 1e6


# ----------------------------------------------------------------------------
# robust statistics, fit status, heavy-tail and status expectations
# ----------------------------------------------------------------------------
def test_summarize_robust_columns_added_after_the_old_ones():
    tr = power_law_trials(-0.5, seed=12, T=32, ns=NS[:4])
    s = summarize(tr)
    old = ["n", "trials", "exact", "mean", "bias", "std", "rmse", "rmse_se", "rel_rmse",
           "abs_error_median", "seconds_per_trial", "samples_per_second"]
    assert list(s.columns[:len(CELL_KEYS) + len(old)]) == CELL_KEYS + old
    for _, r in s.iterrows():
        a = np.abs(tr[tr["n"] == r["n"]]["error"].to_numpy())
        for q, col in [(0.25, "abs_error_q25"), (0.75, "abs_error_q75"),
                       (0.90, "abs_error_q90")]:
            assert r[col] == pytest.approx(np.quantile(a, q), rel=1e-14)
        assert r["abs_error_max"] == a.max()
        from scipy import stats
        e = tr[tr["n"] == r["n"]]["error"].to_numpy()
        assert r["error_kurtosis"] == pytest.approx(stats.kurtosis(e, fisher=False), rel=1e-10)
        assert r["tail_z"] == pytest.approx(stats.kurtosistest(e).statistic, rel=1e-10)
    assert s["heavy_tail"].dtype == "boolean"


def test_fit_slopes_status_columns():
    s = fit_slopes(power_law_trials(-1.0, seed=13))
    r = s.iloc[0]
    assert list(s.columns[-5:]) == ["status", "heavy_tail", "slope_median",
                                    "acceptance_rate", "chain_iat"]   # appended in order
    assert r["status"] == "ok" and r["note"] == "" and not r["heavy_tail"]
    assert r["slope_median"] == pytest.approx(-1.0, abs=0.06)
    # deterministic cells: one trial, no heavy-tail test, median = |error|
    d = fit_slopes(deterministic_trials(lambda n: 3.0 * n ** -2)).iloc[0]
    assert d["status"] == "ok" and d["heavy_tail"] is pd.NA
    assert d["slope_median"] == pytest.approx(-2.0, abs=1e-10)


def test_check_expectations_heavy_tail_and_status():
    sl = slopes_table().assign(status=["ok", "heavy_tail", "plateau"],
                               heavy_tail=pd.array([False, True, pd.NA], dtype="boolean"),
                               slope_median=np.nan)
    sl.loc[2, "slope"] = np.nan
    res = check_expectations(sl, [
        {"integrand": "g", "heavy_tail": True},
        {"integrand": "f", "sampler": "random", "heavy_tail": True},
        {"sampler": "sobol", "heavy_tail": False},        # NA: not tested -> fails
        {"sampler": "sobol", "status": "plateau"},
        {"sampler": "random", "status": ["ok", "heavy_tail"]},
        {"sampler": "random", "integrand": "f", "status": "plateau"},
    ])
    by = res.groupby("expectation")["passed"].apply(list).to_dict()
    assert by == {0: [True], 1: [False], 2: [False], 3: [True], 4: [True, True], 5: [False]}
    assert "not tested" in res[res["expectation"] == 2]["note"].item()
    assert res[res["expectation"] == 4]["condition"].iloc[0] == "status ok or heavy_tail"
    assert "status is ok" in res[res["expectation"] == 5]["note"].item()
    # as read back from slopes.csv: strings and NaN
    csv = sl.assign(heavy_tail=["False", "True", np.nan])
    again = check_expectations(csv, [{"integrand": "g", "heavy_tail": True},
                                     {"sampler": "sobol", "heavy_tail": False}])
    assert again["passed"].tolist() == [True, False]
    with pytest.raises(ValueError, match="heavy_tail"):
        check_expectations(sl, [{"heavy_tail": "yes"}])
    with pytest.raises(ValueError, match="not a fit status"):
        check_expectations(sl, [{"status": "fine"}])


def test_study_file_validates_new_conditions():
    from mcqcl.study.config import StudyError, parse_study

    base = {"name": "x", "n": [16, 64], "samplers": ["random"], "integrands": ["genz_gaussian"]}
    parse_study(dict(base, expect=[{"heavy_tail": True}, {"status": ["ok", "plateau"]}]))
    with pytest.raises(StudyError, match=r"expect\[0\]\.heavy_tail"):
        parse_study(dict(base, expect=[{"heavy_tail": "true"}]))
    with pytest.raises(StudyError, match=r"expect\[0\]\.status.*zero_error"):
        parse_study(dict(base, expect=[{"status": "exact"}]))


def test_theory_rate_knows_what_an_estimator_does_to_smoothness():
    # rejection loses the point set's structure; a cone's edge is a jump in the uniforms
    assert theory_rate("sobol", "owen", "f", 2, estimator="is:disk_rejection")[0] == -0.5
    assert theory_rate("random", "none", "f", 2, estimator="is:disk_rejection")[0] == -0.5
    cone = "mis_power:cosine_hemisphere+cone(cos_theta_max=0.98)"
    assert theory_rate("sobol", "owen", "f", 4, estimator=cone)[0] == pytest.approx(-0.625)
    # the cosine hemisphere is the concentric disk map lifted: a kink along the diagonals
    assert theory_rate("sobol", "owen", "f", 2, estimator="is:cosine_hemisphere")[0] == -1.0
    assert theory_rate("sobol", "owen", "f", 2, estimator="is:uniform_hemisphere")[0] == -1.5
    assert theory_rate("sobol", "owen", "f", 2) == theory_rate("sobol", "owen", "f", 2,
                                                               estimator="mc")


def test_t_and_normal_quantiles_are_scipy_stats_own():
    # the analysis avoids importing scipy.stats (issue 18) by calling the special
    # functions scipy.stats' t and norm are made of: the same numbers, bit for bit
    from scipy import special, stats

    from mcqcl.analysis.slopes import t_ppf, t_sf

    for df in (1, 2, 3, 5, 17, 120, 1e6):
        for q in (1e-9, 0.005, 0.025, 0.5, 0.8, 0.975, 0.995):
            assert t_ppf(q, df) == float(stats.t.ppf(q, df))
        for x in (0.0, 0.3, 1.96, 7.5, 40.0):
            assert t_sf(x, df) == float(stats.t.sf(x, df))
    for q in (1e-12, 1e-4, 0.01, 0.05, 0.4):
        assert float(-special.ndtri(q)) == float(stats.norm.isf(q))


def test_slope_stderr_is_linregress_own():
    # the deterministic cells' slope interval, without importing scipy.stats: the
    # standard error linregress computes, bit for bit (noisy, exact, two-point, flat and
    # anti-correlated data)
    import numpy as np
    from scipy import stats

    from mcqcl.analysis.slopes import slope_stderr

    rng = np.random.default_rng(3)
    cases = []
    for k in (2, 3, 4, 7, 13, 40):
        x = np.log(2.0 ** np.arange(4, 4 + k))
        cases += [(x, -1.5 * x + rng.normal(0, s, k)) for s in (1e-3, 0.3, 3.0)]
        cases += [(x, -x + 2.0), (x, np.full(k, 0.25)), (x, x * 1e-300), (x, -x[::-1] * 7)]
    for x, y in cases:
        want = stats.linregress(x, y).stderr
        got = slope_stderr(x, y)
        assert (np.isnan(want) and np.isnan(got)) or got == float(want), (x, y, got, want)


def test_a_study_start_does_not_import_scipy_stats():
    import subprocess
    import sys

    code = ("import sys; from mcqcl.cli import main; import mcqcl.execute.runner; "
            "print('scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False"
