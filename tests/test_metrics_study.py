"""Point-set quality in studies (``metrics:``), projection and power-spectrum figures.

quality.csv is checked against mcqcl.discrepancy recomputed on the estimator's own points
(mcqcl.points with the study seed and each trial) and against scipy.stats.qmc.discrepancy
in its conventions (L2-star: the square root of Warnock's formula; CD, WD, MD squared)."""
import json

import numpy as np
import pandas as pd
import pytest
import yaml
from scipy.stats import qmc

import mcqcl
from mcqcl import cli, quality
from mcqcl.execute import metrics
from mcqcl.study.config import StudyError, parse_study

BASE = {
    "name": "q", "seed": 5, "trials": 6, "n": {"powers_of_two": [4, 9]}, "dims": [2],
    "samplers": [{"name": "random", "trials": 8}, {"name": "sobol", "randomize": "owen"},
                 "halton", "jittered", "trapezoid"],
    "integrands": [{"name": "genz_gaussian", "a": 2.0}],
    "fit": {"n_min": 32},
    "metrics": ["l2_star", "centered", "wrap_around", "mixture"],
    "metrics_max_n": 256,
}
SCIPY_NAMES = {"l2_star": "L2-star", "centered": "CD", "wrap_around": "WD", "mixture": "MD"}
PNG = b"\x89PNG\r\n\x1a\n"


def study(**changes):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    for k, v in changes.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v
    return data


# ---- the study keys ------------------------------------------------------------------------
def test_metric_names_are_the_discrepancies():
    assert metrics.METRICS == quality.DISCREPANCIES


def test_metrics_default_none_and_resolved():
    s = parse_study(study(metrics=None, metrics_max_n=None))
    assert s.metrics == {} and "metrics" not in s.resolved()
    s = parse_study(study(metrics=["centered"], metrics_max_n=None))
    assert s.metrics == {"metrics": ["centered"], "max_n": 8192, "trials": 16}
    assert s.resolved()["metrics"] == s.metrics


@pytest.mark.parametrize("changes,match", [
    (dict(metrics="l2_star"), r"^metrics: expected a list of metric names \(l2_star, "
                              r"centered, wrap_around, mixture\), got 'l2_star'"),
    (dict(metrics=["centered", "L2-star"]),
     r"^metrics\[1\]: unknown metric 'L2-star'; choose one of l2_star, centered, "
     r"wrap_around, mixture$"),
    (dict(metrics=["centered", "centered"]), r"^metrics: duplicate values"),
    (dict(metrics_max_n=0), r"^metrics_max_n: expected an integer in 1 \.\. 65536, got 0"),
    (dict(metrics_max_n="big"), r"^metrics_max_n: expected an integer"),
    (dict(metrics_max_n=1 << 20), r"^metrics_max_n: expected an integer in 1 \.\. 65536"),
    (dict(metrics_max_n=8), r"^metrics_max_n: 8 is below every N of the study \(smallest 16\)"),
    (dict(metrics_trials=0), r"^metrics_trials: expected an integer >= 1, got 0"),
    (dict(metrics=None), r"^metrics_max_n: only with a non-empty 'metrics' list"),
    (dict(metrics=[], metrics_max_n=None, metrics_trials=4),
     r"^metrics_trials: only with a non-empty 'metrics' list"),
    (dict(metric=["centered"]), r"^metric: unknown key; allowed keys are .*metrics, "
                                r"metrics_max_n, metrics_trials"),
])
def test_metrics_key_errors(changes, match):
    with pytest.raises(StudyError, match=match):
        parse_study(study(**changes))


def test_quality_plan():
    s = parse_study(study())
    plan = {(e["sampler"], e["randomize"], e["d"]): e for e in metrics.quality_plan(s)}
    assert set(plan) == {("random", "none", 2), ("sobol", "owen", 2), ("halton", "none", 2),
                         ("jittered", "none", 2)}           # trapezoid (a rule) skipped
    assert plan["random", "none", 2]["trials"] == 8
    assert plan["sobol", "owen", 2]["trials"] == 6
    assert plan["halton", "none", 2]["trials"] == 1         # deterministic
    assert plan["sobol", "owen", 2]["ns"] == [16, 32, 64, 128, 256]   # <= metrics_max_n
    assert plan["jittered", "none", 2]["ns"] == [16, 36, 64, 121, 256]  # the k^2 used
    capped = parse_study(study(metrics_trials=3))
    assert {e["trials"] for e in metrics.quality_plan(capped)} == {1, 3}


# ---- a study with metrics --------------------------------------------------------------------
@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from mcqcl.device import get_device, has_fp64

    dev = get_device()
    if not has_fp64(dev.device):
        pytest.skip("no fp64")
    out = tmp_path_factory.mktemp("metrics") / "out"
    mcqcl.run_study(study(), out, quiet=True)
    return out, dev


def test_study_writes_quality(run):
    out, _ = run
    q = pd.read_csv(out / "quality.csv")
    assert list(q.columns) == ["sampler", "randomize", "d", "n", "metric", "mean", "std",
                               "min", "max", "trials", "quantity"]
    assert set(q.sampler) == {"random", "sobol", "halton", "jittered"}
    assert q.n.max() == 256 and len(q) == 4 * 4 * 5
    halton = q[q.sampler == "halton"]
    assert (halton.trials == 1).all() and halton["std"].isna().all()
    assert (q[q.sampler == "random"].trials == 8).all()
    assert q[q.metric == "l2_star"].quantity.str.contains("sqrt").all()
    assert q[q.metric == "centered"].quantity.str.contains("squared").all()
    s = pd.read_csv(out / "quality_slopes.csv")
    assert len(s) == 4 * 4 and set(s.method) == {"bootstrap", "ols"}
    assert (s[s.sampler != "jittered"].n_lo == 32).all()          # the study's fit window
    assert (s[s.sampler == "jittered"].n_lo == 36).all() and (s.n_hi == 256).all()
    for m in metrics.METRICS:
        assert (out / "plots" / f"discrepancy_{m}.png").read_bytes()[:8] == PNG
    assert "metrics" in json.loads((out / "run.json").read_text())["study"]


def test_quality_values_are_the_estimators_points(run):
    out, dev = run
    q = pd.read_csv(out / "quality.csv")
    for row in q[q.n.isin([16, 121, 256])].itertuples():
        vals = []
        for t in range(row.trials):
            x = mcqcl.points(row.sampler, row.n, row.d, randomize=row.randomize, seed=5,
                             trial=t, device=dev)
            vals.append(mcqcl.discrepancy(x, method=row.metric, device=dev))
            ref = qmc.discrepancy(x, method=SCIPY_NAMES[row.metric])
            assert vals[-1] == pytest.approx(ref, rel=1e-9, abs=1e-13)
        vals = np.array(vals)
        assert row.min == vals.min() and row.max == vals.max()
        assert row.mean == pytest.approx(vals.mean(), rel=1e-14)
        if row.trials > 1:
            assert row.std == pytest.approx(vals.std(ddof=1), rel=1e-12)


def test_measured_points_are_the_integrated_points(run):
    """The points quality.csv measures give trials.csv's estimates (Genz Gaussian,
    a = 2, u = 0.5), so they are the estimator's points."""
    out, dev = run
    trials = pd.read_csv(out / "trials.csv")
    for sampler, randomize, n, t in [("random", "none", 64, 3), ("sobol", "owen", 128, 1),
                                     ("jittered", "none", 121, 2), ("halton", "none", 32, 0)]:
        x = mcqcl.points(sampler, n, 2, randomize=randomize, seed=5, trial=t, device=dev)
        mean = np.mean(np.exp(-np.sum(4.0 * (x - 0.5) ** 2, axis=1)))
        row = trials[(trials.sampler == sampler) & (trials.n == n) & (trials.trial == t)]
        assert row.estimate.iloc[0] == pytest.approx(mean, rel=1e-13), sampler


def test_scrambled_sobol_discrepancy_falls_faster_than_random(run):
    out, _ = run
    s = pd.read_csv(out / "quality_slopes.csv").set_index(["sampler", "metric"])
    for m, rand_rate in [("l2_star", -0.5), ("centered", -1.0), ("wrap_around", -1.0),
                         ("mixture", -1.0)]:
        sob, rnd = s.loc[("sobol", m)], s.loc[("random", m)]
        assert sob.ci_high < rnd.ci_low, m                  # strictly steeper, intervals apart
        assert sob.slope < 1.5 * rand_rate                  # near N^-1 (L2*) / N^-2 (squared)
        assert rnd.ci_low - 0.35 < rand_rate < rnd.ci_high + 0.35


def test_quality_slopes_fit_the_mean():
    ns = np.array([16, 32, 64, 128])
    per_trial = pd.DataFrame({"sampler": "s", "randomize": "none", "d": 2, "n": ns,
                              "trial": 0, "metric": "centered", "value": 3.0 * ns ** -1.7})
    s = metrics.fit_quality_slopes(per_trial).iloc[0]
    assert s.method == "ols"
    assert s.slope == pytest.approx(-1.7, rel=1e-12)
    assert s.intercept == pytest.approx(np.log(3.0), rel=1e-12)


# ---- figures ---------------------------------------------------------------------------------
def test_plot_points_cli(dev, tmp_path, capsys):
    png = tmp_path / "proj.png"
    assert cli.main(["plot-points", "halton", "--n", "64", "--d", "30", "--pairs", "9,10",
                     "29,30", "--randomize", "none", "owen", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == PNG
    assert cli.main(["plot-points", "halton", "--n", "16", "--d", "3", "--pairs", "3,4",
                     "--out", str(tmp_path / "bad.png")]) == 2
    assert "--pairs: 3,4 is outside the dimensions 1 .. 3 (pairs are 1-based)" in \
        capsys.readouterr().err
    assert not (tmp_path / "bad.png").exists()


def test_plot_spectrum_cli(dev, tmp_path, capsys):
    png = tmp_path / "spec.png"
    assert cli.main(["plot-spectrum", "random", "jittered", "sobol/owen", "--n", "64",
                     "--trials", "3", "--resolution", "16", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == PNG
    assert cli.main(["plot-spectrum", "sobol", "--randomize", "owen", "--n", "64",
                     "--resolution", "15", "--out", str(tmp_path / "odd.png")]) == 2
    assert "resolution: expected an even integer" in capsys.readouterr().err


def test_spectrum_plot_averages_trials(dev):
    from mcqcl.report.qualityplots import sampler_sets, spectrum_plot

    sets = sampler_sets("random", 64, 2, trials=4, device=dev)
    assert len(sets) == 4 and not np.array_equal(sets[0], sets[1])
    assert len(sampler_sets("halton", 64, 2, trials=4, device=dev)) == 1  # deterministic
    fig = spectrum_plot({"random": sets}, resolution=16)
    assert len(fig.axes) == 4  # scatter, image (+ colorbar), radial average


def _lines(x, a, b, slope):
    """Distinct lines y - slope * x = c (gaps > 1e-3 between sorted c) of a projection."""
    c = np.sort(x[:, b] - slope * x[:, a])
    return 1 + int(np.sum(np.diff(c) > 1e-3))


def test_halton_projection_correlation(dev):
    """Dimensions 29, 30 (bases 107, 109) of unscrambled Halton, N = 256: the points lie on
    a handful of lines of slope 107/109 (i = 0 .. 106 on one: r = 1); Owen scrambling
    removes the correlation."""
    a, b = 28, 29
    plain = mcqcl.points("halton", 256, 30, device=dev)
    assert np.corrcoef(plain[:107, a], plain[:107, b])[0, 1] > 0.999
    assert abs(np.corrcoef(plain[:, a], plain[:, b])[0, 1]) > 0.7   # 0.75: wrapped lines
    assert _lines(plain, a, b, 107 / 109) <= 8
    owen = mcqcl.points("halton", 256, 30, randomize="owen", seed=0, device=dev)
    assert abs(np.corrcoef(owen[:, a], owen[:, b])[0, 1]) < 0.2
    assert _lines(owen, a, b, 107 / 109) > 100
    rs = [np.corrcoef(*mcqcl.points("halton", 256, 30, randomize="owen", seed=0, trial=t,
                                    device=dev)[:, [a, b]].T)[0, 1] for t in range(8)]
    assert np.mean(np.abs(rs)) < 0.1


def test_projections_validate_pairs():
    from mcqcl.report.qualityplots import projections

    with pytest.raises(ValueError, match=r"pairs: \(2, 3\) is outside 0 \.\. 2"):
        projections(np.random.default_rng(0).random((10, 3)), [(2, 3)])
    fig = projections({"a": np.random.default_rng(0).random((10, 3)),
                       "b": np.random.default_rng(1).random((10, 3))}, [(0, 1), (1, 2)])
    assert len(fig.axes) == 4
