"""Progress of a study: the samples bar moves within a cell (after every launch), the
named phases after it are printed on stderr, --quiet silences all of it, and none of it
changes a number."""
import io

import numpy as np
import pandas as pd
import pytest

import mcqcl
from mcqcl.execute.progress import StudyProgress

GAUSS = {"name": "genz_gaussian", "a": 2.0}


@pytest.mark.parametrize("sampler, ns, d, evaluated", [
    ("sobol", [2**10, 2**14, 2**16], 3, 2**16),       # one pass to N max
    ("jittered", [16, 64, 256], 2, 16 + 64 + 256),    # one design per N
])
def test_estimate_counts_every_launch(dev, sampler, ns, d, evaluated):
    calls = []
    kw = dict(d=d, n=ns, trials=3, randomize="none" if sampler == "jittered" else "owen",
              seed=4, device=dev, max_blocks_per_launch=2)
    df = mcqcl.estimate(GAUSS, sampler, progress=calls.append, **kw)
    assert sum(calls) == 3 * evaluated
    if sampler == "sobol":      # 16 blocks of 4096 in launches of 2 blocks: 8 launches
        assert calls == [3 * 2 * 4096] * 8
    plain = mcqcl.estimate(GAUSS, sampler, **kw)
    pd.testing.assert_frame_equal(df.drop(columns="seconds"), plain.drop(columns="seconds"))


def test_study_phases_on_stderr_and_quiet(dev, tmp_path, capsys):
    study = {"name": "phases", "seed": 2, "trials": 4, "n": {"powers_of_two": [4, 8]},
             "dims": [2], "samplers": ["random", "halton"], "integrands": [GAUSS]}
    out = mcqcl.run_study(study, tmp_path / "loud", quiet=False)
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err
    for line in ("mcqcl: fitting slopes ...", "mcqcl: fitting slopes 2/2",
                 "mcqcl: fitting slopes done (", "mcqcl: variance table 5/5",
                 "mcqcl: plots 2/2", "mcqcl: report done ("):
        assert line in err, err
    assert "cells 2/2" in err and "sample" in err
    assert err.index("cells 2/2") < err.index("fitting slopes") < err.index("plots 2/2") \
        < err.index("report")
    mcqcl.run_study(study, tmp_path / "quiet", quiet=True)
    assert capsys.readouterr().err == ""
    a = pd.read_csv(out / "trials.csv").drop(columns="seconds")
    b = pd.read_csv(tmp_path / "quiet" / "trials.csv").drop(columns="seconds")
    pd.testing.assert_frame_equal(a, b)


def test_counted_phase_in_a_log_is_rate_limited(monkeypatch):
    stream = io.StringIO()               # not a terminal
    clock = iter(np.arange(0.0, 100.0, 0.5))
    monkeypatch.setattr("mcqcl.execute.progress.time.perf_counter", lambda: next(clock))
    p = StudyProgress(stream=stream)
    for k in range(1, 11):
        p.step("plots", k, 10)
    p.close()
    lines = stream.getvalue().splitlines()
    assert lines[0] == "mcqcl: plots ..."
    assert lines[-2] == "mcqcl: plots 10/10"
    assert lines[-1].startswith("mcqcl: plots done (")
    shown = [ln for ln in lines if "/10" in ln]
    assert 2 <= len(shown) < 10          # every 2 s, and the last


def test_quiet_progress_writes_nothing():
    stream = io.StringIO()
    p = StudyProgress(quiet=True, stream=stream)
    assert p.samples_bar(100, 2) is None
    p.phase("fitting slopes")
    p.step("plots", 1, 2)
    p.close()
    assert stream.getvalue() == ""


def test_abandoned_phase_ends_its_line():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    stream = Tty()
    p = StudyProgress(stream=stream)
    p.phase("planning the study")
    p.abandon()
    p.close()
    assert stream.getvalue() == "mcqcl: planning the study ...\n"
