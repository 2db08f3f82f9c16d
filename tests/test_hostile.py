"""Hostile and edge input (issue 15): every case asserts the exit code, the message, no
traceback, nothing written where a refusal is due, and bounded time and memory.

The CLI cases run ``python -m mcqcl`` in a subprocess with a timeout, in an empty
working directory, and report the child's peak memory. Studies are tiny (d = 1, n = 16,
trials = 2) so each case takes a few seconds.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

import mcqcl
from mcqcl import cli
from mcqcl.execute import executor
from mcqcl.errors import (EXIT_DEVICE, EXIT_FAIL, EXIT_INCOMPLETE, EXIT_INTERRUPTED,
                          EXIT_OK, EXIT_USAGE, McqclDeviceError, McqclTypeError,
                          McqclValueError)

REPO = Path(__file__).resolve().parents[1]
TIMEOUT = 120          # seconds a subprocess may take before the test fails (a hang)
FAST = 30              # seconds a refusal may take
MAX_RSS_KIB = 1 << 20  # 1 GiB: peak memory of a refused or tiny run

TINY = {"name": "tiny", "seed": 1, "trials": 2, "n": [16], "dims": [1],
        "samplers": ["random"],
        "integrands": [{"name": "NA", "expr": "x[0]", "exact": 0.5},
                       {"name": "007", "expr": "x[0] * x[0]", "exact": 1.0 / 3.0}]}
LADDER = dict(TINY, n=[16, 32, 64, 128],
              expect=[{"integrand": "007", "slope": [-5.0, 5.0]},
                      {"integrand": "NA", "slope": [-5.0, 5.0]}])

_RSS = ("import atexit, resource, runpy, sys\n"
        "_path = sys.argv.pop(1)\n"
        "def _report():\n"
        "    # VmHWM: this process's own peak (ru_maxrss keeps the parent's across exec)\n"
        "    kib = 0\n"
        "    try:\n"
        "        for line in open('/proc/self/status'):\n"
        "            if line.startswith('VmHWM:'):\n"
        "                kib = int(line.split()[1])\n"
        "    except OSError:\n"
        "        kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "    with open(_path, 'w') as fh:\n"
        "        fh.write(str(kib))\n"
        "atexit.register(_report)\n"
        "sys.argv[0] = 'mcqcl'\n"
        "runpy.run_module('mcqcl', run_name='__main__', alter_sys=True)\n")
"""Runs ``python -m mcqcl ARGS`` and writes the process's peak RSS (KiB) to a file."""


class Result:
    def __init__(self, rc, out, err, seconds, rss_kib):
        self.rc, self.out, self.err, self.seconds, self.rss_kib = rc, out, err, seconds, rss_kib

    def refused(self, code: int, *words: str) -> None:
        assert self.rc == code, (self.rc, self.err)
        assert "Traceback" not in self.err, self.err
        # one error line, last (progress lines such as "planning the study" may precede it)
        last = self.err.strip().splitlines()[-1] if self.err.strip() else ""
        assert last.startswith("mcqcl: error:") or code != EXIT_USAGE, self.err
        for w in words:
            assert w in self.err, (w, self.err)
        assert len(self.err) < 4000, "a message quotes values, never copies them"
        assert self.seconds < FAST, self.seconds
        assert self.rss_kib < MAX_RSS_KIB, self.rss_kib


def mcqcl_cli(*args, cwd: Path, isolate: bool = False, timeout: float = TIMEOUT) -> Result:
    """``mcqcl ARGS`` in ``cwd``: exit code, output, time, peak memory. ``isolate``: in a
    subprocess with a timeout (a hang fails the test, the memory is the child's own);
    otherwise in this process (fast; a traceback escapes as an exception)."""
    if not isolate:
        import contextlib
        import io

        out, err = io.StringIO(), io.StringIO()
        here = os.getcwd()
        t0 = time.monotonic()
        try:
            os.chdir(cwd)
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    rc = cli.main([str(a) for a in args])
                except SystemExit as exc:  # argparse
                    rc = exc.code
        finally:
            os.chdir(here)
        return Result(rc, out.getvalue(), err.getvalue(), time.monotonic() - t0, 0)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    rss_file = cwd.parent / f".rss-{time.monotonic_ns()}"
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-c", _RSS, str(rss_file), *map(str, args)],
                       cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout,
                       stdin=subprocess.DEVNULL)
    seconds = time.monotonic() - t0
    try:
        kib = int(rss_file.read_text())
        rss_file.unlink()
    except (OSError, ValueError):
        kib = 0
    assert kib > 0, "the child reported its peak memory"
    return Result(r.returncode, r.stdout, r.stderr, seconds, kib)


def snapshot(root: Path) -> dict:
    """Every file under root: relative path -> SHA-256 (directories as None)."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = None if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def write(path: Path, data) -> Path:
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


@pytest.fixture
def work(tmp_path):
    """An empty working directory with the tiny study in a sibling directory."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    return cwd


@pytest.fixture(scope="module")
def done(dev, tmp_path_factory):
    """A complete run of LADDER (its expectations pass), copied by the tests that use it."""
    root = tmp_path_factory.mktemp("done")
    study = write(root / "a.yaml", LADDER)
    assert cli.main(["run", str(study), "--out", str(root / "a"), "--quiet"]) == EXIT_OK
    return root / "a"


@pytest.fixture
def results_a(done, tmp_path):
    out = tmp_path / "a"
    shutil.copytree(done, out)
    return out


# ---- studies that must be refused, writing nothing ---------------------------------------
def _refused_and_nothing_written(work: Path, study_text, *words, extra=(), isolate=False):
    study = work.parent / "study.yaml"
    if isinstance(study_text, bytes):
        study.write_bytes(study_text)
    else:
        write(study, study_text)
    before = snapshot(work)
    r = mcqcl_cli("run", study, "--out", work / "out", "--quiet", *extra, cwd=work,
                  isolate=isolate)
    r.refused(EXIT_USAGE, *words)
    assert snapshot(work) == before
    return r


BOMB = ("trials: &b8 [&b7 [&b6 [&b5 [&b4 [&b3 [&b2 [&b1 [&b0 [1, 1, 1, 1, 1, 1, 1, 1, 1],"
        " *b0, *b0, *b0, *b0, *b0, *b0, *b0, *b0], *b1, *b1, *b1, *b1, *b1, *b1, *b1, *b1],"
        " *b2, *b2, *b2, *b2, *b2, *b2, *b2, *b2], *b3, *b3, *b3, *b3, *b3, *b3, *b3, *b3],"
        " *b4, *b4, *b4, *b4, *b4, *b4, *b4, *b4], *b5, *b5, *b5, *b5, *b5, *b5, *b5, *b5],"
        " *b6, *b6, *b6, *b6, *b6, *b6, *b6, *b6], *b7, *b7, *b7, *b7, *b7, *b7, *b7, *b7]\n")


def _CHAIN(**chain) -> dict:
    """A Metropolis integrand entry (configs/metropolis.yaml's first) with chain keys."""
    return {"name": "mh", "expr": "x[0] * x[0]", "exact": 1.0, "domain": "real_line",
            "estimator": dict({"type": "metropolis", "target": "exp(-0.5 * x[0] * x[0])",
                               "proposal": {"type": "random_walk", "step": 2.4}}, **chain)}


def _study_text(**changes) -> str:
    return yaml.safe_dump(dict(TINY, **changes))


@pytest.mark.parametrize("text,words", [
    # YAML: alias bomb, duplicate keys, deep nesting, recursive alias
    (yaml.safe_dump({k: v for k, v in TINY.items() if k != "trials"}) + BOMB,
     ["alias", "100000"]),
    (_study_text() + "seed: 5\n", ["duplicate key 'seed'"]),
    (_study_text() + "description: " + "[" * 100_000 + "]" * 100_000 + "\n",
     ["nested more than 64 levels"]),
    (_study_text() + "description: &x [*x]\n", ["recursive alias"]),
    (_study_text() + "".join(f"a{i}: &a{i} " + "[" * 40 + (f"*a{i - 1}" if i else "")
                             + "]" * 40 + "\n" for i in range(5)),
     ["nested more than 64 levels deep once its aliases are expanded"]),
    # YAML values PyYAML cannot or must not construct
    (_study_text() + "description: !!python/object/apply:os.system [echo hi]\n",
     ["could not determine a constructor"]),
    (yaml.safe_dump({k: v for k, v in TINY.items() if k != "seed"}) + "seed: " + "9" * 5000
     + "\n", ["a value cannot be read", "4300 digits"]),
    (_study_text() + "? [1, 2]\n: 3\n", ["unhashable key"]),
    # bytes: not UTF-8, a NUL byte, too large
    (_study_text().encode() + b"description: caf\xe9\n", ["not UTF-8"]),
    (_study_text().encode() + b"description: a\x00b\n", ["NUL byte"]),
    (_study_text() + "#" * (2 << 20) + "\n", ["bytes"]),
    # names: path components only, bounded, printable
    (_study_text(name=".."), ["name: '..' is not a directory name"]),
    (_study_text(name="."), ["is not a directory name"]),
    (_study_text(name="a/b"), ["contains '/'"]),
    (_study_text(name="a\\b"), ["contains '\\\\'"]),
    (_study_text(name="a\x01b"), ["control character"]),
    (_study_text(name="x" * 5000), ["5000 characters"]),
    (_study_text(integrands=[{"name": "y" * 5000, "expr": "x[0]", "exact": 0.5}]),
     ["integrands[0].name: 5000 characters"]),
    # a mapping or list where a name belongs (no table can hold one)
    (_study_text(samplers=[{"name": {"a": 1}}]), ["samplers[0].name: unknown sampler"]),
    (_study_text(samplers=[{"name": "sobol", "randomize": [1]}]),
     ["samplers[0].randomize: unknown randomization"]),
    (_study_text(expect=[{"integrand": [1], "slope_below": 1}]),
     ["expect[0].integrand: [1] matches nothing"]),
    # numbers out of range
    (_study_text(seed=2 ** 65), ["seed: expected an integer in 0 .. 2^64 - 1"]),
    (_study_text(seed=-1), ["seed"]),
    (_study_text(trials=10 ** 9), ["trials: 1000000000 is above the limit"]),
    (_study_text(n=[2 ** 62]), ["n[0]", "above the limit"]),
    (_study_text(n={"powers_of_two": [40, 40]}, trials=1), ["--max-samples", "1e+11"]),
    # a Metropolis chain's burn-in and thinning are steps too: 2^39 of them, or
    # 2^20 per sample, pass no sample count but would run for days
    (_study_text(samplers=["random"], integrands=[_CHAIN(burn_in=2 ** 39)]),
     ["--max-samples", "burn_in = 549755813888", "1.1e+12"]),
    (_study_text(samplers=["random"], n=[2 ** 20], integrands=[_CHAIN(thin=2 ** 20)]),
     ["--max-samples", "thin = 1048576", "burn_in or thin", "2.2e+12"]),
    (_study_text(dims=[30000]), ["d=30000", "up to 21201"]),
    (_study_text(n=[16, 32], fit={"n_min": 32, "n_max": 16}),
     ["fit: n_min 32 is above n_max 16"]),
    (_study_text() + "targets: [.inf]\n", ["targets: expected a list of positive finite"]),
    (_study_text(executor={"type": "dask", "address": "local:1000"}),
     ["executor.address: local:1000: at most 256"]),
])
def test_bad_study_refused_nothing_written(work, text, words):
    # The cases that could hang, exhaust memory or crash the interpreter run in a child.
    # (and those that would run for hours if the limit did not refuse them)
    isolate = any(w in words[0] for w in ("alias", "nested", "recursive", "bytes", "NUL",
                                          "UTF-8", "--max-samples"))
    _refused_and_nothing_written(work, text, *words, isolate=isolate)


def test_big_value_is_quoted_not_copied(work):
    r = _refused_and_nothing_written(work, _study_text(samplers=[["x" * 100] * 2000]),
                                     "samplers[0]")
    assert len(r.err) < 400


@pytest.mark.parametrize("args,words", [
    (["--max-samples", "10"], ["above the limit of 10", "--max-samples"]),
    (["--max-memory", "0.01"], ["host memory", "--max-memory"]),
    (["--scheduler", "local:1000"], ["--scheduler: local:1000: at most 256"]),
])
def test_limits_from_flags(work, args, words):
    _refused_and_nothing_written(work, TINY, *words, extra=args)


def test_max_samples_raises_the_limit(dev, tmp_path):
    study = dict(TINY, n=[1024], trials=2)
    with pytest.raises(McqclValueError, match="--max-samples"):
        mcqcl.run_study(study, tmp_path / "x", quiet=True, max_samples=100)
    assert not (tmp_path / "x").exists()
    mcqcl.run_study(study, tmp_path / "x", quiet=True, make_plots=False, max_samples=4096)


def test_trials_memory_refused_before_allocation():
    with pytest.raises(McqclValueError, match="host memory"):
        mcqcl.estimate("genz_gaussian", "random", d=1, n=16, trials=10 ** 9)


@pytest.mark.parametrize("make", ["dev_zero", "fifo", "directory", "missing"])
def test_study_not_a_regular_file(work, make):
    if make == "dev_zero":
        path, words = Path("/dev/zero"), ["not a regular file"]
    elif make == "fifo":
        path, words = work.parent / "pipe.yaml", ["not a regular file"]
        os.mkfifo(path)
    elif make == "directory":
        path, words = work.parent, ["a directory"]
    else:
        path, words = work.parent / "nothing.yaml", ["cannot read the study file"]
    r = mcqcl_cli("run", path, "--quiet", cwd=work, isolate=make in ("dev_zero", "fifo"))
    r.refused(EXIT_USAGE, *words)
    assert snapshot(work) == {}


# ---- the output directory ---------------------------------------------------------------
@pytest.mark.parametrize("out,words", [
    ("", ["--out: empty"]),
    (".", ["is the working directory"]),
    ("..", ["is the working directory or one of its parents"]),
])
def test_out_must_not_be_the_working_directory(work, out, words):
    study = write(work.parent / "s.yaml", TINY)
    (work / "report.md").write_text("mine")
    (work / "cells").mkdir()
    (work / "cells" / "data.csv").write_text("mine")
    before = snapshot(work)
    r = mcqcl_cli("run", study, "--out", out, "--quiet", cwd=work)
    r.refused(EXIT_USAGE, *words)
    assert snapshot(work) == before


def test_name_dotdot_without_out_leaves_the_working_directory(work):
    """The reproducer: name '..' deleted ./cells/data.csv and overwrote ./report.md."""
    (work / "results").mkdir()
    (work / "report.md").write_text("mine")
    (work / "cells").mkdir()
    (work / "cells" / "data.csv").write_text("mine")
    study = write(work.parent / "s.yaml", dict(TINY, name=".."))
    before = snapshot(work)
    mcqcl_cli("run", study, "--quiet", cwd=work).refused(EXIT_USAGE, "name")
    assert snapshot(work) == before


def test_out_is_a_file(work):
    study = write(work.parent / "s.yaml", TINY)
    (work / "f").write_text("mine")
    mcqcl_cli("run", study, "--out", work / "f", cwd=work).refused(
        EXIT_USAGE, "is a file, not a directory")
    mcqcl_cli("run", study, "--out", work / "f" / "sub", cwd=work).refused(
        EXIT_USAGE, "is a file, not a directory")
    assert (work / "f").read_text() == "mine"


def test_out_unwritable(work):
    study = write(work.parent / "s.yaml", TINY)
    if os.geteuid() == 0:
        target = "/proc/mcqcl-hostile/out"  # even root cannot create directories there
    else:
        locked = work / "locked"
        locked.mkdir(mode=0o500)
        target = locked / "out"
    r = mcqcl_cli("run", study, "--out", target, "--quiet", cwd=work)
    r.refused(EXIT_USAGE, "mcqcl-hostile" if os.geteuid() == 0 else "not writable")


def test_another_study_is_refused_and_kept(results_a, work):
    """The reproducer: study B with --out at A's directory deleted A's cells (rc 0)."""
    other = write(work.parent / "b.yaml", dict(LADDER, name="b", seed=2))
    before = snapshot(results_a)
    mcqcl_cli("run", other, "--out", results_a, "--quiet", cwd=work).refused(
        EXIT_USAGE, "holds the results of another study ('tiny')", "--force")
    mcqcl_cli("run", other, "--out", results_a, "--quiet", "--resume", cwd=work).refused(
        EXIT_USAGE, "--resume only continues the same study")
    # the same study with one key changed is another study too
    edited = write(work.parent / "c.yaml", dict(LADDER, trials=3))
    mcqcl_cli("run", edited, "--out", results_a, "--quiet", "--resume", cwd=work).refused(
        EXIT_USAGE, "another study")
    assert snapshot(results_a) == before


def test_same_study_says_resume(results_a, work):
    study = write(work.parent / "a.yaml", LADDER)
    before = snapshot(results_a)
    mcqcl_cli("run", study, "--out", results_a, "--quiet", cwd=work).refused(
        EXIT_USAGE, "already holds a run of this study", "--resume", "--force")
    assert snapshot(results_a) == before


@pytest.mark.parametrize("flag", [[], ["--resume"], ["--force"]])
def test_unrelated_directory_is_refused_even_with_force(work, flag):
    study = write(work.parent / "s.yaml", TINY)
    mine = work / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    before = snapshot(mine)
    mcqcl_cli("run", study, "--out", mine, "--quiet", *flag, cwd=work).refused(
        EXIT_USAGE, "is not an mcqcl results directory")
    assert snapshot(mine) == before


def test_force_and_resume_together_refused(results_a, work):
    study = write(work.parent / "a.yaml", LADDER)
    mcqcl_cli("run", study, "--out", results_a, "--force", "--resume", cwd=work).refused(
        EXIT_USAGE, "give one of them")


def test_force_replaces_a_results_directory(results_a, tmp_path):
    other = write(tmp_path / "b.yaml", dict(LADDER, seed=9))
    assert cli.main(["run", str(other), "--out", str(results_a), "--quiet", "--force"]) == 0
    run = json.loads((results_a / "run.json").read_text())
    assert run["status"] == "complete" and run["seed"] == 9
    assert [p.name for p in tmp_path.iterdir() if ".mcqcl-" in p.name] == []


def test_failed_forced_rerun_leaves_previous_results(results_a, tmp_path, monkeypatch,
                                                     capsys):
    """The reproducer: a rerun that fails wiped the previous cells and check still
    passed. Now the previous results stay as they were and check still judges them."""
    before = snapshot(results_a)
    calls = {"n": 0}
    real = executor.run_cell

    def failing(cell, seed, dev, progress=None):
        calls["n"] += 1
        if calls["n"] == 2:
            raise McqclDeviceError("the device went away")
        return real(cell, seed, dev, progress)

    monkeypatch.setattr(executor, "run_cell", failing)
    other = write(tmp_path / "b.yaml", dict(LADDER, seed=9))
    assert cli.main(["run", str(other), "--out", str(results_a), "--quiet",
                     "--force"]) == EXIT_DEVICE
    assert "left as they were" in capsys.readouterr().err
    assert snapshot(results_a) == before
    assert [p.name for p in tmp_path.iterdir() if ".mcqcl-" in p.name] == []
    assert cli.main(["check", str(results_a)]) == EXIT_OK


def test_failed_expression_rerun_leaves_previous_results(results_a, work):
    bad = dict(LADDER, integrands=[{"name": "NA", "expr": "x[0] +", "exact": 0.5}])
    study = write(work.parent / "bad.yaml", bad)
    before = snapshot(results_a)
    r = mcqcl_cli("run", study, "--out", results_a, "--quiet", "--force", cwd=work)
    assert r.rc in (EXIT_USAGE, EXIT_DEVICE) and "Traceback" not in r.err, r.err
    assert snapshot(results_a) == before
    assert mcqcl_cli("check", results_a, cwd=work).rc == EXIT_OK


def test_failed_run_is_marked_and_check_refuses_it(dev, tmp_path, monkeypatch, capsys):
    def failing(cell, seed, dev, progress=None):
        raise McqclDeviceError("the device went away")

    monkeypatch.setattr(executor, "run_cell", failing)
    study = write(tmp_path / "a.yaml", LADDER)
    out = tmp_path / "out"
    assert cli.main(["run", str(study), "--out", str(out), "--quiet"]) == EXIT_DEVICE
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "failed" and "went away" in run["error"]
    capsys.readouterr()
    assert cli.main(["check", str(out)]) == EXIT_INCOMPLETE
    err = capsys.readouterr().err
    assert "did not complete (run.json status: failed" in err and "--resume" in err


@pytest.mark.parametrize("status", ["running", "interrupted", "failed", None])
def test_check_refuses_incomplete_runs(results_a, work, status):
    run = json.loads((results_a / "run.json").read_text())
    run["status"] = status
    (results_a / "run.json").write_text(json.dumps(run))
    mcqcl_cli("check", results_a, cwd=work).refused(EXIT_INCOMPLETE, "did not complete")


@pytest.mark.parametrize("damage", ["run_json", "run_json_list", "slopes_garbage",
                                    "slopes_empty", "slopes_missing", "slopes_columns",
                                    "checks_garbage", "checks_empty", "checks_columns"])
def test_check_on_corrupt_directory_exits_2(results_a, work, damage):
    """Exit 2 (bad input), never 1 (the code of a failed expectation)."""
    if damage == "run_json":
        (results_a / "run.json").write_text("{not json")
    elif damage == "run_json_list":
        (results_a / "run.json").write_text("[1, 2]")
    elif damage == "slopes_garbage":
        (results_a / "slopes.csv").write_bytes(b"\xff\xfe\x00garbage\n\x00\x01")
    elif damage == "slopes_empty":
        (results_a / "slopes.csv").write_text("")
    elif damage == "slopes_missing":
        (results_a / "slopes.csv").unlink()
    elif damage == "slopes_columns":
        (results_a / "slopes.csv").write_text("a,b\n1,2\n")
    elif damage == "checks_garbage":
        (results_a / "checks.csv").write_bytes(b"\xff\xfe\x00garbage\n\x00\x01")
    elif damage == "checks_empty":
        (results_a / "checks.csv").write_text("")
    else:
        (results_a / "checks.csv").write_text("a,b\n1,2\n")
    mcqcl_cli("check", results_a, cwd=work).refused(EXIT_USAGE, str(results_a))


# ---- resume reads what it wrote ----------------------------------------------------------
def _interrupt_after(monkeypatch, cells: int):
    calls = {"n": 0}
    real = executor.run_cell

    def flaky(cell, seed, dev, progress=None):
        calls["n"] += 1
        if calls["n"] > cells:
            raise KeyboardInterrupt
        return real(cell, seed, dev, progress)

    monkeypatch.setattr(executor, "run_cell", flaky)
    return real


def _trials(out: Path) -> pd.DataFrame:
    return pd.read_csv(out / "trials.csv", dtype=str, keep_default_na=False).drop(
        columns="seconds")


def test_resume_keeps_names_na_and_007(done, tmp_path, monkeypatch, capsys):
    """The reproducer: integrands 'NA' and '007' came back as empty and 7 on --resume."""
    study = write(tmp_path / "a.yaml", LADDER)
    out = tmp_path / "out"
    real = _interrupt_after(monkeypatch, 1)
    assert cli.main(["run", str(study), "--out", str(out), "--quiet"]) == EXIT_INTERRUPTED
    assert json.loads((out / "run.json").read_text())["status"] == "interrupted"
    assert cli.main(["check", str(out)]) == EXIT_INCOMPLETE
    monkeypatch.setattr(executor, "run_cell", real)
    assert cli.main(["run", str(study), "--out", str(out), "--quiet", "--resume"]) == 0
    got = _trials(out)
    assert set(got.integrand) == {"NA", "007"}
    pd.testing.assert_frame_equal(got, _trials(done))
    slopes = pd.read_csv(out / "slopes.csv", dtype={"integrand": str},
                         keep_default_na=False)
    assert set(slopes.integrand) == {"NA", "007"}
    report = (out / "report.md").read_text()
    assert "### 007, d = 1" in report and "### NA, d = 1" in report
    capsys.readouterr()
    assert cli.main(["check", str(out)]) == EXIT_OK
    assert capsys.readouterr().out.count("PASS") == 2


@pytest.mark.parametrize("damage", ["truncate", "empty", "no_sidecar", "edit", "garbage"])
def test_damaged_cell_is_rerun(done, tmp_path, damage, capsys):
    out = tmp_path / "a"
    shutil.copytree(done, out)
    cell = sorted((out / "cells").glob("*.csv"))[0]
    lines = cell.read_text().splitlines(keepends=True)
    if damage == "truncate":
        cell.write_text("".join(lines[:-3]))
    elif damage == "empty":
        cell.write_text("")
    elif damage == "no_sidecar":
        cell.with_suffix(".json").unlink()
    elif damage == "edit":
        cell.write_text("".join(lines).replace("random", "sobol", 1))
    else:
        cell.write_bytes(b"\x00\xff" * 100)
    study = write(tmp_path / "a.yaml", LADDER)
    assert cli.main(["run", str(study), "--out", str(out), "--quiet", "--resume"]) == 0
    err = capsys.readouterr().err
    assert f"{cell}: " in err and "running the cell again" in err and "Traceback" not in err
    pd.testing.assert_frame_equal(_trials(out), _trials(done))


def test_intact_cells_are_not_rerun(done, tmp_path, monkeypatch):
    out = tmp_path / "a"
    shutil.copytree(done, out)
    ran = []
    real = executor.run_cell
    monkeypatch.setattr(executor, "run_cell",
                        lambda c, s, d, progress=None: ran.append(c) or real(c, s, d, progress))
    study = write(tmp_path / "a.yaml", LADDER)
    assert cli.main(["run", str(study), "--out", str(out), "--quiet", "--resume"]) == 0
    assert ran == []
    pd.testing.assert_frame_equal(_trials(out), _trials(done))


# ---- exit codes --------------------------------------------------------------------------
@pytest.mark.slow  # whole study / several processes: the full suite runs it
def test_exit_codes(done, work):
    assert mcqcl_cli("check", done, cwd=work, isolate=True).rc == EXIT_OK
    failing = write(work.parent / "f.yaml",
                    dict(LADDER, expect=[{"integrand": "NA", "slope_below": -50.0}]))
    assert mcqcl_cli("run", failing, "--out", work / "f", "--quiet", cwd=work, isolate=True).rc == 0
    r = mcqcl_cli("check", work / "f", cwd=work, isolate=True)
    assert r.rc == EXIT_FAIL and "FAIL" in r.out
    mcqcl_cli("run", work.parent / "none.yaml", cwd=work, isolate=True).refused(EXIT_USAGE)
    study = write(work.parent / "s.yaml", TINY)
    mcqcl_cli("run", study, "--out", work / "g", "--device", "no-such-device",
              cwd=work, isolate=True).refused(EXIT_DEVICE, "no-such-device")
    assert not (work / "g").exists()


@pytest.mark.slow  # whole study / several processes: the full suite runs it
def test_sigint_exits_130(dev, work):
    import signal

    study = write(work.parent / "s.yaml", dict(TINY, n=[1 << 24], trials=64))
    env = dict(os.environ, PYTHONPATH=str(REPO))
    p = subprocess.Popen([sys.executable, "-m", "mcqcl", "run", str(study), "--out",
                          str(work / "o"), "--quiet"], cwd=work, env=env,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (work / "o" / "run.json").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=TIMEOUT)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == EXIT_INTERRUPTED, (p.returncode, err)
    assert "Traceback" not in err and "interrupted" in err
    assert json.loads((work / "o" / "run.json").read_text())["status"] in (
        "interrupted", "complete")


def test_exit_codes_are_documented():
    text = (REPO / "docs" / "ci.md").read_text()  # the one table of exit codes
    for code in (EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_DEVICE, EXIT_INCOMPLETE,
                 EXIT_INTERRUPTED):
        assert f"| {code} " in text, code


def test_quality_n_bounded(work):
    mcqcl_cli("quality", "sobol", "--n", "10000000", "--d", "2", cwd=work).refused(
        EXIT_USAGE, "pair terms")


# ---- the Python API ----------------------------------------------------------------------
def _points(**kw):
    return lambda: mcqcl.points(**{"sampler": "sobol", "n": 4, "d": 2, **kw})


def _estimate(**kw):
    return lambda: mcqcl.estimate(**{"integrand": "genz_gaussian", "sampler": "random",
                                     "d": 2, "n": 16, **kw})


@pytest.mark.parametrize("call,exc,arg", [
    (_points(seed=-1), McqclValueError, "seed"),
    (_points(seed="abc"), McqclTypeError, "seed"),
    (_points(seed=2 ** 70), McqclValueError, "seed"),
    (_points(seed=1.5), McqclTypeError, "seed"),
    (_points(seed=True), McqclTypeError, "seed"),
    (_points(start=2 ** 64 - 2), McqclValueError, "start"),
    (_points(start=-1), McqclValueError, "start"),
    (_points(n=None), McqclTypeError, "n"),
    (_points(n=4.0), McqclTypeError, "n"),
    (_points(d=True), McqclTypeError, "d"),
    (_points(trial=2 ** 40), McqclValueError, "trial"),
    (_points(device=3), McqclTypeError, "device"),
    (_points(sampler=None), McqclTypeError, "sampler"),
    (_points(randomize=5), McqclTypeError, "randomize"),
    (lambda: mcqcl.points("random", 10 ** 10, 4), McqclValueError, "n"),
    (_estimate(seed=-1), McqclValueError, "seed"),
    (_estimate(seed="abc"), McqclTypeError, "seed"),
    (_estimate(seed=2 ** 70), McqclValueError, "seed"),
    (_estimate(seed=1.5), McqclTypeError, "seed"),
    (_estimate(n=None), McqclTypeError, "n"),
    (_estimate(n=[16, None]), McqclTypeError, "n"),
    (_estimate(n=[]), McqclValueError, "n"),
    (_estimate(trials=True), McqclTypeError, "trials"),
    (_estimate(trials=0), McqclValueError, "trials"),
    (_estimate(d=0), McqclValueError, "d"),
    (_estimate(local_size=0), McqclValueError, "local_size"),
    (_estimate(lanes=3), McqclValueError, "lanes"),
    (_estimate(max_blocks_per_launch=0), McqclValueError, "max_blocks_per_launch"),
    (_estimate(device=3), McqclTypeError, "device"),
    (_estimate(trials=10 ** 9), McqclValueError, "trials"),
    (_estimate(n=2 ** 62), McqclValueError, "n"),
    (lambda: mcqcl.run_study(3), McqclTypeError, "study"),
    (lambda: mcqcl.run_study(TINY, "", quiet=True), mcqcl.McqclError, "--out: empty"),
    (lambda: mcqcl.run_study(TINY, "x", resume="yes"), McqclTypeError, "resume"),
    (lambda: mcqcl.run_study(TINY, "x", max_samples=-5), McqclValueError, "max_samples"),
    (lambda: mcqcl.run_study(dict(TINY, seed=2 ** 65), "x"), McqclValueError, "seed"),
])
def test_api_validation(call, exc, arg, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(exc) as info:
        call()
    assert isinstance(info.value, mcqcl.McqclError)
    assert str(info.value).startswith(arg) or f"{arg}:" in str(info.value), str(info.value)
    assert list(tmp_path.iterdir()) == []
