"""Numerical hazards under test: each case would fail on naive code.

On the device: accumulation, points in [0, 1), index width, singular boundary points,
heavy-tailed replicate errors, and configs/stability.yaml end to end (~7 s). On the
host: variances and kurtosis without cancellation, the heavy-tail flag and its
false-alarm rate, and slope fits that must refuse (zero error, rounding floor,
infinite errors, two points, plateaus) or flag (pre-asymptotic windows).

The heaviest case (2^30 samples) is marked ``slow``; it still runs in CI (~2 s here).
"""
from fractions import Fraction

import numpy as np
import pytest
from scipy.stats import qmc

import mcqcl
from mcqcl.errors import McqclError
from mcqcl.catalog.registry import SAMPLERS


# ---- accumulation ---------------------------------------------------------------------
@pytest.mark.slow
def test_2_30_samples_compensated(dev):
    """A plain double running sum of 2^30 terms ~0.1 loses ~1e-8 relative; the block
    Neumaier sums and the double-double tree keep the constant exact and a smooth
    estimate at its QMC accuracy."""
    n = 2**30
    df = mcqcl.estimate({"expr": "0.1", "exact": 0.1}, "sobol", d=1, n=[2**20, n],
                        device=dev)
    assert (df.estimate == 0.1).all()
    df = mcqcl.estimate({"expr": "x[0]", "exact": 0.5}, "sobol", d=1, n=n, device=dev)
    # Sobol in 1-D at N = 2^30: the points are exactly i / 2^30, so the mean is exactly
    # 1/2 - 2^-31 and the error must be that, to the last bit.
    assert df.error.item() == -(2.0**-31)


@pytest.mark.parametrize("n", [1, 3, 4095, 4096, 4097, 12289, 2**17 + 1])
def test_constant_integrand_exact_for_every_sampler(dev, n):
    for name, s in SAMPLERS.items():
        if s.grid:
            continue
        rnd = s.randomizations[-1]
        df = mcqcl.estimate({"expr": "0.3", "exact": 0.3}, name, d=3, n=n, trials=2,
                            randomize=rnd, device=dev)
        assert (df.estimate == 0.3).all(), (name, rnd, df.estimate.tolist())


# ---- conversion to [0, 1) -----------------------------------------------------------------
def test_sobol_top_digits_clamp_below_one(dev):
    """Digits all ones (shift/scramble can produce them) map to 1 - 2^-53, not 1."""
    pts = mcqcl.points("sobol", 1 << 14, 8, randomize="owen", seed=123, device=dev)
    assert pts.max() <= 1 - 2.0**-53


# ---- index width ----------------------------------------------------------------------
def test_sobol_beyond_2_32_matches_scipy_64_bits(dev):
    """scipy cannot fast-forward past 2^32 (an OverflowError in its Cython), so the
    oracle is scipy's own 64-bit direction numbers (``bits=64``) XOR-ed by the Gray code
    in Python integers; the first 53 of 64 digits must agree exactly."""
    d, start, n = 4, 2**33 + 5, 64
    sv = qmc.Sobol(d, scramble=False, bits=64)._sv
    ref = np.empty((n, d))
    for r, i in enumerate(range(start, start + n)):
        g = i ^ (i >> 1)
        for j in range(d):
            x = 0
            for k in range(64):
                if g >> k & 1:
                    x ^= int(sv[j, k])
            ref[r, j] = (x >> 11) * 2.0**-53
    ours = mcqcl.points("sobol", n, d, start=start, device=dev)
    np.testing.assert_array_equal(ours, ref)
    assert len(np.unique(ours[:, 0])) == n
    # 32-bit digits would make these collide with the points 2^33 earlier:
    assert not np.array_equal(ours, mcqcl.points("sobol", n, d, start=5, device=dev))


def test_sobol_index_2_40_estimate_block_alignment(dev):
    """Blocks far from zero: the stream's start at a 64-bit index is the direct formula."""
    a = mcqcl.points("sobol", 8, 3, start=2**40, randomize="shift", seed=1, device=dev)
    b = np.stack([mcqcl.points("sobol", 1, 3, start=2**40 + i, randomize="shift", seed=1,
                               device=dev)[0] for i in range(8)])
    np.testing.assert_array_equal(a, b)


def test_grid_sizes_refuse_overflow():
    with pytest.raises(McqclError, match="overflows 64-bit"):
        SAMPLERS["jittered"].design(2**70, 2)
    with pytest.raises(McqclError, match="overflows 64-bit"):
        SAMPLERS["trapezoid"].design(10**30, 3)


# ---- radical inverse ------------------------------------------------------------------
def _radical_inverse_exact(i: int, b: int) -> Fraction:
    x, f = Fraction(0), Fraction(1, b)
    while i:
        i, r = divmod(i, b)
        x += r * f
        f /= b
    return x


@pytest.mark.parametrize("start", [2**62 - 3, 2**53 + 1, 2**32 - 2])
def test_radical_inverse_large_index_and_bases(dev, start):
    d = 1000  # bases up to 7919
    pts = mcqcl.points("halton", 3, d, start=start, device=dev)
    from mcqcl.catalog.tables import first_primes

    bases = first_primes(d)
    for row, i in zip(pts, range(start, start + 3)):
        for j in [0, 1, 2, 10, 500, 999]:
            exact = _radical_inverse_exact(i, int(bases[j]))
            assert row[j] < 1.0
            # scipy's arithmetic (repeated division of 1/b) errs by a few ulps per digit.
            assert abs(Fraction(row[j]) - exact) < Fraction(1, 2**48), (i, j)


# ---- boundary points ------------------------------------------------------------------
def test_singular_integrand_at_the_origin_point(dev):
    """Unrandomized Sobol and Halton start at the origin: 1/sqrt(x) is +inf there.
    Documented: the estimate is then inf (no silent clamping); randomized sets never
    hit 0 exactly in practice and give finite estimates."""
    with pytest.warns(mcqcl.SingularWarning, match="point i = 0 is x = 0"):
        df = mcqcl.estimate({"expr": "rsqrt(x[0])", "exact": 2.0}, "sobol", d=1, n=1024,
                            device=dev)
    assert np.isinf(df.estimate.item())
    df = mcqcl.estimate({"expr": "rsqrt(x[0])", "exact": 2.0}, "sobol", d=1, n=2**16,
                        trials=16, randomize="owen", device=dev)
    assert np.isfinite(df.estimate).all()
    assert abs(df.estimate.mean() - 2.0) < 0.05


# ---- statistics -------------------------------------------------------------------------
def test_variance_without_cancellation():
    import pandas as pd

    from mcqcl.analysis import summarize

    base = 1e8
    rng = np.random.default_rng(0)
    est = base + rng.standard_normal(64) * 1e-4
    df = pd.DataFrame({"sampler": "random", "randomize": "none", "integrand": "f", "d": 1,
                       "n": 16, "trial": range(64), "estimate": est, "exact": base,
                       "error": est - base, "seconds": 1.0})
    std = summarize(df).iloc[0]["std"]
    assert std == pytest.approx(np.std(est - base, ddof=1), rel=1e-6)
    naive = np.sqrt((np.mean(est**2) - np.mean(est) ** 2) * 64 / 63)
    assert abs(naive - std) / std > 1e-2  # the formula we avoid would be wrong here


# ---- heavy tails ----------------------------------------------------------------------
def _frame(errors, ns, *, exact=1.0, sampler="random", randomize="none", integrand="f",
           d=1):
    """A trials table: errors[i] is the array of trial errors at N = ns[i]."""
    import pandas as pd

    rows = [(sampler, randomize, integrand, d, int(n), t, exact + e, exact, e, 1e-6)
            for n, errs in zip(ns, errors) for t, e in enumerate(np.atleast_1d(errs))]
    return pd.DataFrame(rows, columns=["sampler", "randomize", "integrand", "d", "n",
                                       "trial", "estimate", "exact", "error", "seconds"])


def _gaussian_groups(rng, groups, trials):
    import pandas as pd

    e = rng.standard_normal((groups, trials))
    return pd.DataFrame({"sampler": "random", "randomize": "none", "integrand": "g", "d": 1,
                         "n": np.repeat(np.arange(groups) + 1, trials),
                         "trial": np.tile(np.arange(trials), groups), "error": e.ravel(),
                         "estimate": 1.0 + e.ravel(), "exact": 1.0, "seconds": 1e-6})


def test_heavy_tail_false_alarm_rate_under_gaussian_errors():
    """The per-(cell, N) flag is a one-sided 0.1% test: measured at this seed on 20000
    Gaussian groups each of 16, 32 and 64 trials, 48 false alarms in 60000 (0.08%);
    below 16 trials it is not tested (NA)."""
    from mcqcl.analysis import HEAVY_TAIL_ALPHA, summarize

    rng = np.random.default_rng(2026)
    alarms = tests = 0
    for trials in (16, 32, 64):
        s = summarize(_gaussian_groups(rng, 20000, trials))
        assert s.heavy_tail.notna().all()
        alarms += int(s.heavy_tail.sum())
        tests += len(s)
    assert alarms == 48
    assert 0.3 * HEAVY_TAIL_ALPHA < alarms / tests < 2 * HEAVY_TAIL_ALPHA
    s = summarize(_gaussian_groups(rng, 100, 8))
    assert s.heavy_tail.isna().all() and s.tail_z.isna().all()


def test_fit_window_false_alarms_under_gaussian_power_law():
    """Windows of 13 N x 16 Gaussian trials, slope -1/2: the window's heavy-tail flag
    (Bonferroni over its N) and the plateau test never fire at this seed (0 of 1000);
    the pre-asymptotic test (99% bootstrap, |change| >= 0.25) fires on 0 of the 200
    windows checked here (4 of all 1000, 0.4%, with n_boot = 1000)."""
    import pandas as pd

    from mcqcl.analysis import fit_slopes

    rng = np.random.default_rng(7)
    cells, trials, ns = 1000, 16, 2 ** np.arange(4, 17)
    z = rng.standard_normal((cells, ns.size, trials)) * (ns ** -0.5)[None, :, None]
    df = pd.DataFrame({"sampler": "random", "randomize": "none", "integrand": "g",
                       "d": np.repeat(np.arange(cells), ns.size * trials),
                       "n": np.tile(np.repeat(ns, trials), cells),
                       "trial": np.tile(np.arange(trials), cells * ns.size),
                       "error": z.ravel(), "exact": 1.0})
    fast = fit_slopes(df, n_boot=20)              # the flag does not use the bootstrap
    assert fast.heavy_tail.notna().all() and int(fast.heavy_tail.sum()) == 0
    full = fit_slopes(df[df.d < 200], n_boot=1000)
    counts = full.status.value_counts().to_dict()
    assert counts.get("plateau", 0) == 0 and counts.get("heavy_tail", 0) == 0
    assert counts.get("pre_asymptotic", 0) <= 2, counts
    assert full.slope.notna().all()


def test_heavy_tailed_errors_are_flagged_and_slope_median_is_robust():
    """Pareto errors of tail index 4/3 (infinite variance, as the mean of x^-3/4):
    every fit gives a number, but only the flag says the RMSE slope follows a few
    trials; slope_median recovers the typical error's rate. Gaussian errors of the
    same scale are not flagged."""
    from mcqcl.analysis import fit_slopes, summarize

    rng = np.random.default_rng(3)
    ns = 2 ** np.arange(6, 15)
    heavy = [n ** -0.25 * (rng.pareto(4 / 3, 64) - 3.0) for n in ns]
    df = _frame(heavy, ns)
    s = summarize(df)
    assert s.heavy_tail.mean() > 0.5
    assert (s.error_kurtosis > 6).all() and (s.abs_error_max > 5 * s.abs_error_q90).any()
    fit = fit_slopes(df).iloc[0]
    assert fit.heavy_tail and fit.status == "heavy_tail"
    assert "heavy-tailed errors at N" in fit.note and "slope_median" in fit.note
    assert fit.slope_median == pytest.approx(-0.25, abs=0.08)
    gauss = _frame([n ** -0.25 * rng.standard_normal(64) for n in ns], ns)
    g = fit_slopes(gauss).iloc[0]
    assert bool(g.heavy_tail) is False        # tested (not NA) and not flagged
    assert g.status == "ok" and g.slope == pytest.approx(-0.25, abs=0.08)


def test_heavy_tail_statistics_without_cancellation():
    """Kurtosis is a ratio of central moments: from raw power sums, errors with a
    common offset of 1e6 and a spread of 1e-3 give noise. The two-pass central moments
    give the spread's own kurtosis."""
    from scipy import stats as st

    from mcqcl.analysis import summarize

    rng = np.random.default_rng(5)
    noise = rng.standard_t(5, 256) * 1e-3
    err = 1e6 + noise                        # e.g. a wrong exact value, off by 1e6
    s = summarize(_frame([err], [64], exact=0.0)).iloc[0]
    ref = st.kurtosis(noise, fisher=False)
    assert s.error_kurtosis == pytest.approx(ref, rel=1e-4)
    m = [np.mean(err ** k) for k in (1, 2, 3, 4)]
    m2 = m[1] - m[0] ** 2
    naive = (m[3] - 4 * m[0] * m[2] + 6 * m[0] ** 2 * m[1] - 3 * m[0] ** 4) / m2 ** 2
    assert not abs(naive - ref) < 0.1 * ref   # the raw-moment formula is wrong here


# ---- slope fits that must refuse ---------------------------------------------------------
NS = 2 ** np.arange(4, 15)


def test_fit_zero_error_everywhere_is_reported_not_fitted():
    from mcqcl.analysis import fit_slopes

    fit = fit_slopes(_frame([np.zeros(8)] * NS.size, NS)).iloc[0]
    assert np.isnan(fit.slope) and fit.status == "zero_error" and fit.n_points == 0
    assert "exactly zero at every N" in fit.note


def test_fit_rounding_floor_everywhere_is_reported_not_fitted():
    from mcqcl.analysis import fit_slopes

    ulp = np.spacing(1.0)
    errs = [np.array([ulp, -ulp, 0.0, 2 * ulp]) * (k % 3) for k in range(NS.size)]
    fit = fit_slopes(_frame(errs, NS)).iloc[0]
    assert np.isnan(fit.slope) and fit.status == "rounding_floor"


def test_fit_infinite_errors_are_not_called_nan():
    from mcqcl.analysis import fit_slopes

    fit = fit_slopes(_frame([np.array([np.inf])] * NS.size, NS, sampler="sobol")).iloc[0]
    assert np.isnan(fit.slope) and fit.status == "non_finite"
    assert "infinite error" in fit.note and "NaN" not in fit.note


def test_fit_two_points_give_no_slope():
    """A line through two points always fits: it is refused, not reported."""
    from mcqcl.analysis import fit_slopes

    df = _frame([0.5, 0.25], [16, 64], sampler="sobol")
    fit = fit_slopes(df).iloc[0]
    assert np.isnan(fit.slope) and fit.status == "insufficient" and fit.n_points == 2
    three = fit_slopes(_frame([0.5, 0.25, 0.125], [16, 64, 256], sampler="sobol")).iloc[0]
    assert three.slope == pytest.approx(-0.5) and three.status == "ok"


@pytest.mark.parametrize("trials", [1, 32])
def test_fit_plateau_is_refused(trials):
    """Error = N^-1 noise plus a bias of 1e-2 (a wrong exact value): the line through
    the window has a slope of -0.2 to -0.26, a number that lies (the rate is -1). It
    must be refused. Entering the plateau only at the window's end (bias 1e-3, the line
    says -0.6) is flagged as a change of slope."""
    from mcqcl.analysis import fit_slopes

    rng = np.random.default_rng(1)
    noise = [n ** -1.0 * (rng.standard_normal(trials) if trials > 1 else 1.0) for n in NS]
    df = _frame([1e-2 + e for e in noise], NS, sampler="sobol")
    fit = fit_slopes(df).iloc[0]
    assert fit.status == "plateau" and np.isnan(fit.slope) and np.isnan(fit.ci_low)
    assert "stops decreasing" in fit.note
    # the window below the plateau is a clean -1
    below = fit_slopes(_frame([1e-4 + e for e in noise], NS, sampler="sobol"),
                       n_max=512).iloc[0]
    assert below.status == "ok" and below.slope == pytest.approx(-1.0, abs=0.15)
    late = fit_slopes(_frame([1e-3 + e for e in noise], NS, sampler="sobol")).iloc[0]
    assert late.status == "pre_asymptotic" and "local slope changes" in late.note


def test_fit_flat_everywhere_is_a_plateau():
    from mcqcl.analysis import fit_slopes

    fit = fit_slopes(_frame([np.array([0.01])] * NS.size, NS, sampler="sobol")).iloc[0]
    assert fit.status == "plateau" and np.isnan(fit.slope)


@pytest.mark.parametrize("trials", [1, 32])
def test_fit_pre_asymptotic_window_is_flagged(trials):
    """RMSE = N^-1/2 + 30 N^-3/2: the local slope moves from about -1.3 to -0.55 over the
    window. The slope is kept (it is the window's), the status and note say so."""
    from mcqcl.analysis import fit_slopes

    rng = np.random.default_rng(2)
    scale = [n ** -0.5 + 30 * n ** -1.5 for n in NS]
    errs = [c * (rng.standard_normal(trials) if trials > 1 else 1.0) for c in scale]
    fit = fit_slopes(_frame(errs, NS, sampler="sobol")).iloc[0]
    assert fit.status == "pre_asymptotic" and np.isfinite(fit.slope)
    assert "pre-asymptotic window" in fit.note and "n_min" in fit.note


# ---- the hazards on the device ----------------------------------------------------------
LADDER = [2**k for k in range(6, 15)]


@pytest.mark.parametrize("sampler,randomize", [("random", "none"), ("sobol", "owen")])
def test_infinite_variance_integrand_is_flagged(dev, sampler, randomize):
    """x^-3/4 on [0, 1]: mean 4, infinite variance. Its replicate errors are heavy
    tailed for plain MC and for Owen-scrambled Sobol' alike (the point nearest 0 is
    uniform in [0, 1/N)); the typical error falls as N^-1/4."""
    from mcqcl.analysis import fit_slopes, summarize

    df = mcqcl.estimate({"expr": "pow(x[0], -0.75)", "exact": 4.0}, sampler, d=1,
                        n=LADDER, trials=32, randomize=randomize, seed=4, device=dev)
    assert np.isfinite(df.estimate).all()
    assert summarize(df).heavy_tail.sum() >= 3
    fit = fit_slopes(df, seed=4).iloc[0]
    assert fit.heavy_tail and fit.status == "heavy_tail", fit.note
    assert -0.35 < fit.slope_median < -0.15


def test_linear_scrambles_have_heavy_tails_the_rmse_slope_hides(dev):
    """Smooth f in 1-D: LMS-scrambled Sobol' errors are mostly tiny with a few bad
    replicates (Pan & Owen), so the RMSE is orders of magnitude above the median error
    and its slope is far shallower. The flag and slope_median say so; Owen's nested
    scrambling, near Gaussian here, is not flagged."""
    from mcqcl.analysis import fit_slopes, summarize

    spec = {"expr": "x[0] * exp(x[0])", "exact": 1.0}
    lms = mcqcl.estimate(spec, "sobol", d=1, n=LADDER, trials=32, randomize="lms", seed=4,
                         device=dev)
    s = summarize(lms)
    assert (s.rmse / s.abs_error_median).max() > 100
    fit = fit_slopes(lms, seed=4).iloc[0]
    assert fit.heavy_tail and fit.slope_median < fit.slope - 0.5, (fit.slope, fit.slope_median)
    owen = mcqcl.estimate(spec, "sobol", d=1, n=LADDER, trials=32, randomize="owen", seed=4,
                          device=dev)
    fo = fit_slopes(owen, seed=4).iloc[0]
    assert bool(fo.heavy_tail) is False and fo.status == "ok"
    assert fo.slope == pytest.approx(fo.slope_median, abs=0.1)


@pytest.mark.slow  # whole study / several processes: the full suite runs it
def test_stability_study_expectations_hold(dev, tmp_path):
    """configs/stability.yaml end to end through the Python API (no plots): every
    expectation matches a cell and passes, as `mcqcl check` would report (~10 s)."""
    from pathlib import Path

    from mcqcl.analysis.check import check_results

    study = Path(__file__).resolve().parents[1] / "configs" / "stability.yaml"
    out = mcqcl.run_study(study, tmp_path / "stability", device=dev, quiet=True,
                          make_plots=False)
    checks = check_results(out)
    assert len(checks) and checks.expectation.nunique() >= 13
    failed = checks[~checks.passed]
    assert failed.empty, failed.to_string()


def test_owen_sobol_estimates_at_the_last_dimension():
    """The widest stream state (Owen-scrambled Sobol', d = 21201) used to overflow PoCL's
    8 MiB work-item stack with 16 lanes and kill the process; the engine now narrows the
    lanes for wide points. Run in a child process so a regression fails this test only."""
    import subprocess
    import sys

    code = ("import mcqcl; df = mcqcl.estimate({'expr': 'x[21200]', 'exact': 0.5}, "
            "'sobol', d=21201, n=4096, randomize='owen', trials=2); "
            "print(abs(df.error).max())")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert float(r.stdout.strip().splitlines()[-1]) < 1e-3


def test_pow_with_zero_bases_is_right_in_every_lane():
    """PoCL's vector pow/powr return wrong values (even inf) in other lanes when some
    lane's base is 0; user expressions get mcq_pow instead. Here a third of the bases are
    exactly 0: 16 lanes must equal the scalar build, and the estimate the integral."""
    exact = (1 - 0.3 ** 3.5) / 3.5
    for fn in ("pow", "powr"):
        f = {"expr": f"{fn}(x[0] * floor(x[0] + 0.7), 2.5)", "exact": exact}
        a = mcqcl.estimate(f, "random", d=1, n=[2 ** 14], trials=4, seed=3)
        b = mcqcl.estimate(f, "random", d=1, n=[2 ** 14], trials=4, seed=3, lanes=1)
        np.testing.assert_array_equal(a.estimate, b.estimate)
        assert np.abs(a.error).max() < 0.01
    # C99's values at a zero base
    g = {"expr": "pow(x[0] * 0.0, 2.0) + pow(x[0] * 0.0, 0.0) + 0.0 * x[0]", "exact": 1.0}
    assert (mcqcl.estimate(g, "random", d=1, n=[4096], seed=1).error == 0).all()
