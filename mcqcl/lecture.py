"""The lecture's studies that are not a grid of cells: a study file with a top-level
``kind`` (``bias_variance``: :mod:`mcqcl.consistency`; ``koksma_hlawka``:
:mod:`mcqcl.koksma_hlawka`) is run here instead of by :mod:`mcqcl.runner`.

The output directory follows the runner's rules (:func:`mcqcl.store.choose_target`: an
existing results directory is never replaced without ``force``) and holds what
``mcqcl check`` reads: run.json (status ``complete``, the resolved study with its
``expect``), a slopes.csv whose key columns the expectations select on, and checks.csv
(one row per expectation and matched row, evaluated once here), beside the kind's own
table and plots. docs/lecture.md describes the files.
"""
from __future__ import annotations

import datetime as _dt
import json
import platform
import sys
import time
from pathlib import Path

import pandas as pd

from . import __version__, analysis, store
from .check import CHECKS_FILE
from .errors import McqclTypeError, StudyError, short

KINDS = ("bias_variance", "koksma_hlawka")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _err(path: str, msg: str) -> StudyError:
    return StudyError(f"{path}: {msg}")


def read(path) -> tuple[dict, str]:
    """The mapping and text of a study file (bounded, safe YAML: :mod:`mcqcl.safeyaml`)."""
    from .safeyaml import load_yaml, read_study_text

    text = read_study_text(path)
    try:
        return load_yaml(text), text
    except StudyError as exc:
        raise StudyError(f"{path}: {exc}") from None


def kind_of(data) -> str | None:
    """The study's ``kind`` (one of :data:`KINDS`), or None for a plain study of cells;
    StudyError for an unknown kind."""
    if not isinstance(data, dict) or "kind" not in data:
        return None
    kind = data["kind"]
    if kind not in KINDS:
        raise _err("kind", f"{short(kind)} is not a study kind; choose one of "
                   f"{', '.join(KINDS)} (or leave 'kind' out for a study of cells)")
    return kind


def file_kind(path) -> str | None:
    """:func:`kind_of` the study file ``path``."""
    try:
        data, _ = read(path)
    except StudyError:
        return None     # the plain loader says what is wrong with it
    try:
        return kind_of(data)
    except StudyError as exc:
        raise StudyError(f"{Path(path).name}: {exc}") from None


# ---- common keys -------------------------------------------------------------------------
def check_keys(data: dict, allowed, path: str = "") -> None:
    for k in data:
        if k not in allowed:
            where = f"{path}.{k}" if path else str(k)
            raise _err(where, f"unknown key; the keys are {', '.join(allowed)}")


def pos_int(v, path: str, minimum: int = 1, maximum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum or (
            maximum is not None and v > maximum):
        rng = f"in {minimum} .. {maximum}" if maximum is not None else f">= {minimum}"
        raise _err(path, f"expected an integer {rng}, got {short(v)}")
    return int(v)


def n_values(v, path: str = "n", maximum: int = 1 << 24) -> list[int]:
    """``n``: a list of sizes or ``{powers_of_two: [lo, hi]}``."""
    if isinstance(v, dict):
        check_keys(v, ("powers_of_two",), path)
        p = v.get("powers_of_two")
        if not (isinstance(p, list) and len(p) == 2 and all(
                isinstance(x, int) and not isinstance(x, bool) for x in p)
                and 0 <= p[0] <= p[1] <= maximum.bit_length() - 1):
            raise _err(f"{path}.powers_of_two", f"expected [lo, hi] with 0 <= lo <= hi <= "
                       f"{maximum.bit_length() - 1}, got {short(p)}")
        return [1 << k for k in range(p[0], p[1] + 1)]
    if not isinstance(v, list) or not v:
        raise _err(path, "expected a list of sizes or {powers_of_two: [lo, hi]}")
    return sorted({pos_int(x, f"{path}[{i}]", 1, maximum) for i, x in enumerate(v)})


def sampler_entry(v, path: str = "sampler") -> tuple[str, str]:
    """``sampler``: a name or ``{name, randomize}``, checked against the catalogue."""
    from .registry import RANDOMIZATIONS, SAMPLERS

    if isinstance(v, str):
        v = {"name": v}
    if not isinstance(v, dict):
        raise _err(path, f"expected a sampler name or {{name, randomize}}, got {short(v)}")
    check_keys(v, ("name", "randomize"), path)
    name, rand = v.get("name"), v.get("randomize", "none")
    if name not in SAMPLERS or SAMPLERS[name].grid:
        ok = [s for s, e in SAMPLERS.items() if not e.grid]
        raise _err(f"{path}.name", f"{short(name)} is not a point-set sampler here; choose "
                   f"one of {', '.join(ok)}")
    allowed = SAMPLERS[name].randomizations
    if rand not in allowed:
        raise _err(f"{path}.randomize", f"{short(rand)} is not available for {name!r}; "
                   f"choose one of {', '.join(allowed)}")
    if rand not in RANDOMIZATIONS:  # pragma: no cover - the catalogue is consistent
        raise _err(f"{path}.randomize", f"unknown randomization {short(rand)}")
    return name, rand


def expectations(raw, slopes: pd.DataFrame, extra=None) -> pd.DataFrame:
    """checks.csv rows: the slope conditions of :func:`mcqcl.analysis.check_expectations`
    on ``slopes``; ``extra(i, entry)`` evaluates conditions of the kind's own (returns a
    frame of rows, or None when the entry is a slope condition)."""
    frames = []
    for i, e in enumerate(raw):
        got = extra(i, e) if extra is not None else None
        if got is None:
            got = analysis.check_expectations(slopes, [e])
            got["expectation"] = i
        frames.append(got)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def expect_list(data: dict) -> list:
    raw = data.get("expect") or []
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        raise _err("expect", "expected a list of mappings (selectors and one condition)")
    return raw


# ---- the run -----------------------------------------------------------------------------
def run(study, out=None, *, device=None, force: bool = False, quiet: bool = False,
        make_plots: bool = True) -> Path:
    """Run a study with a ``kind`` (a path or a parsed mapping); returns the output
    directory (default ``results/<name>/``)."""
    from .config import check_name

    text = None
    if isinstance(study, (str, Path)):
        data, text = read(study)
    elif isinstance(study, dict):
        data = study
    else:
        raise McqclTypeError(f"study: expected a path or a mapping, got "
                             f"{type(study).__name__}")
    kind = kind_of(data)
    if kind is None:
        raise _err("kind", f"missing; one of {', '.join(KINDS)}")
    if "name" not in data:
        raise _err("name", "missing; study name; results go to results/<name>/")
    check_name(data["name"])
    if kind == "bias_variance":
        from .consistency_study import execute, parse
    else:
        from .koksma_hlawka_study import execute, parse
    spec = parse(data)          # validates everything before anything is written
    resolved = json.loads(json.dumps(data, default=str))
    out = Path("results") / data["name"] if out is None else Path(out)
    target = store.choose_target(out, store.study_hash(resolved), force=force)
    from .device import get_device

    dev = get_device(device)
    work = target.work
    work.mkdir(parents=True, exist_ok=True)
    info = {"mcqcl_version": __version__, "kind": kind, "device": dev.describe(),
            "python": sys.version.split()[0], "platform": platform.platform(),
            "seed": spec.get("seed", 0), "start": _now(), "end": None,
            "status": "running", "study": resolved,
            "study_sha256": store.study_hash(resolved)}
    t0 = time.perf_counter()
    try:
        store.atomic_write_text(work / "run.json", json.dumps(info, indent=2, default=str))
        if text is not None:
            store.atomic_write_text(work / "study.yaml", text)
        slopes, checks = execute(spec, dev, work, make_plots=make_plots, quiet=quiet)
        store.atomic_csv(work / "slopes.csv", slopes)
        if spec["expect"]:
            store.atomic_csv(work / CHECKS_FILE, checks)
        info.update(end=_now(), status="complete",
                    seconds=round(time.perf_counter() - t0, 3))
        store.atomic_write_text(work / "run.json", json.dumps(info, indent=2, default=str))
    except BaseException as exc:
        info.update(end=_now(), status="interrupted" if isinstance(exc, KeyboardInterrupt)
                    else "failed", error=short(str(exc) or type(exc).__name__, 2000))
        try:
            store.atomic_write_text(work / "run.json",
                                    json.dumps(info, indent=2, default=str))
        except OSError:  # pragma: no cover
            pass
        target.abandon()
        raise
    target.finish()
    return target.out


__all__ = ["KINDS", "kind_of", "file_kind", "run", "expectations"]
