"""The CLI end to end: run writes every output, check gives its verdict by exit code,
bad studies exit 2 and write nothing, --resume completes an interrupted run."""
import json
import subprocess
import sys

import pandas as pd
import yaml

from mcqcl import cli
from mcqcl.execute import executor

SMALL = {
    "name": "small", "seed": 3, "trials": 8, "n": {"powers_of_two": [4, 10]},
    "dims": [2],
    "samplers": ["random", {"name": "sobol", "randomize": "owen"}, "jittered"],
    "integrands": [{"name": "genz_gaussian", "a": 2.0},
                   {"name": "wave", "expr": "1.0 + cos(2*M_PI*x[0]) * x[1]", "exact": 1.0}],
    "fit": {"n_min": 32},
    "expect": [{"sampler": "sobol", "slope_below": -0.9},
               {"sampler": "random", "integrand": "genz_gaussian", "slope": [-0.8, -0.2]}],
}


def write(tmp_path, data, name="study.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def test_run_and_check_end_to_end(dev, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["run", str(write(tmp_path, SMALL)), "--out", str(out), "--quiet"]) == 0
    for name in ["trials.csv", "summary.csv", "slopes.csv", "accuracy_time.csv",
                 "run.json", "study.yaml"]:
        assert (out / name).is_file(), name
    trials = pd.read_csv(out / "trials.csv")
    assert list(trials.columns[:10]) == ["sampler", "randomize", "integrand", "d", "n",
                                         "trial", "estimate", "exact", "error", "seconds"]
    # 3 samplers x 2 integrands; random/sobol 7 N x 8 trials; jittered maps N to k^2.
    assert set(trials.sampler) == {"random", "sobol", "jittered"}
    assert len(trials[trials.sampler == "sobol"]) == 2 * 7 * 8
    slopes = pd.read_csv(out / "slopes.csv")
    for col in ["slope", "ci_low", "ci_high", "r2", "n_lo", "n_hi", "theory_slope",
                "expectation", "passed"]:
        assert col in slopes.columns
    summary = pd.read_csv(out / "summary.csv")
    for col in ["mean", "bias", "std", "rmse", "rmse_se", "rel_rmse", "seconds_per_trial",
                "samples_per_second", "efficiency"]:
        assert col in summary.columns
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "complete" and run["study"]["seed"] == 3
    assert "Portable Computing Language" in run["device"]["platform"] or run["device"]["platform"]
    assert len(list((out / "plots").glob("convergence_*.png"))) == 2
    capsys.readouterr()
    assert cli.main(["check", str(out)]) == 0
    assert "PASS" in capsys.readouterr().out


def test_check_fails_with_exit_1(dev, tmp_path, capsys):
    data = dict(SMALL, samplers=["random"], integrands=[SMALL["integrands"][0]],
                expect=[{"sampler": "random", "slope_below": -1.0}])
    out = tmp_path / "out"
    assert cli.main(["run", str(write(tmp_path, data)), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert cli.main(["check", str(out)]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_bad_study_exits_2_and_writes_nothing(tmp_path, capsys):
    data = dict(SMALL, samplers=[{"name": "halton", "randomize": "lms"}])
    out = tmp_path / "out"
    assert cli.main(["run", str(write(tmp_path, data)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "samplers[0].randomize: 'lms' is not available for 'halton'" in err
    assert "choose one of none, permute_digits" in err
    assert not out.exists()


def test_check_on_missing_dir_exits_2(tmp_path, capsys):
    assert cli.main(["check", str(tmp_path / "nothing")]) == 2
    assert "not a finished mcqcl run" in capsys.readouterr().err


def test_resume_after_interruption(dev, tmp_path, monkeypatch):
    study = write(tmp_path, SMALL)
    out = tmp_path / "out"
    calls = {"n": 0}
    real = executor.run_cell

    def flaky(cell, seed, dev, **kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(cell, seed, dev, **kw)

    monkeypatch.setattr(executor, "run_cell", flaky)
    assert cli.main(["run", str(study), "--out", str(out), "--quiet"]) == 130
    done = sorted(p.name for p in (out / "cells").glob("*.csv"))
    assert len(done) == 2
    partial = pd.read_csv(out / "trials.csv")  # completed cells are readable
    assert len(partial) > 0
    assert json.loads((out / "run.json").read_text())["status"] == "interrupted"

    ran = []
    monkeypatch.setattr(executor, "run_cell", lambda c, s, d, **kw: ran.append(c) or real(c, s, d, **kw))
    assert cli.main(["run", str(study), "--out", str(out), "--quiet", "--resume"]) == 0
    assert len(ran) == 6 - 2
    full = pd.read_csv(out / "trials.csv")
    fresh = tmp_path / "fresh"
    assert cli.main(["run", str(study), "--out", str(fresh), "--quiet"]) == 0
    key = ["sampler", "randomize", "integrand", "d", "n", "trial"]
    a = full.sort_values(key).reset_index(drop=True)
    b = pd.read_csv(fresh / "trials.csv").sort_values(key).reset_index(drop=True)
    pd.testing.assert_series_equal(a.estimate, b.estimate)


def test_list_devices_source(dev, tmp_path, capsys):
    assert cli.main(["list"]) == 0
    text = capsys.readouterr().out
    for word in ["sobol", "owen", "permute_digits", "genz_corner_peak", "<expr>"]:
        assert word in text
    assert cli.main(["devices"]) == 0
    assert "*" in capsys.readouterr().out
    assert cli.main(["source", str(write(tmp_path, SMALL)), "--cell", "0"]) == 0
    src = capsys.readouterr().out
    assert "__kernel void mcq_estimate" in src and "#define MCQ_D 2" in src


def test_points_command(dev, tmp_path):
    out = tmp_path / "p.csv"
    png = tmp_path / "p.png"
    assert cli.main(["points", "sobol", "--n", "16", "--d", "2", "--out", str(out),
                     "--plot", str(png)]) == 0
    assert len(out.read_text().splitlines()) == 16
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_module_entry_point():
    r = subprocess.run([sys.executable, "-m", "mcqcl", "--version"], capture_output=True,
                       text=True)
    assert r.returncode == 0 and "mcqcl" in r.stdout


def test_quality_command(dev, tmp_path, capsys):
    out = tmp_path / "q.csv"
    assert cli.main(["quality", "sobol", "--n", "256", "--d", "2", "--randomize", "owen",
                     "--trials", "2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for metric in ["l2_star", "centered", "wrap_around", "mixture", "t_value"]:
        assert metric in text
    table = pd.read_csv(out)
    assert len(table) == 2 and (table.t_value == 0).all()


def test_points_npy(dev, tmp_path):
    import numpy as np

    out = tmp_path / "p.npy"
    assert cli.main(["points", "halton", "--n", "8", "--d", "3", "--out", str(out)]) == 0
    assert np.load(out).shape == (8, 3)
