"""An estimated scene reference is planned work: validation runs none, the executor runs
each once on its device before the cells, and assembly of a split (Dask-style) cell
runs none."""
from __future__ import annotations

import pytest

from mcqcl.study import config
from mcqcl import engine
from mcqcl.execute import executor
from mcqcl.catalog import scene

STUDY = {
    "name": "refs",
    "samplers": [{"name": "halton", "randomize": "owen"}],
    "integrands": [{"name": "occluded", "strategy": "mis_balance",
                    "reference": {"n": 256, "trials": 4},
                    "scene": {"point": {"position": [0, 0, 0], "normal": [0, 0, 1]},
                              "bsdf": {"type": "lambert", "albedo": 0.8},
                              "lights": [{"type": "disk", "center": [0, 0, 1],
                                          "normal": [0, 0, -1], "radius": 0.6,
                                          "radiance": 4.0}],
                              "occluders": [{"type": "quad", "corner": [0.2, -1, 0.5],
                                             "edge1": [1, 0, 0], "edge2": [0, 2, 0]}]}}],
    "n": [16, 64], "trials": 4,
}


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MCQCL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(scene, "_REF_CACHE", {})


def _count_passes(monkeypatch) -> list:
    calls = []
    real = engine.run_pass

    def counting(*a, **k):
        calls.append(a[1:3])
        return real(*a, **k)

    monkeypatch.setattr(engine, "run_pass", counting)
    return calls


def test_validation_runs_no_reference(fresh_cache, monkeypatch):
    calls = _count_passes(monkeypatch)
    study = config.parse_study(STUDY)
    assert study.cells and not calls
    jobs = executor.plan_references(study.cells)
    assert len(jobs) == 1 and jobs[0].n == 256 and jobs[0].trials == 4
    assert not scene.known_reference(jobs[0].key)


def test_the_executor_runs_each_reference_once_on_its_device(dev, fresh_cache, monkeypatch):
    study = config.parse_study(STUDY)
    jobs = executor.plan_references(study.cells * 3)   # duplicates share one job
    assert len(jobs) == 1
    calls = _count_passes(monkeypatch)
    local = executor.LocalExecutor(dev)
    got = local.references(jobs)
    assert calls == [("sobol", "owen")]
    mean, se = got[jobs[0].key]
    assert scene.known_reference(jobs[0].key) and se > 0
    # The cells then resolve their exact value without running anything more.
    df = executor.run_cell(study.cells[0], study.seed, dev)
    assert calls.count(("sobol", "owen")) == 1 and len(calls) > 1  # the cell's own passes
    assert (df["exact"] == mean).all()


def test_assembly_runs_no_reference_and_refuses_an_unplanned_one(dev, fresh_cache,
                                                                 monkeypatch):
    study = config.parse_study(STUDY)
    cell = study.cells[0]
    units = executor.plan_units(cell, unit_samples=32)
    assert all(u.pass_index is not None for u in units)
    (job,) = executor.plan_references([cell])
    # Workers got the reference with their units (as the Dask executor sends it).
    value = executor.run_reference(job, dev)
    monkeypatch.setattr(scene, "_REF_CACHE", {})
    pieces = [(u.pass_index, executor.run_unit(u, study.seed, dev, {job.key: value})[0])
              for u in units]
    # A client that never saw the reference refuses to assemble (it would run it).
    monkeypatch.setattr(scene, "_REF_CACHE", {})
    monkeypatch.setenv("MCQCL_CACHE_DIR", "/nonexistent-mcqcl-cache")
    with pytest.raises(Exception, match="scene reference was not run"):
        executor.assemble_cell(cell, pieces)
    scene.remember_references({job.key: value})
    calls = _count_passes(monkeypatch)
    df = executor.assemble_cell(cell, pieces)
    assert not calls
    assert (df["exact"] == value[0]).all()
    whole = executor.run_cell(cell, study.seed, dev)
    # Bit for bit the whole cell, weight diagnostics included (assembly once looked up
    # weight tails for every power of two a pass reports, not only the cell's N).
    for col in ("n", "trial", "estimate", "weight_ess", "weight_max_share", "weight_khat"):
        assert df[col].astype(str).tolist() == whole[col].astype(str).tolist(), col
