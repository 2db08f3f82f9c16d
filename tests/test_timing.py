"""What accuracy costs in time: builds apart from seconds, stand-alone timing of small N,
the one results schema (issue 16)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import mcqcl
from mcqcl import api, engine
from mcqcl.results import schema as results_schema
from mcqcl.device import get_device
from mcqcl.catalog.integrands import resolve_integrand

ROOT = Path(__file__).resolve().parents[1]
GAUSS = {"name": "genz_gaussian", "a": 5.0, "u": 0.5}

_ONE_CELL = """
import json, mcqcl
df = mcqcl.estimate({"name": "genz_gaussian", "a": 5.0, "u": 0.5}, "halton", d=8,
                    n=[2**10, 2**14, 2**17], trials=8, randomize="permute_digits", seed=5)
g = df.groupby("n").first()
print(json.dumps({"seconds": g["seconds"].tolist(), "build": float(g["build_seconds"].iloc[0]),
                  "estimate": df["estimate"].tolist()}))
"""


def _one_cell(cache: Path) -> dict:
    env = dict(os.environ, POCL_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", _ONE_CELL], env=env, capture_output=True,
                         text=True, timeout=600, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow  # whole study / several processes: the full suite runs it
def test_cold_and_warm_cache_report_the_same_seconds(tmp_path):
    """One cell on an empty PoCL cache, then on the cache it filled (two processes): the
    estimates are the same bits and the seconds agree within 3x (builds used to be timed
    inside the first pass: 16-66x, benchmarks/bench_timing.py), while build_seconds differ
    (cold compiles, warm reads PoCL's disk cache). The machine is shared and a single
    run's seconds swing by several x under load, so three independent cold/warm pairs are
    run and their median ratios compared."""
    sums, per_n, builds = [], [], []
    for k in range(3):
        cache = tmp_path / f"pocl{k}"
        cache.mkdir()
        cold = _one_cell(cache)
        warm = _one_cell(cache)
        assert cold["estimate"] == warm["estimate"]
        sums.append(sum(cold["seconds"]) / sum(warm["seconds"]))
        per_n.append(np.median(np.array(cold["seconds"]) / np.array(warm["seconds"])))
        builds.append((cold["build"], warm["build"]))
    assert 1 / 3 < np.median(sums) < 3, sums
    assert 1 / 3 < np.median(per_n) < 3, per_n
    cold_b, warm_b = np.median(builds, axis=0)
    assert cold_b > 3 * warm_b > 0, builds


def test_prepare_is_once_per_program_and_charged_to_every_cell_using_it():
    dev = get_device()
    f = resolve_integrand(GAUSS, 3)
    g = resolve_integrand({"name": "genz_gaussian", "a": 2.0, "u": 0.25}, 3)
    first = engine.prepare(dev, "sobol", "owen", f, 3)
    # Other parameters, same structure: the same program, the same recorded seconds.
    assert engine.program_key("sobol", "owen", f, 3) == engine.program_key("sobol", "owen", g, 3)
    assert engine.prepare(dev, "sobol", "owen", g, 3) == first > 0
    df = mcqcl.estimate(GAUSS, "sobol", d=3, n=[64, 256], trials=2, randomize="owen")
    assert (df["build_seconds"] == first).all()


def test_estimate_frame_has_the_schema_columns_and_dtypes():
    df = mcqcl.estimate(GAUSS, "random", d=2, n=[16, 64], trials=3)
    assert list(df.columns) == results_schema.ESTIMATE_COLUMNS == api.TRIAL_COLUMNS
    for c in results_schema.COLUMNS:
        if c.dtype != "str":
            assert df[c.name].dtype == np.dtype(c.dtype), c.name
    assert df["build_seconds"].notna().all()


def test_schema_rows_and_conform():
    row = results_schema.trial_row(sampler="random", integrand="f", d=2, n=4, n_requested=4,
                                   trial=0, estimate=1.0, exact=1.0, error=0.0)
    assert row["randomize"] == "none" and row["estimator"] == "mc"
    assert np.isnan(row["build_seconds"]) and row["exact_se"] == 0.0
    with pytest.raises(mcqcl.McqclError, match="lacks column 'trial'"):
        results_schema.trial_row(sampler="random", integrand="f", d=2, n=4, n_requested=4,
                                 estimate=1.0, exact=1.0, error=0.0)
    with pytest.raises(mcqcl.McqclError, match="unknown"):
        results_schema.trial_row(bogus=1)
    # A cell written before build_seconds (or estimator) existed reads with defaults, in
    # trials.csv order, the old columns in their old places.
    old = pd.DataFrame([row]).drop(columns=["build_seconds", "estimator"])
    got = results_schema.conform(old)
    assert list(got.columns) == results_schema.TRIALS_CSV_COLUMNS
    assert got["estimator"].iloc[0] == "mc" and np.isnan(got["build_seconds"].iloc[0])
    assert results_schema.TRIALS_CSV_COLUMNS[15:] == [   # appended in order, at the end
        "build_seconds", "weight_ess", "weight_max_share", "weight_khat", "chain_iat",
        "chain_ess", "chain_batch_se"]
    assert results_schema.TRIALS_CSV_COLUMNS[:15] == [
        "sampler", "randomize", "integrand", "d", "n", "trial", "estimate", "exact", "error",
        "seconds", "n_requested", "estimator", "exact_kind", "exact_se", "acceptance_rate"]


def test_small_n_timed_stand_alone():
    """A one-pass ladder: N <= STANDALONE_MAX_N are timed by stand-alone runs, so they
    cost at least a launch, not pass x N / N_max; the estimates are the pass's bits."""
    ns = [16, 256, 4096, 1 << 16]
    kw = dict(d=4, n=ns, trials=4, randomize="owen", seed=3)
    timed = mcqcl.estimate(GAUSS, "sobol", **kw)
    prorata = mcqcl.estimate(GAUSS, "sobol", time_small_n=False, **kw)
    assert timed["estimate"].tolist() == prorata["estimate"].tolist()
    t = timed.groupby("n")["seconds"].first()
    p = prorata.groupby("n")["seconds"].first()
    # Pro rata: exactly proportional to N below the pass.
    assert np.allclose(p.loc[ns[:-1]] / p.loc[ns[-1]], np.array(ns[:-1]) / ns[-1])
    # Stand-alone at N = 16 costs far more than 16 / 65536 of the pass (a launch and a
    # read-back alone are ~0.1 ms), and nothing is free.
    assert t.loc[16] > 20 * p.loc[16]
    assert (t > 0).all()


def test_singular_integrand_warns_with_the_point():
    spec = {"expr": "1.0 / sqrt(x[0])", "exact": 2.0}
    with pytest.warns(mcqcl.SingularWarning,
                      match=r"singular at a node: point i = 0 is x = 0\b.*randomize"):
        df = mcqcl.estimate(spec, "sobol", d=1, n=[2**10, 2**12], randomize="none")
    assert np.isinf(df["estimate"]).all()   # point 0 is not dropped
    with warnings.catch_warnings():
        warnings.simplefilter("error", mcqcl.SingularWarning)
        df = mcqcl.estimate(spec, "sobol", d=1, n=[2**10], trials=2, randomize="owen")
    assert np.isfinite(df["estimate"]).all()
    assert issubclass(mcqcl.SingularWarning, UserWarning)


def test_singular_later_point_names_a_range():
    # 1/(x0 - 0.5) is infinite at Sobol point 1 (x = 0.5): not point 0.
    spec = {"expr": "1.0 / (x[0] - 0.5)", "exact": 0.0}
    with pytest.warns(mcqcl.SingularWarning, match=r"point i = 1 is x = 0.5\b"):
        mcqcl.estimate(spec, "sobol", d=1, n=[16], randomize="none")


def test_singular_point_in_a_range():
    # Infinite at Sobol point 2 (x = 0.75): located to i = 2 .. 3.
    spec = {"expr": "1.0 / (x[0] - 0.75)", "exact": 0.0}
    with pytest.warns(mcqcl.SingularWarning, match=r"one of i = 2 \.\. 3"):
        mcqcl.estimate(spec, "sobol", d=1, n=[16], randomize="none")


def _cli(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "mcqcl", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def test_a_kernel_that_does_not_build_fails_before_anything_is_written(tmp_path):
    study = tmp_path / "s.yaml"
    # The good cells come first in the plan; the last integrand is trusted raw OpenCL
    # that parses nowhere but in the compiler, and does not compile.
    study.write_text("name: s\ntrials: 2\nn: [16, 64]\ndims: [2]\nsamplers: [random]\n"
                     "integrands:\n  - {name: genz_gaussian}\n"
                     "  - {name: zz_bad, opencl: 'x[0] + no_such_function(x[1])', exact: 1.0}\n")
    res = _cli("run", str(study), "--trusted-code", "--out", str(tmp_path / "out"),
               cwd=tmp_path)
    assert res.returncode == 3, res.stderr
    assert "zz_bad" in res.stderr and "Traceback" not in res.stderr
    assert "building kernels" in res.stderr and "2/2" in res.stderr
    assert not (tmp_path / "out").exists()


def test_study_build_phase_and_columns(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text("name: s\ntrials: 2\nn: [16, 64, 256]\ndims: [2]\n"
                     "samplers: [random, {name: sobol, randomize: owen}]\n"
                     "integrands: [{name: f1, expr: 'x[0] * x[1]', exact: 0.25},\n"
                     "             {name: f2, expr: 'x[0] * x[1]', exact: 0.25}]\n"
                     "targets: {absolute: [1.0e-2], relative: [1.0e-2]}\n")
    res = _cli("run", str(study), "--out", str(tmp_path / "out"), "--quiet", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "building kernels" not in res.stderr
    out = tmp_path / "out"
    run = json.loads((out / "run.json").read_text())
    # Two samplers x one integrand structure: 2 programs for 4 cells (the two integrands
    # differ only in their label).
    assert run["build"]["programs"] == 2 and run["build"]["seconds"] > 0
    trials = pd.read_csv(out / "trials.csv")
    assert list(trials.columns) == results_schema.TRIALS_CSV_COLUMNS
    assert set(trials["integrand"]) == {"f1", "f2"}
    per_cell = trials.groupby(["sampler", "integrand"])["build_seconds"].nunique()
    assert (per_cell == 1).all() and trials["build_seconds"].gt(0).all()
    # A shared program is charged to each cell that uses it; the total counts it once.
    by_sampler = trials.groupby("sampler")["build_seconds"].unique()
    assert sum(float(v[0]) for v in by_sampler) == pytest.approx(run["build"]["seconds"],
                                                                  abs=1e-5)
    summary = pd.read_csv(out / "summary.csv")
    assert summary.columns[-1] == "build_seconds"
    acc = pd.read_csv(out / "accuracy_time.csv")
    assert set(acc["target_kind"]) == {"absolute", "relative"}
    assert "kernel builds: 2 programs" in (out / "report.md").read_text()


def test_standalone_points_and_interpolation():
    ladder = [2 ** k for k in range(4, 16)]
    assert api.standalone_points(ladder) == [16, 32, 64, 128, 256, 4096]
    assert api.standalone_points([16, 1000, 3000, 5000]) == [16, 3000]
    assert api.standalone_points([8192, 16384]) == []
    timed = {16: 1e-5, 256: 4e-5, 65536: 1e-3}
    # Log-log between the timed N around it: 1024 is halfway (in log) from 256 to 4096...
    assert api.loglog_between(timed, 256) == 4e-5
    w = (np.log(1024) - np.log(256)) / (np.log(65536) - np.log(256))
    assert api.loglog_between(timed, 1024) == pytest.approx(
        np.exp((1 - w) * np.log(4e-5) + w * np.log(1e-3)))
    assert api.loglog_between(timed, 8) == 0.0
