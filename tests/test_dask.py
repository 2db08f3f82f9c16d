"""Distributed execution: work units merge exactly (in-process, no Dask needed), a Dask
run (``--scheduler local:2``, an existing cluster, a worker killed mid-run, a resume
across executors) writes the local run's estimates bit for bit, and a missing Dask or a
bad scheduler is a clear error that writes nothing."""
import json
import os
import re
import sys

import numpy as np
import pandas as pd
import pytest
import yaml

from mcqcl import cli, engine
from mcqcl.execute import executor, runner
from mcqcl.study.config import StudyError, parse_study
from mcqcl.catalog.integrands import resolve_integrand
from mcqcl.results.schema import TIMING_COLUMNS

KEYS = ["sampler", "randomize", "integrand", "d", "n", "trial"]
EXACT = ["n_requested", "estimate", "exact", "error"]

# Small (a few seconds per run), with a cell of every kind a unit can be: whole cells,
# trial ranges (random, owen: 8 trials x 2^12 > 4096), aligned block slices (sobol/none
# has one trial of 2^13 points = 2 blocks), and a per-N design (jittered).
STUDY = {
    "name": "dasky", "seed": 5, "trials": 8, "n": {"powers_of_two": [4, 13]},
    "dims": [2],
    "samplers": [{"name": "random", "n": {"powers_of_two": [4, 12]}},
                 {"name": "sobol", "randomize": "owen", "n": {"powers_of_two": [4, 12]}},
                 "sobol", {"name": "jittered", "n": [16, 64, 256, 1024]}],
    "integrands": [{"name": "genz_gaussian", "a": 2.0},
                   {"name": "wave", "expr": "1.0 + cos(2*M_PI*x[0]) * x[1]", "exact": 1.0}],
    "executor": {"type": "dask", "address": "local:2", "unit_samples": 4096},
}


def write(tmp_path, data, name="study.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def trials_text(out):
    """trials.csv as written (text: bit for bit), sorted on the cell keys, n, trial."""
    df = pd.read_csv(out / "trials.csv", dtype=str)
    df = df.astype({"d": int, "n": int, "trial": int})
    return df.sort_values(KEYS).reset_index(drop=True)[KEYS + EXACT]


@pytest.fixture(scope="module")
def reference(dev, tmp_path_factory):
    """The plain in-process run of STUDY."""
    out = tmp_path_factory.mktemp("ref") / "out"
    runner.run_study(parse_study(STUDY), out, quiet=True, make_plots=False,
                     scheduler="local")
    return out


def _children():
    """This process's descendants, but multiprocessing's resource tracker and fork server:
    singletons that live as long as this process, started by the first spawned worker
    and the first plot worker (mcqcl.report.plots.PlotPool)."""
    import psutil

    out = set()
    for p in psutil.Process().children(recursive=True):
        try:
            cmd = " ".join(p.cmdline())
            if "resource_tracker" not in cmd and "forkserver" not in cmd:
                out.add(p.pid)
        except psutil.NoSuchProcess:
            pass
    return out


def _alive(pids):
    """Those of ``pids`` still running after a grace period of 10 s."""
    import psutil

    procs = []
    for p in pids:
        try:
            procs.append(psutil.Process(p))
        except psutil.NoSuchProcess:
            pass
    return psutil.wait_procs(procs, timeout=10)[1]


@pytest.fixture(scope="module")
def cluster():
    """A loopback LocalCluster of two single-threaded worker processes (as local:2)."""
    distributed = pytest.importorskip("distributed")
    before = _children()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as lc:
        with distributed.Client(lc) as client:
            yield lc, client
    left = _alive(_children() - before)
    assert not left, f"processes left behind: {left}"  # no worker or nanny


# ---- units merge exactly (no Dask) ---------------------------------------------------
@pytest.mark.parametrize("n_total", [1, 5, 4096, 4097, 3 * 4096 + 17, 1 << 16, 100003])
def test_block_slices_merge_to_the_whole_pass(dev, n_total):
    f = resolve_integrand({"name": "genz_oscillatory", "a": 1.5, "u": 0.2}, 3)
    args = (dev, "sobol", "owen", f, 3, n_total, 3, 7)
    whole = engine.run_pass(*args, trial_first=2)
    for q in range(engine.pass_log2_tree(n_total) + 1):
        slices = [engine.run_blocks(*args, trial_first=2, block_first=b0, log2_blocks=q,
                                    max_blocks_per_launch=2)
                  for b0 in range(0, engine.pass_blocks(n_total), 1 << q)]
        merged = engine.merge_slices(slices[::-1])  # any arrival order
        assert merged.keys() == whole.sums.keys()
        for n in merged:
            np.testing.assert_array_equal(merged[n], whole.sums[n], err_msg=f"q={q} n={n}")
    with pytest.raises(ValueError, match="cover blocks"):  # a slice twice, or missing
        engine.merge_slices(slices[1:] if len(slices) > 1 else slices * 2)
    with pytest.raises(ValueError, match="not an aligned slice"):
        engine.run_blocks(*args, log2_blocks=engine.pass_log2_tree(n_total) + 1)


def test_trial_ranges_are_the_same_trials(dev):
    f = resolve_integrand({"name": "genz_gaussian"}, 2)
    full = engine.run_pass(dev, "halton", "permute_digits", f, 2, 5000, 6, 9)
    part = engine.run_pass(dev, "halton", "permute_digits", f, 2, 5000, 2, 9, trial_first=3)
    for n in full.sums:
        np.testing.assert_array_equal(full.sums[n][3:5], part.sums[n])


@pytest.mark.parametrize("sampler", ["random", "jittered", "sobol", "halton",
                                     "gauss_legendre", "midpoint"])
def test_split_cells_equal_run_cell(dev, sampler):
    randomize = {"sobol": "owen", "halton": "permute_digits", "midpoint": "shift"}
    data = {"name": "s", "seed": 11, "trials": 5, "n": {"powers_of_two": [0, 14]},
            "dims": [2], "samplers": [{"name": sampler,
                                       "randomize": randomize.get(sampler, "none")}],
            "integrands": [{"name": "genz_product_peak"},
                           {"name": "w", "expr": "x[0] * x[1]", "exact": 0.25}]}
    if sampler == "sobol":
        data["samplers"].append("sobol")  # deterministic: one trial, block slices only
    for cell in parse_study(data).cells:
        ref = executor.run_cell(cell, 11, dev)
        for unit_samples in (4096, 3 * 4096):
            units = executor.plan_units(cell, unit_samples)
            assert len(units) > 1
            pieces = [(u.pass_index, executor.run_unit(u, 11, None)[0]) for u in units]
            got = executor.assemble_cell(cell, pieces[::-1])
            cols = [c for c in ref.columns if c not in TIMING_COLUMNS]
            pd.testing.assert_frame_equal(ref[cols], got[cols], check_exact=True)
        assert executor.plan_units(cell, 1 << 30) == [executor.Unit(cell)]


@pytest.mark.parametrize("estimator", [
    {"type": "control_variate", "g": {"expr": "x[0] + x[1]", "exact": 1.0},
     "coefficient": "cross"},           # four channels, beta pooled over all trials
    {"type": "mis", "strategies": ["uniform", {"warp": "power", "exponent": 0.5}],
     "mode": "one_sample"},
    # Pareto smoothing needs the merged tails and the double-double sums' residuals
    {"type": "is", "warp": "power", "exponent": 0.5, "smooth": "psis"},
    {"type": "is", "warp": "power", "exponent": 0.5, "defensive": 0.2},
])
def test_split_estimator_cells_equal_run_cell(dev, estimator):
    """Channelled sums merge across trial ranges and block slices, and an estimator that
    combines the trials (cross-fitted beta) sees all of them."""
    data = {"name": "e", "seed": 5, "trials": 5, "n": {"powers_of_two": [0, 14]},
            "dims": [2], "samplers": ["random", {"name": "sobol", "randomize": "owen"}],
            "integrands": [{"name": "w", "expr": "exp(x[0] * x[1])", "exact": 1.3179021514544038,
                            "estimator": estimator}]}
    for cell in parse_study(data).cells:
        ref = executor.run_cell(cell, 5, dev)
        units = executor.plan_units(cell, 4096)
        assert len(units) > 1
        pieces = [(u.pass_index, executor.run_unit(u, 5, None)[0]) for u in units]
        got = executor.assemble_cell(cell, pieces[::-1])
        cols = [c for c in ref.columns if c not in TIMING_COLUMNS]
        pd.testing.assert_frame_equal(ref[cols], got[cols], check_exact=True)


# ---- on Dask ---------------------------------------------------------------------------
def test_scheduler_local2_equals_local_run(reference, tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    study = write(tmp_path, dict(STUDY, executor={"type": "local"}))
    before = _children()
    assert cli.main(["run", str(study), "--out", str(out), "--quiet",
                     "--scheduler", "local:2"]) == 0
    assert not _alive(_children() - before)  # the LocalCluster is gone
    pd.testing.assert_frame_equal(trials_text(out), trials_text(reference))
    # Plan order too, and the same cells/ files.
    a = pd.read_csv(out / "trials.csv", dtype=str).drop(columns=list(TIMING_COLUMNS))
    b = pd.read_csv(reference / "trials.csv", dtype=str).drop(columns=list(TIMING_COLUMNS))
    pd.testing.assert_frame_equal(a, b)
    assert sorted(p.name for p in (out / "cells").glob("*.csv")) == sorted(
        p.name for p in (reference / "cells").glob("*.csv"))
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "complete"
    assert run["executor"]["type"] == "dask" and run["executor"]["workers"] == 2
    assert run["device"]["fp64"]


def make_killer(log_path, marker_path, victim):
    """A worker plugin: every unit that starts executing is logged with the worker's
    pid; the first start of the unit whose key ends in ``victim`` kills its worker
    process on the spot (as a crash or an OOM kill would)."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class KillOnce(WorkerPlugin):
        def transition(self, key, start, finish, **kwargs):
            if finish != "executing" or not str(key).startswith("mcqcl-"):
                return
            with open(log_path, "a") as fh:
                fh.write(f"{key} {os.getpid()}\n")
            if str(key).endswith(victim):
                try:
                    fd = os.open(marker_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                except FileExistsError:
                    return
                os.write(fd, str(os.getpid()).encode())
                os.close(fd)
                os._exit(17)

    return KillOnce()


def test_killed_worker_only_reruns_its_units(reference, cluster, tmp_path):
    lc, client = cluster
    study = parse_study(STUDY)
    # The victim: the second unit of a cell split into trial ranges, mid-run.
    split = [c for c in study.cells if len(executor.plan_units(c, 4096)) > 2]
    victim = f"-{split[len(split) // 2].cell_id}-1"
    log, marker = tmp_path / "executed.log", tmp_path / "killed"
    client.register_plugin(make_killer(str(log), str(marker), victim), name="kill-once")
    try:
        out = tmp_path / "out"
        runner.run_study(study, out, quiet=True, make_plots=False,
                         scheduler=lc.scheduler_address)
    finally:
        client.unregister_worker_plugin("kill-once")
    assert marker.exists(), "the victim unit never ran"
    pd.testing.assert_frame_equal(trials_text(out), trials_text(reference))
    dead = marker.read_text()
    starts = [line.split() for line in log.read_text().splitlines()]
    units = sum(len(executor.plan_units(c, 4096)) for c in study.cells)
    assert len({k for k, _ in starts}) == units         # every unit ran
    ran = [pid for k, pid in starts if k.endswith(victim)]
    assert len(ran) == 2 and ran[0] == dead != ran[1]    # killed, then run elsewhere
    first = {}
    for key, pid in starts:
        if key in first:  # a re-run: only of units the dead worker had run or held
            assert first[key] == dead, f"{key} re-ran, first on {first[key]}, not {dead}"
        first.setdefault(key, pid)
    client.wait_for_workers(2, timeout=30)             # the nanny restarted it


def test_resume_across_executors(reference, cluster, tmp_path, monkeypatch):
    """Interrupted in-process, resumed on Dask: the same study as an uninterrupted run."""
    lc, _ = cluster
    study = write(tmp_path, STUDY)
    out = tmp_path / "out"
    calls = {"n": 0}
    real = executor.run_cell

    def flaky(cell, seed, dev, **kw):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(cell, seed, dev, **kw)

    monkeypatch.setattr(executor, "run_cell", flaky)
    assert cli.main(["run", str(study), "--out", str(out), "--quiet",
                     "--scheduler", "local"]) == 130
    assert len(list((out / "cells").glob("*.csv"))) == 3
    monkeypatch.setattr(executor, "run_cell", real)
    assert cli.main(["run", str(study), "--out", str(out), "--quiet", "--resume",
                     "--scheduler", lc.scheduler_address]) == 0
    a = pd.read_csv(out / "trials.csv", dtype=str).drop(columns=list(TIMING_COLUMNS))
    b = pd.read_csv(reference / "trials.csv", dtype=str).drop(columns=list(TIMING_COLUMNS))
    pd.testing.assert_frame_equal(a, b)


# ---- errors ------------------------------------------------------------------------------
def test_without_dask_the_message_is_clear(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    out = tmp_path / "out"
    study = write(tmp_path, dict(STUDY, executor={"type": "local"}))
    assert cli.main(["run", str(study), "--out", str(out), "--scheduler", "local:2"]) == 2
    err = capsys.readouterr().err
    assert "mcqcl: error:" in err and "'distributed' package" in err
    assert "pip install 'mcqcl[dask]'" in err
    assert not out.exists()
    # The same from the study's executor key.
    assert cli.main(["run", str(write(tmp_path, STUDY)), "--out", str(out)]) == 2
    assert "pip install 'mcqcl[dask]'" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("bad,match", [
    ("nowhere", r"--scheduler: expected local \(in-process\), local:N"),
    ("local:0", r"--scheduler: local:N needs a number of workers N >= 1"),
])
def test_bad_scheduler_exits_2(tmp_path, capsys, bad, match):
    out = tmp_path / "out"
    study = write(tmp_path, dict(STUDY, executor={"type": "local"}))
    assert cli.main(["run", str(study), "--out", str(out), "--scheduler", bad]) == 2
    assert re.search(match, capsys.readouterr().err)
    assert not out.exists()


@pytest.mark.parametrize("executor_value,match", [
    ("dask", r"^executor: expected a mapping \{type, address, unit_samples\}"),
    ({"type": "spark"}, r"^executor.type: unknown executor 'spark'; choose one of local, dask"),
    ({"type": "dask"}, r"^executor.address: missing; type dask needs a scheduler address"),
    ({"type": "dask", "address": "tcp:/x"}, r"^executor.address: expected local"),
    ({"type": "dask", "address": "local"}, r"^executor.address: 'local' is the in-process"),
    ({"type": "dask", "address": "local:2", "unit_samples": 10},
     r"^executor.unit_samples: expected an integer >= 4096"),
    ({"type": "local", "address": "local:2"}, r"^executor.address: only for type dask"),
    ({"type": "dask", "address": "local:2", "workers": 3},
     r"^executor.workers: unknown key; allowed keys are type, address, unit_samples"),
])
def test_executor_key_errors_name_their_path(executor_value, match):
    with pytest.raises(StudyError, match=match):
        parse_study(dict(STUDY, executor=executor_value))


def test_executor_key_defaults():
    assert parse_study({k: v for k, v in STUDY.items() if k != "executor"}).executor == {
        "type": "local"}
    spec = parse_study(dict(STUDY, executor={"address": "tcp://10.0.0.1:8786"})).executor
    assert spec == {"type": "dask", "address": "tcp://10.0.0.1:8786",
                    "unit_samples": 1 << 26}
    study = parse_study(STUDY)
    assert runner.executor_spec(study, "local") == {"type": "local"}
    assert runner.executor_spec(study, "sched:8786") == {
        "type": "dask", "address": "sched:8786", "unit_samples": 4096}
