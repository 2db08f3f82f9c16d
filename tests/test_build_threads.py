"""Programs of a study built by several threads at once (issue 18)."""
from __future__ import annotations

import pytest

from mcqcl.execute import runner
from mcqcl.study.config import parse_study
from mcqcl.device import Device, get_device
from mcqcl.errors import McqclValueError

STUDY = {"name": "threads", "seed": 1, "trials": 2, "n": [16, 64], "dims": [2, 3],
         "samplers": ["random", {"name": "sobol", "randomize": "shift"}],
         "integrands": [{"name": "genz_gaussian", "a": 2.0, "u": 0.5},
                        {"name": "genz_oscillatory", "a": 1.0, "u": 0.2}]}


def test_build_workers(monkeypatch):
    monkeypatch.delenv("MCQCL_BUILD_THREADS", raising=False)
    assert runner.build_workers(1) == 1
    assert 1 <= runner.build_workers(100) <= 8
    # PoCL serialises its builds: one thread there (the override still wins)
    import types

    pocl = types.SimpleNamespace(device=types.SimpleNamespace(
        platform=types.SimpleNamespace(name="Portable Computing Language")))
    assert runner.build_workers(100, pocl) == 1
    monkeypatch.setenv("MCQCL_BUILD_THREADS", "3")
    assert runner.build_workers(100) == 3 and runner.build_workers(2) == 2
    assert runner.build_workers(100, pocl) == 3
    for bad in ("0", "two"):
        monkeypatch.setenv("MCQCL_BUILD_THREADS", bad)
        with pytest.raises(McqclValueError, match="MCQCL_BUILD_THREADS"):
            runner.build_workers(10)


def test_threaded_builds_build_each_program_once(monkeypatch):
    study = parse_study(STUDY)
    shared = get_device()
    monkeypatch.setenv("MCQCL_BUILD_THREADS", "1")
    one = Device(shared.context, shared.queue)      # its own program cache
    per_one, info_one = runner.build_programs(study.cells, one, quiet=True)
    monkeypatch.setenv("MCQCL_BUILD_THREADS", "4")
    many = Device(shared.context, shared.queue)
    per_many, info_many = runner.build_programs(study.cells, many, quiet=True)
    assert set(per_one) == set(per_many) == {c.cell_id for c in study.cells}
    assert info_one["programs"] == info_many["programs"] == len(many.build_seconds) > 1
    assert set(one.build_seconds) == set(many.build_seconds)
