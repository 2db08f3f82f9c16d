"""The fused estimator against NumPy oracles and statistics: per-point integrand values,
unbiased means, the N ladder. (Estimate = mean of the points and bit-identical results
under any launch geometry, for every catalogue pair: test_conformance.py.)"""
import numpy as np
import pandas as pd
import pytest

import mcqcl
from mcqcl.catalog import genz
from mcqcl.errors import McqclError

FAMILIES = list(genz.FAMILIES)


def _spec(name, d):
    # Moderate difficulty, per-dimension lists to exercise parameter layout.
    a = list(np.linspace(1.0, 3.0, d)) if name != "genz_corner_peak" else 0.5
    u = list(np.linspace(0.3, 0.7, d))
    return {"name": name, "a": a, "u": u}


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("d", [2, 8])
def test_kernel_integrand_equals_numpy_oracle(dev, family, d):
    """With n = 1, trial t's estimate is f at the first random point of trial t."""
    spec = _spec(family, d)
    df = mcqcl.estimate(spec, "random", d=d, n=1, trials=64, seed=4, device=dev)
    x = np.stack([mcqcl.points("random", 1, d, seed=4, trial=t, device=dev)[0]
                  for t in range(64)])
    a, u = genz.broadcast_params(family, d, spec["a"], spec["u"])
    np.testing.assert_allclose(df.estimate.to_numpy(), genz.evaluate(family, x, a, u),
                               rtol=1e-13, atol=1e-300)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("d", [2, 8])
def test_mean_over_trials_is_unbiased(dev, family, d):
    """Every family's kernel mean agrees with its exact integral under plain Monte Carlo.
    (Every random sampler's unbiasedness: test_conformance.py.)"""
    n, trials = 4096, 32
    # Moderate parameters: with the default a = 5 the corner peak in d = 8 has integral
    # ~4e-11 against a peak of 1, and 32 x 4096 samples give a skewed, heavy-tailed
    # replicate distribution whose sample standard error is itself unreliable.
    df = mcqcl.estimate(_spec(family, d), "random", d=d, n=n, trials=trials, seed=2026,
                        device=dev)
    est = df.estimate.to_numpy()
    se = est.std(ddof=1) / np.sqrt(trials)
    exact = df.exact.iloc[0]
    assert abs(est.mean() - exact) <= 4 * se + 1e-15 * abs(exact), (est.mean(), exact, se)


def test_random_rmse_slope_is_one_half(dev):
    from mcqcl.analysis import fit_slopes

    ns = [2**k for k in range(6, 17)]
    df = mcqcl.estimate({"name": "genz_gaussian", "a": 2.0}, "random", d=4, n=ns,
                        trials=64, seed=1, device=dev)
    fit = fit_slopes(df).iloc[0]
    assert -0.56 < fit.slope < -0.44
    assert fit.ci_low < -0.5 < fit.ci_high


def test_sobol_owen_beats_monte_carlo_on_smooth_integrand(dev):
    from mcqcl.analysis import fit_slopes

    ns = [2**k for k in range(6, 17)]
    df = mcqcl.estimate({"name": "genz_gaussian", "a": 2.0}, "sobol", d=2, n=ns,
                        trials=32, randomize="owen", seed=1, device=dev)
    assert fit_slopes(df).iloc[0].slope < -1.2


def test_ladder_is_prefix_consistent(dev):
    """An estimate at N does not depend on the largest N of the run."""
    spec = {"name": "genz_product_peak"}
    big = mcqcl.estimate(spec, "sobol", d=3, n=[16, 4096, 65536], trials=2,
                         randomize="owen", device=dev)
    small = mcqcl.estimate(spec, "sobol", d=3, n=[16, 4096], trials=2, randomize="owen",
                           device=dev)
    merged = big.merge(small, on=["n", "trial"], suffixes=("_big", "_small"))
    np.testing.assert_array_equal(merged.estimate_big, merged.estimate_small)


def test_constant_integrand_is_exact_at_any_n(dev):
    ns = [1, 3, 4096, 4097, 100000, 2**20]
    df = mcqcl.estimate({"expr": "1.0", "exact": 1.0}, "sobol", d=2, n=ns, device=dev)
    assert (df.estimate == 1.0).all() and (df.error == 0.0).all()


def test_expression_integrand(dev):
    df = mcqcl.estimate({"name": "wave", "expr": "1.0 + cos(2*M_PI*x[0]) * x[1]",
                         "exact": 1.0}, "sobol", d=2, n=[2**12], trials=8,
                        randomize="owen", device=dev)
    assert df.integrand.iloc[0] == "wave"
    assert np.abs(df.error).max() < 1e-3


def test_scalar_only_expression_falls_back_to_scalar_lanes(dev):
    # Raw OpenCL: ?: with scalar arms is not valid over vector lanes; the engine builds it
    # scalar. (The expression language casts the arms, so an expr builds over lanes.)
    for key in ("opencl", "expr"):
        df = mcqcl.estimate({key: "(x[0] < 0.5) ? 1.0 : 0.0", "exact": 0.5}, "sobol", d=1,
                            n=[1024], device=dev)
        assert df.estimate.item() == 0.5


def test_bad_expression_shows_expression_and_compiler_message(dev):
    with pytest.raises(McqclError) as info:   # an expression: the parser's caret
        mcqcl.estimate({"expr": "x[0] +* 2"}, "random", d=2, n=16, device=dev)
    msg = str(info.value)
    assert "x[0] +* 2" in msg and "syntax error" in msg and "^" in msg
    with pytest.raises(McqclError) as info:   # raw OpenCL: the compiler's message
        mcqcl.estimate({"opencl": "x[0] +* 2"}, "random", d=2, n=16, device=dev)
    msg = str(info.value)
    assert "x[0] +* 2" in msg and "error" in msg


def test_jittered_maps_n_to_k_power_d(dev):
    df = mcqcl.estimate({"name": "genz_gaussian"}, "jittered", d=2, n=[10, 16, 1000],
                        trials=2, device=dev)
    assert list(df.n_requested.unique()) == [10, 16, 1000]
    # 1000: the nearest square is 32^2 = 1024, above the largest N asked for, so the
    # largest square below it (issue 16); allow_larger_n takes the nearest.
    assert list(df.n.unique()) == [9, 16, 961]
    df = mcqcl.estimate({"name": "genz_gaussian"}, "jittered", d=2, n=[10, 16, 1000],
                        trials=2, device=dev, allow_larger_n=True)
    assert list(df.n.unique()) == [9, 16, 1024]


def test_frame_columns_and_timing(dev):
    df = mcqcl.estimate({"name": "genz_continuous"}, "halton", d=2, n=[64, 256], trials=2,
                        randomize="permute_digits", device=dev)
    for col in ["n", "trial", "estimate", "exact", "error", "seconds"]:
        assert col in df.columns
    assert len(df) == 4 and (df.seconds > 0).all()
    np.testing.assert_allclose(df.error, df.estimate - df.exact)


def test_argument_errors(dev):
    with pytest.raises(McqclError, match="unknown integrand 'genz_gauss'"):
        mcqcl.estimate({"name": "genz_gauss"}, "sobol", d=2, n=16, device=dev)
    with pytest.raises(McqclError, match="'a'"):
        mcqcl.estimate({"name": "genz_gaussian", "a": [1, 2, 3]}, "sobol", d=2, n=16,
                       device=dev)
    with pytest.raises(McqclError, match="choose one of none, permute_digits"):
        mcqcl.estimate({"name": "genz_gaussian"}, "halton", d=2, n=16, randomize="lms",
                       device=dev)
    with pytest.raises(McqclError, match="trials"):
        mcqcl.estimate({"name": "genz_gaussian"}, "sobol", d=2, n=16, trials=0, device=dev)


def test_no_platform_and_no_fp64_errors(dev, monkeypatch):
    import pyopencl as cl
    from mcqcl import device as mdev

    monkeypatch.setattr(cl, "get_platforms", lambda: [])
    with pytest.raises(McqclError, match="pip install pocl-binary-distribution"):
        mdev.select_device()
    monkeypatch.undo()
    monkeypatch.setattr(mdev, "has_fp64", lambda d: False)
    with pytest.raises(McqclError, match="no double precision"):
        mcqcl.estimate({"name": "genz_gaussian"}, "sobol", d=2, n=16, device=dev)


def test_an_empty_pocl_cache_dir_is_named_when_pocl_has_no_device(monkeypatch):
    # PoCL 3.0 lists its platform without devices when POCL_CACHE_DIR is set but empty;
    # the error says so (a child process: PoCL reads it when it starts)
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = "import mcqcl.device as d; d.select_device()"
    env = dict(__import__("os").environ, POCL_CACHE_DIR="", PYTHONPATH=str(root))
    env.pop("MCQCL_DEVICE", None)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                       text=True, timeout=120)
    if r.returncode == 0:
        pytest.skip("this OpenCL set-up offers a device with POCL_CACHE_DIR empty")
    assert "POCL_CACHE_DIR is set but empty" in r.stderr, r.stderr[-500:]
    from mcqcl import device as mdev

    monkeypatch.setenv("POCL_CACHE_DIR", "/tmp")
    assert mdev._pocl_hint() == ""


def test_device_selector(dev, monkeypatch):
    from mcqcl import device as mdev

    assert mdev.select_device("0:0") == mdev.select_device("portable")
    monkeypatch.setenv("MCQCL_DEVICE", "nonexistent-platform")
    with pytest.raises(McqclError, match="no platform matches 'nonexistent-platform'"):
        mdev.select_device()


def test_trial_rows_by_columns_are_the_row_by_row_frame():
    # api.trial_rows builds its frame a column at a time (issue 18); the definition is
    # one results_schema.trial_row per trial, value for value and dtype for dtype
    import types


    from mcqcl import api
    from mcqcl.results import schema

    rng = np.random.default_rng(3)
    trials, ns, used = 5, [16, 20, 64], {16: 16, 20: 32, 64: 64}
    f = types.SimpleNamespace(name="g", exact=0.25, estimator="is:normal",
                              exact_kind="exact", exact_se=0.0)
    cols = list(api.WEIGHT_COLUMNS + api.CHAIN_COLUMNS)
    results = {16: (rng.random(trials), 1e-5),
               32: (rng.random(trials), 2e-5, {"acceptance_rate": rng.random(trials),
                                               **{c: rng.random(trials) for c in cols}}),
               64: (rng.random(trials), 3e-5, {cols[0]: rng.random(trials)})}
    got = api.trial_rows("sobol", "owen", f, 3, ns, used, results, trials,
                         build_seconds=0.5)
    rows, nan = [], np.full(trials, np.nan)
    for req in ns:
        est, sec, *extra = results[used[req]]
        extra = extra[0] if extra else {}
        for t in range(trials):
            rows.append(schema.trial_row(
                sampler="sobol", randomize="owen", integrand="g", d=3, n=used[req],
                n_requested=req, trial=t, estimate=est[t], exact=f.exact,
                error=est[t] - f.exact, seconds=sec, estimator=f.estimator,
                exact_kind="exact", exact_se=0.0, build_seconds=0.5,
                acceptance_rate=extra.get("acceptance_rate", nan)[t],
                **{c: extra.get(c, nan)[t] for c in cols}))
    want = schema.trial_frame(rows, api.TRIAL_COLUMNS)
    pd.testing.assert_frame_equal(got, want, check_exact=True)
