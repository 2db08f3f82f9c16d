"""The command line as a user meets it: every option has help (choices and defaults
shown), ``quality`` prints significant digits and the star discrepancy, a closed pipe
ends quietly, cells are listed in the study file's order with the index ``source --cell``
takes, and the generated source cites only files the repository has."""
import argparse
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

import mcqcl
from mcqcl import cli
from mcqcl.study.config import load_study
from mcqcl.quality import star_discrepancy

ROOT = Path(__file__).resolve().parents[1]


def _verbs():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def test_every_option_of_every_verb_has_help_and_shows_its_default():
    for verb, parser in _verbs().items():
        text = " ".join(parser.format_help().split())
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            name = "/".join(action.option_strings) or action.dest
            assert action.help, f"mcqcl {verb} {name}: no help text"
            if (action.option_strings and action.nargs != 0
                    and action.default not in (None, argparse.SUPPRESS)):
                shown = action.default if not isinstance(action.default, list) else \
                    action.default[0]
                assert re.search(rf"default:? {re.escape(str(shown))}", text), \
                    f"mcqcl {verb} {name}: default {action.default!r} not in its help"
    points = _verbs()["points"].format_help()
    assert "sobol" in points and "owen" in points     # the choices are listed


def test_choices_are_checked_by_the_parser(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["points", "sobbol", "--n", "4", "--d", "2"])
    assert exc.value.code == 2
    assert "invalid choice: 'sobbol'" in capsys.readouterr().err


def test_quality_significant_digits_and_star_discrepancy(dev, tmp_path, capsys):
    out = tmp_path / "q.csv"
    assert cli.main(["quality", "halton", "--n", "64", "--d", "2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    header, row = text.strip().splitlines()
    cols = header.split()
    assert "star" in cols and "star_kind" in cols
    values = dict(zip(cols, row.split()))
    pts = mcqcl.points("halton", 64, 2)
    expected, kind = star_discrepancy(pts)
    assert values["star_kind"] == kind == "exact"
    assert values["star"] == f"{expected:.4g}"
    table = pd.read_csv(out)                # the CSV keeps full precision
    assert table["star"].item() == pytest.approx(expected, rel=1e-15)
    for metric in ("centered", "l2_star", "wrap_around", "mixture"):
        shown = values[metric]
        assert shown == f"{table[metric].item():.4g}"   # 4 significant digits
        assert len(re.sub(r"e.*|[-.]", "", shown).lstrip("0")) <= 4
    assert cli.main(["quality", "halton", "--n", "64", "--d", "2", "--no-star"]) == 0
    assert "star" not in capsys.readouterr().out.splitlines()[0].split()


@pytest.mark.parametrize("argv", [["list"], ["points", "sobol", "--n", "200000", "--d", "4"]])
def test_closed_pipe_ends_without_a_traceback(dev, argv):
    proc = subprocess.Popen([sys.executable, "-m", "mcqcl", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=ROOT)
    proc.stdout.readline()
    proc.stdout.close()            # `| head -1`
    err = proc.stderr.read().decode()
    rc = proc.wait(timeout=120)
    # `list` fits in the pipe's buffer: it may finish writing before the reader closes
    # (exit 0) or meet the closed pipe at its final flush (141); 200000 points cannot fit
    assert rc == 141 or (argv == ["list"] and rc == 0), rc
    assert "Traceback" not in err and "BrokenPipeError" not in err, err


STUDY = {
    "name": "order", "seed": 1, "trials": 2, "n": [16, 32], "dims": [3, 2],
    "samplers": ["sobol", "random", "halton"],
    "integrands": [{"name": "zeta", "expr": "x[0]", "exact": 0.5},
                   {"name": "alpha", "expr": "x[1] * x[1]", "exact": 1.0 / 3.0}],
}


def test_list_cells_in_yaml_order_and_source_takes_that_index(dev, tmp_path, capsys):
    path = tmp_path / "order.yaml"
    path.write_text(yaml.safe_dump(STUDY, sort_keys=False))
    assert cli.main(["list-cells", str(path)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    rows = [line.split() for line in lines[1:]]
    assert [r[0] for r in rows] == [str(i) for i in range(12)]
    listed = [(r[1], r[3], int(r[4])) for r in rows]
    expected = [(s, g["name"], d) for s in STUDY["samplers"] for g in STUDY["integrands"]
                for d in STUDY["dims"]]
    assert listed == expected
    # the plan (trials.csv order) is unchanged: grouped by compiled variant
    study = load_study(path)
    assert [c.sampler for c in study.cells][:4] == ["halton"] * 4
    for k in (0, 5, 11):
        assert cli.main(["source", str(path), "--cell", str(k)]) == 0
        src = capsys.readouterr().out
        sampler, integrand, d = expected[k]
        assert f"sampler='{sampler}'" in src.splitlines()[0]
        assert f"#define MCQ_D {d}" in src
        body = STUDY["integrands"][[g["name"] for g in STUDY["integrands"]].index(
            integrand)]["expr"]
        assert body in src
    assert cli.main(["source", str(path), "--cell", "12"]) == 2
    assert "--cell: expected 0 .. 11" in capsys.readouterr().err


def test_generated_source_cites_only_files_the_repository_has(dev, capsys):
    study = ROOT / "configs" / "quickstart.yaml"
    cells = load_study(study).cells_in_yaml_order()
    files = {p.name for p in ROOT.rglob("*") if p.is_file() and ".git" not in p.parts}
    paths = {str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file()}
    seen = set()
    for k in range(len(cells)):
        assert cli.main(["source", str(study), "--cell", str(k)]) == 0
        src = capsys.readouterr().out
        for name in re.findall(r"\b[\w/]+\.(?:h|cl|py|md|txt|yaml)\b", src):
            if name.startswith(("util/", "pbrt")):   # pbrt-v4's files, cited as a model
                continue
            seen.add(name)
            assert name in paths or name in files, f"the source cites {name}, not in the repository"
        for doc in re.findall(r"\b[A-Z][A-Z_]{3,}\b(?=[:\s)])", src):
            if doc.startswith("MCQ") or doc in {"OPENCL", "EXTENSION"}:
                continue
            assert not (doc.endswith(("NOTES", "DESIGN", "CONVENTIONS"))), doc
    assert "estimate.cl" in seen and "mcq_common.h" in seen


@pytest.mark.parametrize("argv, near", [(["runn", "x.yaml"], "'run'"),
                                        (["points", "sobl", "--n", "4", "--d", "2"],
                                         "'sobol'")])
def test_a_mistyped_verb_or_choice_gets_a_suggestion(argv, near, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    assert f"did you mean {near}?" in capsys.readouterr().err


def test_list_prints_the_named_sections_only(capsys):
    assert cli.main(["list"]) == 0
    everything = capsys.readouterr().out
    for section in cli.LIST_SECTIONS:
        assert cli.main(["list", section]) == 0
        part = capsys.readouterr().out
        assert part and part in everything
        assert part.splitlines()[0].startswith(section)
    assert cli.main(["list", "warps", "samplers"]) == 0
    out = capsys.readouterr().out
    assert out.index("warps") < out.index("samplers:") and "randomizations:" not in out
    assert cli.main(["list", "sampler"]) == 2
    assert "did you mean 'samplers'?" in capsys.readouterr().err
