"""The N a cell really uses, never above the ladder unless asked, and mcqcl run --dry-run
(issue 16, item 6)."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from mcqcl.study import dryrun
from mcqcl.study.config import Cell, load_study, parse_study
from mcqcl.errors import McqclError, StudyError
from mcqcl.catalog.quadrature import RULES
from mcqcl.catalog.registry import SAMPLERS, design_for

ROOT = Path(__file__).resolve().parents[1]


def _rule_sizes(name: str, d: int, limit: int) -> list[int]:
    """Every tensor grid size nodes(m)^d of a rule up to limit, by brute force."""
    rule = RULES[name]
    out = set()
    m = rule.min_m
    while rule.nodes_for(m) ** d <= limit:
        if rule.valid(m):
            out.add(rule.nodes_for(m) ** d)
        m += 1
    return sorted(out)


@pytest.mark.parametrize("name,d,req", [("simpson", 1, 262144), ("simpson", 6, 262144),
                                        ("trapezoid", 4, 262144), ("gauss_legendre", 6, 2048),
                                        ("gauss_legendre", 10, 262144)])
def test_design_never_above_the_ladder(name, d, req):
    s = SAMPLERS[name]
    nearest = s.design(req, d).n
    capped = design_for(s, req, d, req).n
    sizes = _rule_sizes(name, d, req)
    assert capped == max(sizes)                    # the largest grid not above N
    assert design_for(s, req, d, None).n == nearest
    if nearest <= req:
        assert capped == nearest


def test_jittered_capped_to_the_largest_grid_below():
    s = SAMPLERS["jittered"]
    assert s.design(262144, 8).n == 5 ** 8            # nearest: 390625 > 262144
    assert design_for(s, 262144, 8, 262144).n == 4 ** 8
    assert design_for(s, 65536, 8, 262144).n == 4 ** 8   # below the cap: unchanged


def _study(samplers, n=(16, 4096), dims=(10,)):
    return {"name": "t", "trials": 2, "n": list(n), "dims": list(dims), "samplers": samplers,
            "integrands": [{"name": "genz_gaussian", "a": 2.0, "u": 0.3}]}


def test_smallest_design_above_the_ladder_is_refused_unless_allowed():
    with pytest.raises(StudyError, match=r"^samplers\[0\]\.n at d = 10: .*59049.*"
                                         r"allow_larger_n: true"):
        parse_study(_study(["simpson"]))
    st = parse_study(_study([{"name": "simpson", "allow_larger_n": True}]))
    (cell,) = st.cells
    assert set(dryrun.planned_n(cell).values()) == {59049}
    warns = "; ".join(dryrun.cell_warnings(cell))
    assert "larger than the ladder's largest N (4096)" in warns
    assert "one point: no slope" in warns
    with pytest.raises(StudyError, match=r"samplers\[0\]\.allow_larger_n: expected true"):
        parse_study(_study([{"name": "simpson", "allow_larger_n": "yes"}]))


def test_api_refuses_too_large_a_design():
    import mcqcl

    with pytest.raises(McqclError, match="allow_larger_n"):
        mcqcl.estimate({"name": "genz_gaussian"}, "simpson", d=10, n=[16, 4096])


def test_many_samples_warned():
    cell = Cell("random", "none", "f", 2, 1000, (2 ** 40,), {"name": "genz_gaussian"})
    assert any("> 1e12" in w for w in dryrun.cell_warnings(cell))


def test_a_chain_counts_its_steps():
    """A Metropolis cell's cost is its chains' steps: burn_in + thin x N a trial, in the
    sample limit (tests/test_hostile.py), the dry run and its warning."""
    plain = Cell("random", "none", "f", 1, 4, (16, 64), {"name": "genz_gaussian"})
    chain = Cell("random", "none", "f", 1, 4, (16, 64), {"name": "genz_gaussian"},
                 chain_steps=(1000, 3))
    assert plain.steps == plain.samples == 4 * 64
    assert chain.samples == 4 * 64 and chain.steps == 4 * (1000 + 3 * 64)
    big = Cell("random", "none", "f", 1, 2, (16,), {"name": "genz_gaussian"},
               chain_steps=(2 ** 40, 1))
    assert any("> 1e12" in w for w in dryrun.cell_warnings(big))
    assert not dryrun.cell_warnings(plain)


def _cli(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "mcqcl", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow  # whole study / several processes: the full suite runs it
def test_dry_run_lists_yaml_order_and_source_takes_its_index(tmp_path):
    study = tmp_path / "s.yaml"
    # YAML order: sobol before random (the plan sorts random first).
    study.write_text("name: s\ntrials: 2\nn: [16, 64, 4096]\ndims: [2, 3]\n"
                     "samplers: [{name: sobol, randomize: owen}, random, trapezoid]\n"
                     "integrands: [{name: genz_gaussian}]\n")
    res = _cli("run", str(study), "--dry-run", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]   # nothing written
    rows = [ln.split() for ln in res.stdout.splitlines() if re.match(r"^\s*\d+\s", ln)]
    assert [int(r[0]) for r in rows] == list(range(6))
    assert [(r[1], int(r[3])) for r in rows] == [
        ("sobol/owen", 2), ("sobol/owen", 3), ("random", 2), ("random", 3),
        ("trapezoid", 2), ("trapezoid", 3)]
    # d = 3: 16 is no cube; the nearest trapezoid grid is 3^3 = 27 (d = 2: all squares).
    lines = {int(r[0]): ln for r, ln in zip(rows, [ln for ln in res.stdout.splitlines()
                                                   if re.match(r"^\s*\d+\s", ln)])}
    assert "N remapped to the trapezoid grid: 16->27" in lines[5]
    assert "remapped" not in lines[4] and "remapped" not in lines[0]
    for k, r in enumerate(rows):
        src = _cli("source", str(study), "--cell", str(k), cwd=tmp_path)
        assert src.returncode == 0, src.stderr
        head = src.stdout.splitlines()[0]
        assert f"sampler='{r[1].split('/')[0]}'" in head and f"d={r[3]}," in head, head


@pytest.mark.slow  # whole study / several processes: the full suite runs it
def test_a_run_says_when_n_are_remapped(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text("name: s\ntrials: 2\nn: [16, 64]\ndims: [3]\n"
                     "samplers: [random, trapezoid]\nintegrands: [{name: genz_gaussian}]\n")
    st = load_study(study)
    assert dryrun.remapped_cells(st) == 1 == sum(c.sampler == "trapezoid" for c in st.cells)
    res = _cli("run", str(study), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "1 cell(s) use an N other than the one requested" in res.stderr
    quiet = _cli("run", str(study), "--out", str(tmp_path / "out2"), "--quiet", cwd=tmp_path)
    assert "other than the one requested" not in quiet.stderr
