"""Every runnable code block of README.md and docs/*.md runs, so the docs cannot drift.

The convention (docs/ci.md, "Code blocks in the docs"): a ```python block runs as it is
written, alone, in a fresh namespace, from a scratch directory where ``configs/`` is the
repository's; the line before its fence may say ``<!-- skip: REASON -->`` (not run) or
``<!-- slow -->`` (run in the slow tier). A ```yaml block preceded by ``<!-- study -->``
must be a valid study file."""
import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```[ \t]*$", re.M | re.S)
MARK = re.compile(r"<!--\s*(skip|slow|study)\b:?\s*(.*?)\s*-->\s*$")


def doc_blocks(path: Path):
    """(language, code, first line number, marker, marker text) of each fenced block."""
    text = path.read_text(encoding="utf-8")
    for m in FENCE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        mark = MARK.search(before)
        yield (m.group(1).lower(), m.group(2), line, mark.group(1) if mark else None,
               mark.group(2) if mark else "")


def _docs():
    return [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))


def _cases(language: str, want_mark=None):
    cases = []
    for path in _docs():
        for lang, code, line, mark, why in doc_blocks(path):
            if lang != language:
                continue
            if want_mark is not None and mark != want_mark:
                continue
            marks = [pytest.mark.slow] if mark == "slow" else []
            if mark == "skip":
                marks.append(pytest.mark.skip(reason=why or "marked skip"))
            cases.append(pytest.param(path, line, code, marks=marks,
                                      id=f"{path.relative_to(ROOT)}:{line}"))
    return cases


def test_the_convention_finds_blocks():
    langs = {lang for p in _docs() for lang, *_ in doc_blocks(p)}
    assert {"python", "yaml", "sh"} <= langs
    assert len(_cases("python")) >= 3
    for p in _docs():   # a skip says why
        for _, _, line, mark, why in doc_blocks(p):
            assert mark != "skip" or why, f"{p.name}:{line}: '<!-- skip: REASON -->'"


@pytest.mark.parametrize("path, line, code", _cases("python"))
def test_python_block_runs(path, line, code, dev, tmp_path, monkeypatch):
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{path.name}:{line}", "exec"), {"__name__": "__doc_block__"})


@pytest.mark.parametrize("path, line, code", _cases("yaml", "study"))
def test_study_block_is_a_valid_study(path, line, code):
    from mcqcl.study.config import parse_study

    study = parse_study(yaml.safe_load(code))
    assert study.cells
