"""Build helper processes: on PoCL a study's programs are compiled by several processes
at once into PoCL's shared kernel cache (mcqcl.execute.builds, issue 18)."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pandas as pd
import pytest

from mcqcl.execute import builds
from mcqcl.study.config import parse_study
from mcqcl.device import Device, get_device
from mcqcl.errors import McqclBuildError, McqclValueError

ROOT = Path(__file__).resolve().parents[1]
# Six programs (two samplers x three integrands at d = 2), cheap to build.
STUDY = {"name": "helpers", "seed": 3, "trials": 2, "n": [16, 64], "dims": [2],
         "samplers": ["random", {"name": "sobol", "randomize": "shift"}],
         "integrands": [{"name": "genz_gaussian", "a": 2.0, "u": 0.5},
                        {"name": "genz_oscillatory", "a": 1.0, "u": 0.2},
                        {"name": "genz_product_peak", "a": 1.5, "u": 0.4}]}


@pytest.fixture
def claims(monkeypatch):
    """This process's builds made slow (0.3 s more each), so a helper is up before they
    end; returns the list the run's program claims are put in."""
    real, seen = builds.engine.prepare, []

    def slow(*args, **kwargs):
        import time

        time.sleep(0.3)
        return real(*args, **kwargs)

    class Spy(builds._Claims):
        def __init__(self, n):
            super().__init__(n)
            seen.append(self)

    monkeypatch.setattr(builds.engine, "prepare", slow)
    monkeypatch.setattr(builds, "_Claims", Spy)
    monkeypatch.setenv("MCQCL_BUILD_PROCESSES", "2")
    monkeypatch.delenv("MCQCL_BUILD_THREADS", raising=False)
    return seen


def _own_device() -> Device:
    shared = get_device()
    return Device(shared.context, shared.queue)   # its own program cache


def test_build_processes(monkeypatch):
    pocl = types.SimpleNamespace(device=types.SimpleNamespace(
        platform=types.SimpleNamespace(name="Portable Computing Language")))
    other = types.SimpleNamespace(device=types.SimpleNamespace(
        platform=types.SimpleNamespace(name="NVIDIA CUDA")))
    for name in ("MCQCL_BUILD_PROCESSES", "MCQCL_BUILD_THREADS", "POCL_KERNEL_CACHE"):
        monkeypatch.delenv(name, raising=False)
    n, at_once = builds.build_processes(pocl)
    assert 1 <= n <= 4 and not at_once
    assert builds.build_processes(other) == (1, False)   # threads build there
    monkeypatch.setenv("MCQCL_BUILD_PROCESSES", "3")
    assert builds.build_processes(pocl) == (3, True)
    monkeypatch.setenv("POCL_KERNEL_CACHE", "0")         # no cache to share
    assert builds.build_processes(pocl) == (1, False)
    monkeypatch.delenv("POCL_KERNEL_CACHE")
    monkeypatch.delenv("MCQCL_BUILD_PROCESSES")
    monkeypatch.setenv("MCQCL_BUILD_THREADS", "2")       # threads chosen: no helpers
    assert builds.build_processes(pocl) == (1, False)
    for bad in ("0", "many", "-2"):
        monkeypatch.setenv("MCQCL_BUILD_PROCESSES", bad)
        with pytest.raises(McqclValueError, match="MCQCL_BUILD_PROCESSES"):
            builds.build_processes(pocl)


def test_device_selector_names_the_same_device():
    from mcqcl.device import selector_of

    dev = get_device()
    selector = selector_of(dev)
    assert selector is not None
    assert get_device(selector).device == dev.device


def _child_build(cache: Path, processes: int, out: Path) -> dict:
    """Run the study cold (an empty PoCL cache of its own) in a child process with
    ``processes`` build processes; its trials.csv goes to ``out``."""
    code = textwrap.dedent(f"""
        import json, sys
        from mcqcl.execute import runner
        from mcqcl.device import get_device
        from mcqcl.study.config import parse_study
        study = parse_study({STUDY!r})
        per, info = runner.build_programs(study.cells, get_device(), quiet=True)
        runner.run_study(study, {str(out)!r}, quiet=True, make_plots=False)
        print(json.dumps(info))
    """)
    env = dict(os.environ, PYTHONPATH=str(ROOT), POCL_CACHE_DIR=str(cache),
               MCQCL_BUILD_PROCESSES=str(processes))
    env.pop("MCQCL_BUILD_THREADS", None)
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_helpers_fill_the_cache_and_change_no_bit(tmp_path):
    # Cold, with one helper: it builds some programs first, this process loads them,
    # and the numbers are those of a run that built everything in one process.
    helped = _child_build(tmp_path / "cache2", 2, tmp_path / "two")
    alone = _child_build(tmp_path / "cache1", 1, tmp_path / "one")
    assert helped["programs"] == alone["programs"] == 6
    assert helped["helped"] >= 1 and alone["helped"] == 0
    assert helped["processes"] == 2 and alone["processes"] == 1
    a, b = (pd.read_csv(tmp_path / run / "trials.csv") for run in ("two", "one"))
    timings = [c for c in a.columns if "seconds" in c]
    pd.testing.assert_frame_equal(a.drop(columns=timings), b.drop(columns=timings),
                                  check_exact=True)


@pytest.mark.parametrize("code", [
    "import sys; sys.exit(3)",                                 # dies at once
    "import sys, pickle; pickle.load(sys.stdin.buffer); print('garbage')",   # babbles
])
def test_a_helper_that_fails_changes_nothing_but_time(monkeypatch, claims, code):
    monkeypatch.setattr(builds, "_HELPER_CODE", code)
    study = parse_study(STUDY)
    dev = _own_device()
    per, info = builds.build_programs(study.cells, dev, quiet=True)
    assert info["programs"] == len(dev.build_seconds) == 6 and info["helped"] == 0
    assert set(per) == {c.cell_id for c in study.cells}


def test_a_stalled_helper_is_stopped(monkeypatch, claims):
    # It takes a program and never answers for it.
    monkeypatch.setattr(builds, "_HELPER_CODE", (
        "import sys, pickle, time; pickle.load(sys.stdin.buffer); "
        "pickle.dump(('ready',), sys.stdout.buffer); sys.stdout.flush(); "
        "pickle.load(sys.stdin.buffer); time.sleep(600)"))
    monkeypatch.setattr(builds, "STALL_SECONDS", 0.5)
    monkeypatch.setattr(builds, "STALL_FACTOR", 0.0)
    helpers = []
    real = builds._Helper

    def spy(*a, **k):
        helpers.append(real(*a, **k))
        return helpers[-1]

    monkeypatch.setattr(builds, "_Helper", spy)
    study = parse_study(STUDY)
    dev = _own_device()
    per, info = builds.build_programs(study.cells, dev, quiet=True)
    assert info["programs"] == len(dev.build_seconds) == 6 and info["helped"] == 0
    assert helpers and all(h.proc.poll() is not None for h in helpers)   # none left
    assert not any(h.thread.is_alive() for h in helpers)
    assert list(claims[0].seconds.items()) == [(5, None)]   # it took the last one


def test_a_program_a_helper_cannot_build_fails_here_naming_its_cell(claims):
    # Six programs that build and, last in the plan, one that does not compile, which
    # the helper takes first and fails on. Its error is raised here, for that cell.
    spec = dict(STUDY, integrands=STUDY["integrands"] + [
        {"name": "zz_bad", "opencl": "x[0] + no_such_function(x[1])", "exact": 1.0}])
    cells = parse_study(spec, trusted_code=True).cells
    bad = next(c for c in cells if c.integrand == "zz_bad")
    plan = [c for c in cells if c.integrand != "zz_bad"] + [bad]
    with pytest.raises(McqclBuildError, match=rf"cell {bad.sampler}/{bad.randomize}, "
                       r"integrand 'zz_bad'.*no_such_function"):
        builds.build_programs(plan, _own_device(), quiet=True)
    assert claims[0].seconds.get(6, "not taken") is None   # the helper took it, failed


def test_progress_counts_the_helpers_programs(claims, capsys, monkeypatch):
    # "building kernels i/n" rises with the programs compiled here and by the helper,
    # and ends at n/n (every line, the log interval set to 0).
    from mcqcl.execute import progress

    monkeypatch.setattr(progress, "LOG_INTERVAL", 0.0)
    study = parse_study(STUDY)
    builds.build_programs(study.cells, _own_device(), quiet=False)
    counts = [int(m) for m in re.findall(r"building kernels (\d+)/6", capsys.readouterr().err)]
    assert counts and counts[-1] == 6 and counts == sorted(counts) and max(counts) <= 6
