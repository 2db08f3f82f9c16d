"""report.md: written by the runner at the end of a study, rewritten identically by
``mcqcl report DIR``, robust to missing optional tables, never fatal to a run."""
import re
import shutil

import pandas as pd
import pytest

import mcqcl
from mcqcl import cli
from mcqcl.report import markdown as report

TINY = {
    "name": "tiny_report", "description": "two samplers on a Gaussian", "seed": 5,
    "trials": 8, "n": {"powers_of_two": [4, 10]}, "dims": [2],
    "samplers": ["random", {"name": "sobol", "randomize": "owen"}],
    "integrands": [{"name": "genz_gaussian", "a": 2.0}],
    "fit": {"n_min": 32},
    "metrics": ["l2_star"], "metrics_max_n": 256, "metrics_trials": 4,
    "expect": [{"sampler": "sobol", "slope_below": -0.9},          # holds
               {"sampler": "random", "slope_below": -5.0}],        # fails
}

HEMISPHERE = {
    "name": "tiny_vr", "seed": 1, "trials": 8, "n": {"powers_of_two": [4, 8]},
    "samplers": ["random"],
    "integrands": [{"name": "cos_theta", "expr": "x[2]", "domain": "hemisphere",
                    "exact": 3.141592653589793,
                    "estimators": ["mc", {"type": "is", "warp": "cosine_hemisphere"}]}],
}


@pytest.fixture(scope="module")
def tiny(dev, tmp_path_factory):   # dev: skips without an fp64 OpenCL device
    out = tmp_path_factory.mktemp("report") / "tiny"
    mcqcl.run_study(TINY, out, quiet=True, make_plots=True)
    return out


def _links(text):
    return re.findall(r"\]\((plots/[^)]+)\)", text)


def test_runner_writes_report(tiny):
    text = (tiny / "report.md").read_text()
    assert text.startswith("# Report: tiny_report\n")
    assert "two samplers on a Gaussian" in text
    assert "seed: 5" in text and "status: **complete**" in text and "cells: 2" in text
    slopes = pd.read_csv(tiny / "slopes.csv")
    assert len(slopes) == 2
    for s in slopes.slope:
        assert f"{s:.2f}" in text
    # The verdict: counts first, then one row per expectation.
    verdict = text.split("## Verdict")[1].split("## Convergence")[0]
    assert "**FAIL**: 1 of 2 expectations hold (1 PASS, 1 FAIL" in verdict
    assert re.search(r"\| 1 \| sampler=sobol \| slope < -0.9 \| 1/1 \| \*\*PASS\*\*", verdict)
    assert re.search(r"\| 2 \| sampler=random \| slope < -5 \| 0/1 \| \*\*FAIL\*\*", verdict)
    assert "### genz_gaussian, d = 2" in text
    assert "MC: N^-1/2" in text and "| 1024 |" in text    # theory text, N max
    links = _links(text)
    assert "plots/convergence_genz_gaussian_d2.png" in links
    assert "plots/work_precision_genz_gaussian_d2.png" in links
    assert "plots/discrepancy_l2_star.png" in links
    for link in links:
        assert (tiny / link).is_file(), link
    for section in ("## Accuracy vs time", "## Variance reduction", "## Point-set quality",
                    "## Crossover with plain MC"):
        assert section in text, section
    q = pd.read_csv(tiny / "quality_slopes.csv")
    for s in q.slope:
        assert f"{s:.2f}" in text.split("## Point-set quality")[1]


def test_cli_report_rewrites_identically(tiny, capsys):
    before = (tiny / "report.md").read_bytes()
    (tiny / "report.md").unlink()
    assert cli.main(["report", str(tiny)]) == 0
    assert capsys.readouterr().out.strip() == str(tiny / "report.md")
    assert (tiny / "report.md").read_bytes() == before


def test_report_without_optional_tables(tiny, tmp_path):
    out = tmp_path / "old"
    shutil.copytree(tiny, out)
    for name in ("accuracy_time.csv", "variance.csv", "crossover.csv", "quality.csv",
                 "quality_slopes.csv", "summary.csv", "study.yaml", "report.md"):
        (out / name).unlink(missing_ok=True)
    shutil.rmtree(out / "plots")
    slopes = pd.read_csv(out / "slopes.csv")
    old = slopes.drop(columns=["estimator", "status", "heavy_tail", "slope_median",
                               "theory_slope", "theory", "window_slope", "exact_kind",
                               "exact_se", "expectation", "passed"])
    old.to_csv(out / "slopes.csv", index=False)
    assert cli.main(["report", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert "# Report: tiny_report" in text and "## Convergence" in text
    for s in slopes.slope:
        assert f"{s:.2f}" in text
    assert "1 of 2 expectations hold" in text       # re-checked from run.json's study
    assert not _links(text)
    for section in ("## Accuracy vs time", "## Variance reduction", "## Point-set quality",
                    "## Crossover"):
        assert section not in text
    # Without run.json either, the slopes alone still report.
    (out / "run.json").unlink()
    text = report.build_report(out)
    assert "# Report: old" in text and "status: **unknown" in text
    assert "No expectations in this study" in text


def test_report_of_a_non_results_dir(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path)]) == 2
    assert "not an mcqcl results directory" in capsys.readouterr().err
    assert cli.main(["report", str(tmp_path / "missing")]) == 2


def test_report_failure_keeps_the_results(dev, tmp_path, monkeypatch, capsys):
    def broken(out):
        raise RuntimeError("report exploded")

    monkeypatch.setattr(report, "write_report", broken)
    study = {k: v for k, v in TINY.items() if not k.startswith("metrics")}
    out = mcqcl.run_study(study, tmp_path / "out", quiet=True, make_plots=False)
    assert "report.md not written: RuntimeError('report exploded')" in capsys.readouterr().err
    assert not (out / "report.md").exists()
    for name in ("trials.csv", "summary.csv", "slopes.csv", "accuracy_time.csv", "run.json"):
        assert (out / name).is_file(), name


def test_report_variance_section(dev, tmp_path):
    out = mcqcl.run_study(HEMISPHERE, tmp_path / "vr", quiet=True, make_plots=False)
    text = (out / "report.md").read_text()
    var = text.split("## Variance reduction")[1]
    assert "### cos_theta, d = 2, N = 256" in var
    # Cosine sampling is proportional to x[2]: pi at every N, variance ratio 0.
    row = next(line for line in var.splitlines() if "is:cosine_hemisphere" in line)
    assert "| 0 | 0 [0, 0] | ∞ | random/none/mc | zero variance |" in row
    assert "random · mc" in text and "random · is:cosine_hemisphere" in text
    assert "zero_error" in text


def test_formatting():
    assert report._g(0.000123456) == "0.000123" and report._g(1.5e-7) == "1.5e-7"
    assert report._g(float("nan")) == "—" and report._g(float("inf")) == "∞"
    assert report._slope(-1.005) in ("-1.00", "-1.01") and report._slope(None) == "—"
    assert report._slope_ci(-0.5, -0.6, float("nan")) == "-0.50"
    assert report._n(65536) == "65536" and report._n(51.2, ceil=True) == "52"
    assert report._n(4.86e6, ceil=True) == "4.86e6"
    assert report._seconds(1.2e-7) == "120 ns" and report._seconds(0.0123) == "12.3 ms"
    assert report._seconds(7200) == "2 h"
    assert report._short("dropped N: [16, 32, 64, 128, 256]; x") == \
        "dropped N: [16, 32, …, 256]; x"
    assert len(report._short("x" * 200)) == report.NOTE_CHARS
    assert report._md("a|b") == "a\\|b"


def test_estimated_reference_is_marked(tiny, tmp_path):
    out = tmp_path / "est"
    shutil.copytree(tiny, out)
    for name in ("slopes.csv", "summary.csv"):
        frame = pd.read_csv(out / name)
        frame.loc[frame.sampler == "sobol", "exact_kind"] = "estimated"
        frame.to_csv(out / name, index=False)
    text = report.build_report(out)
    assert "| sobol/owen † |" in text and "| random |" in text
    assert "† error against an *estimated* reference" in text


def test_verdict_observed_is_the_note_of_a_condition_without_a_slope():
    # a ratio or bound condition on one cell has no slope: "observed" is its note
    import types

    from mcqcl.report import markdown

    checks = pd.DataFrame([
        dict(expectation=0, selector="sampler=sobol", sampler="sobol", randomize="owen",
             integrand="g", d=2, slope=float("nan"), ci_low=float("nan"),
             ci_high=float("nan"), condition="bound / rmse > 25 at every N", passed=True,
             note="smallest ratio 29.1 at N = 16"),
        dict(expectation=1, selector="sampler=sobol", sampler="sobol", randomize="owen",
             integrand="g", d=2, slope=-1.25, ci_low=-1.3, ci_high=-1.2,
             condition="slope < -1", passed=True, note="")])
    text = "\n".join(markdown._verdict(types.SimpleNamespace(expect=[{}, {}]), None, checks))
    assert "| smallest ratio 29.1 at N = 16 |" in text
    assert "| slope -1.25 [-1.30, -1.20] |" in text
