"""mcqcl's program binaries on disk (mcqcl.device): a later process loads a program's
binary, taken after its first launch, instead of building it from source; the numbers
are the same bits; a binary the runtime refuses is rebuilt; MCQCL_PROGRAM_CACHE=0 turns
it off."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyopencl as cl
import pytest

import mcqcl
from mcqcl import engine
from mcqcl.catalog.integrands import resolve_integrand
from mcqcl.device import Device, program_cache_dir

ROOT = Path(__file__).resolve().parents[1]
GAUSS = {"name": "genz_gaussian", "a": 5.0, "u": 0.5}


def _fresh(dev) -> Device:
    """A Device on the same context with an empty in-process program memo (what a new
    process sees, less the context)."""
    return Device(dev.context, dev.queue)


def _estimate(dev) -> np.ndarray:
    return mcqcl.estimate(GAUSS, "sobol", d=3, n=[64, 256], trials=3, randomize="owen",
                          seed=11, device=dev)["estimate"].to_numpy()


def test_a_second_device_loads_the_binary_and_gets_the_same_bits(dev, tmp_path, monkeypatch):
    monkeypatch.setenv("MCQCL_CACHE_DIR", str(tmp_path))
    first = _fresh(dev)
    a = _estimate(first)
    files = sorted((tmp_path / "programs").glob("*.bin"))
    assert first.builds == 1 and first.binary_loads == 0 and len(files) == 1
    second = _fresh(dev)
    b = _estimate(second)
    assert second.builds == 1 and second.binary_loads == 1
    assert a.tobytes() == b.tobytes()
    assert sorted((tmp_path / "programs").glob("*.bin")) == files


def test_a_refused_binary_is_deleted_and_the_program_rebuilt(dev, tmp_path, monkeypatch):
    monkeypatch.setenv("MCQCL_CACHE_DIR", str(tmp_path))
    a = _estimate(_fresh(dev))
    (path,) = (tmp_path / "programs").glob("*.bin")
    good = path.read_bytes()
    path.write_bytes(b"not a program binary" * 10)
    again = _fresh(dev)
    b = _estimate(again)
    assert again.binary_loads == 0 and again.builds == 1
    assert a.tobytes() == b.tobytes()
    # rebuilt from source and saved again after its first launch
    assert path.exists() and path.read_bytes()[:16] == good[:16]
    third = _fresh(dev)
    _estimate(third)
    assert third.binary_loads == 1


def test_program_cache_off(dev, tmp_path, monkeypatch):
    monkeypatch.setenv("MCQCL_CACHE_DIR", str(tmp_path))
    for off in ("0", "off", "False"):
        monkeypatch.setenv("MCQCL_PROGRAM_CACHE", off)
        assert program_cache_dir() is None
        d = _fresh(dev)
        _estimate(d)
        assert d.binary_loads == 0
    assert not (tmp_path / "programs").exists()
    monkeypatch.setenv("MCQCL_PROGRAM_CACHE", "1")
    assert program_cache_dir() == tmp_path / "programs"


def test_the_key_covers_source_and_options(dev):
    d = _fresh(dev)
    base = d._digest("kernel void k() {}", ["-DA=1"])
    assert base == d._digest("kernel void k() {}", ["-DA=1"])
    assert base != d._digest("kernel void k() { }", ["-DA=1"])
    assert base != d._digest("kernel void k() {}", ["-DA=2"])
    assert base != d._digest("kernel void k() {}", ["-DA=1", ""])


def test_an_unwritable_cache_only_costs_a_build(dev, tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache directory would be")
    monkeypatch.setenv("MCQCL_CACHE_DIR", str(blocker))
    d = _fresh(dev)
    f = resolve_integrand(GAUSS, 2)
    assert engine.prepare(d, "random", "none", f, 2) > 0
    assert d.builds == 1 and d.binary_loads == 0


_CHILD = """
import json, mcqcl
from mcqcl.device import get_device
df = mcqcl.estimate({"name": "genz_gaussian", "a": 5.0, "u": 0.5}, "halton", d=4,
                    n=[128, 1024], trials=2, randomize="permute_digits", seed=3)
dev = get_device()
print(json.dumps({"estimate": df["estimate"].tolist(), "builds": dev.builds,
                  "loads": dev.binary_loads}))
"""


def _child(pocl: Path, mcq: Path) -> dict:
    env = dict(os.environ, POCL_CACHE_DIR=str(pocl), MCQCL_CACHE_DIR=str(mcq),
               PYTHONPATH=str(ROOT))
    env.pop("MCQCL_PROGRAM_CACHE", None)
    out = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True,
                         text=True, timeout=600, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow  # three processes, one cold build
def test_the_binary_needs_no_pocl_cache(tmp_path):
    """A process with an empty PoCL cache and mcqcl's binaries loads every program from
    its binary (taken after the first launch, so it carries the work-group function too:
    benchmarks/bench_study.py shows the time) and gets the same bits."""
    if "portable" not in cl.get_platforms()[0].name.lower():
        pytest.skip("a PoCL property")
    mcq = tmp_path / "mcqcl"
    cold = _child(tmp_path / "pocl1", mcq)
    (tmp_path / "pocl2").mkdir()
    warm = _child(tmp_path / "pocl2", mcq)
    assert cold["loads"] == 0 and warm["loads"] == warm["builds"] == cold["builds"] >= 1
    assert warm["estimate"] == cold["estimate"]
