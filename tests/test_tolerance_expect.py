"""expect conditions on the tolerance runs: coverage_at_least, coverage_below,
seconds_below; parsed with the study, evaluated once into checks.csv after the runs."""
import pandas as pd
import pytest

import mcqcl
from mcqcl.study.config import EXPECT_TOLERANCE_CONDITIONS, parse_study
from mcqcl.errors import StudyError
from mcqcl.analysis.tolerance import CONDITIONS, check_tolerance_expectations

GAUSS = {"name": "genz_gaussian", "a": 2.0, "u": 0.5}
SPIKE = {"name": "spike", "expr": "exp(-40000.0 * ((x[0] - 0.3) * (x[0] - 0.3) "
                                  "+ (x[1] - 0.7) * (x[1] - 0.7)))",
         "exact": 7.853981633974483e-05}
"""pi / 200^2: a peak the first points miss (outside the cone, tests/test_cone.py)."""
BASE = {"name": "tolx", "seed": 3, "trials": 2, "n": [1024, 4096], "dims": [2],
        "samplers": [{"name": "lattice", "randomize": "shift"}],
        "integrands": [GAUSS],
        "tolerances": {"absolute": [1.0e-5], "replications": 4}, "replications_of_run": 6}


def test_condition_names_agree():
    assert CONDITIONS == EXPECT_TOLERANCE_CONDITIONS


@pytest.mark.parametrize("expect,match", [
    ({"coverage_at_least": 1.5}, r"expect\[0\].coverage_at_least: expected a share in "
                                 r"\[0, 1\]"),
    ({"seconds_below": -1}, r"expect\[0\].seconds_below: expected a finite number of "
                            r"seconds > 0"),
    ({"seconds_below": 1, "use": "ci"}, r"expect\[0\].use: applies to slope and coverage"),
    ({"criterion": "rqmc_t", "slope": [-2, -1]},
     r"expect\[0\].criterion: selects tolerance runs, so it needs a condition on them: "
     r"one of coverage_at_least, coverage_below, seconds_below"),
    ({"criterion": "walsh_cone", "coverage_at_least": 0.9},
     r"expect\[0\].criterion: 'walsh_cone' is not run by this study; choose one of "
     r"rqmc_t, fourier_cone"),
    ({"tolerance": 1e-3, "coverage_at_least": 0.9},
     r"expect\[0\].tolerance: 0.001 is not one of the study's tolerances: 1e-05"),
    ({"tolerance_kind": "relative", "coverage_at_least": 0.9},
     r"expect\[0\].tolerance_kind: expected one of absolute"),
])
def test_bad_tolerance_expectations(expect, match):
    study = dict(BASE, tolerances=dict(BASE["tolerances"],
                                       criteria=["rqmc_t", "fourier_cone"]),
                 expect=[expect])
    with pytest.raises(StudyError, match=match):
        parse_study(study)


def test_a_coverage_condition_needs_tolerances():
    study = {k: v for k, v in BASE.items() if k not in ("tolerances", "replications_of_run")}
    with pytest.raises(StudyError, match=r"expect\[0\].coverage_below: is a condition on "
                                         r"the runs of 'tolerances'"):
        parse_study(dict(study, expect=[{"coverage_below": 0.5}]))


def _oracle(summary: pd.DataFrame, e: dict) -> list[bool]:
    """Each matched summary row's verdict, from tolerance_summary.csv by hand."""
    rows = summary
    for k in ("integrand", "criterion"):
        if k in e:
            rows = rows[rows[k] == e[k]]
    out = []
    for _, r in rows.iterrows():
        if "coverage_at_least" in e:
            x = r["coverage_low"] if e.get("use") == "ci" else r["coverage"]
            out.append(x >= e["coverage_at_least"])
        elif "coverage_below" in e:
            x = r["coverage_high"] if e.get("use") == "ci" else r["coverage"]
            out.append(x < e["coverage_below"])
        else:
            out.append(r["median_seconds"] < e["seconds_below"])
    return out


def test_expectations_are_evaluated_into_checks_csv(dev, tmp_path):
    expect = [
        {"integrand": "genz_gaussian", "criterion": "fourier_cone",
         "coverage_at_least": 0.95},
        {"slope_below": -1.0},                                   # a slope expectation
        {"integrand": "spike", "criterion": "fourier_cone", "coverage_below": 0.95,
         "use": "ci"},
        {"criterion": "rqmc_t", "seconds_below": 1e-9},          # fails: nothing is that fast
        {"integrand": "spike", "criterion": "rqmc_t", "tolerance": 2e-5,
         "coverage_at_least": 0.5},                              # matches nothing
    ]
    study = dict(BASE, integrands=[GAUSS, SPIKE], expect=expect,
                 tolerances={"absolute": [1.0e-5, 2.0e-5], "replications": 4},
                 replications_of_run=12)
    expect[4]["tolerance"] = 3e-5
    with pytest.raises(StudyError, match=r"expect\[4\].tolerance"):
        parse_study(study)
    expect[4]["tolerance"] = 2e-5
    expect[4]["integrand"] = "spike"
    expect[4]["sampler"] = "lattice"
    expect[4]["randomize"] = "shift_baker"
    with pytest.raises(StudyError, match=r"expect\[4\].randomize"):
        parse_study(study)
    del expect[4]["randomize"], expect[4]["sampler"]
    expect[4]["d"] = 2
    out = mcqcl.run_study(study, tmp_path / "out", device=dev, quiet=True,
                          make_plots=False)
    summary = pd.read_csv(out / "tolerance_summary.csv")
    from mcqcl.analysis.check import check_results, format_checks

    checks = check_results(out)
    assert sorted(set(checks["expectation"])) == [0, 1, 2, 3, 4]
    assert list(checks["expectation"]) == sorted(checks["expectation"])
    for i, e in enumerate(expect):
        if i == 1:
            continue
        got = checks[checks["expectation"] == i]
        assert list(got["passed"]) == _oracle(summary[summary["tolerance"] == e["tolerance"]]
                                              if "tolerance" in e else summary, e), i
    assert bool(checks[checks["expectation"] == 2]["passed"].all())    # the spike fails it
    assert not checks[checks["expectation"] == 3]["passed"].any()
    assert len(checks[checks["expectation"] == 3]) == 4   # 2 integrands x 2 tolerances
    text = format_checks(checks)
    assert "fourier_cone at 1e-05 abs: coverage" in text
    report = (out / "report.md").read_text()
    assert "coverage >= 0.95" in report and "median seconds < 1e-09" in report


def test_cli_check_fails_on_a_failing_tolerance_expectation(dev, tmp_path):
    import yaml

    from mcqcl import cli

    study = dict(BASE, expect=[{"criterion": "rqmc_t", "seconds_below": 1e-9}],
                 replications_of_run=2)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert cli.main(["check", str(out)]) == 1


def test_verdict_rows_from_a_summary_frame():
    summary = pd.DataFrame([
        dict(sampler="lattice", randomize="shift", integrand="f", d=2, estimator="mc",
             criterion="fourier_cone", tolerance_kind="absolute", tolerance=1e-3, runs=20,
             covered=19, coverage=0.95, coverage_low=0.75, coverage_high=0.999,
             nominal=1.0, below_nominal=True, median_n=1024.0, median_seconds=0.01,
             median_bound=1e-4, stopped_by_n_max=0)])
    got = check_tolerance_expectations(summary, [
        {"coverage_at_least": 0.95}, {"coverage_at_least": 0.95, "use": "ci"},
        {"coverage_below": 1.0, "use": "ci"}, {"coverage_below": 0.95},
        {"seconds_below": 0.02}, {"criterion": "walsh_cone", "seconds_below": 1.0}])
    assert list(got["passed"]) == [True, False, True, False, True, False]
    assert got["note"].iloc[-1] == "matches no cell"
