"""The results directory: where a run may write, atomic durable files, checksummed cells.

The one place results reach the disk; the runner, the report and the metrics write
through it.

A results directory is never overwritten by accident. :func:`choose_target` decides,
before anything is written, how a run uses ``--out``:

- ``fresh``: it does not exist or is empty; the run writes into it.
- ``resume`` (``--resume``): it holds a run of the same study (the hash of the resolved
  study, :func:`study_hash`, recorded in run.json); valid cells are kept, the rest run.
- ``replace`` (``--force``): it holds an mcqcl run (of any study); the new run is written
  into a hidden temporary sibling and swapped in only once it is complete, so a failed
  or interrupted run leaves the previous results as they were.

Anything else is refused with a message that says what to do. Every file is written to a
temporary name, fsync'ed, renamed over the old one and the directory fsync'ed. Each cell
(``cells/<cell_id>.csv``) has a sidecar ``cells/<cell_id>.json`` with its row count and
SHA-256; :func:`read_cell` trusts a cell only when both match and every column parses as
its type (names as text: an integrand called ``NA`` or ``007`` stays that), otherwise the
cell runs again.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import McqclError, short

RUN_FILE = "run.json"
CELLS = "cells"
TEXT_COLUMNS = ("sampler", "randomize", "integrand", "estimator", "exact_kind")
INT_COLUMNS = ("d", "n", "trial", "n_requested")
FLOAT_COLUMNS = ("estimate", "exact", "error", "seconds", "exact_se", "acceptance_rate")
STATUSES = ("running", "complete", "failed", "interrupted")
FLOAT_FORMAT = "%.17g"
"""Numbers are written with 17 significant digits: a float read back is the float written."""


class OutputError(McqclError):
    """An output directory a run may not use as asked (exit code 2)."""


# ---- durable files ---------------------------------------------------------------------
def fsync_dir(path: Path) -> None:
    """Make a rename or a new entry in directory ``path`` durable."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return  # (a platform without directory handles)
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> str:
    """Write ``data`` to ``path`` atomically and durably; returns its SHA-256 (hex)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return hashlib.sha256(data).hexdigest()


def atomic_write_text(path: Path, text: str) -> str:
    return atomic_write_bytes(path, text.encode("utf-8"))


def csv_text(frame: pd.DataFrame) -> str:
    return frame.to_csv(index=False, float_format=FLOAT_FORMAT)


def atomic_csv(path: Path, frame: pd.DataFrame) -> str:
    return atomic_write_text(path, csv_text(frame))


# ---- the study a directory holds -------------------------------------------------------
def study_hash(resolved: dict) -> str:
    """SHA-256 of a resolved study (:meth:`mcqcl.study.config.Study.resolved`) as run.json
    records it: the same for the study and for its copy read back from run.json."""
    canonical = json.loads(json.dumps(resolved, default=str))
    blob = json.dumps(canonical, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def read_run(out: Path) -> dict | None:
    """run.json of ``out`` as a dict; None when there is none; OutputError when it is not
    a readable JSON object."""
    path = Path(out) / RUN_FILE
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise OutputError(f"{path}: cannot read it ({exc.strerror})") from None
    try:
        run = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise OutputError(f"{path}: not valid JSON ({short(str(exc), 120)}); the results "
                          "directory is damaged") from None
    if not isinstance(run, dict):
        raise OutputError(f"{path}: expected a JSON object; the results directory is "
                          "damaged")
    return run


def run_study_hash(run: dict) -> str | None:
    """The study hash a run.json records (computed from its ``study`` for a run.json
    written before the hash was recorded)."""
    h = run.get("study_sha256")
    if isinstance(h, str):
        return h
    study = run.get("study")
    return study_hash(study) if isinstance(study, dict) else None


# ---- where a run writes ------------------------------------------------------------------
@dataclass(frozen=True)
class Target:
    """Where a run writes (``work``) and what it becomes (``out``)."""

    out: Path
    work: Path
    mode: str  # fresh, resume or replace

    def finish(self) -> None:
        """A complete run: swap a replacement in (the old results go only now)."""
        if self.mode != "replace":
            return
        old = self.out.with_name(f".{self.out.name}.mcqcl-old-{os.getpid()}")
        os.replace(self.out, old)
        try:
            os.replace(self.work, self.out)
        except BaseException:
            os.replace(old, self.out)  # put the previous results back
            raise
        fsync_dir(self.out.parent)
        shutil.rmtree(old, ignore_errors=True)

    def abandon(self) -> None:
        """A failed replacement: drop the new run; ``out`` is as it was."""
        if self.mode == "replace":
            shutil.rmtree(self.work, ignore_errors=True)
            print(f"mcqcl: the previous results in {self.out} are left as they were; "
                  "the new run's cells are discarded", file=sys.stderr)


def check_out_path(out, what: str = "--out") -> Path:
    """``out`` as a Path, refused when empty, the working directory or one of its parents,
    a file, or not writable (OutputError, exit code 2). Writes nothing."""
    if out is None or (isinstance(out, str) and not out.strip()):
        raise OutputError(f"{what}: empty; give a results directory such as results/NAME")
    if isinstance(out, str) and "\0" in out:
        raise OutputError(f"{what}: contains a NUL byte")
    out = Path(out)
    try:
        here, full = Path.cwd().resolve(), out.resolve()
    except (OSError, RuntimeError) as exc:
        raise OutputError(f"{what} {short(str(out))}: cannot resolve it ({exc})") from None
    if full == here or full in here.parents:
        raise OutputError(f"{what} {short(str(out))}: is the working directory"
                          + ("" if full == here else " or one of its parents")
                          + "; give a results directory of its own such as results/NAME")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{what} {short(str(out))}: is a file, not a directory")
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"{what} {short(str(out))}: {probe} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {short(str(out))}: {probe} is not writable")
    return out


def choose_target(out, digest: str, *, resume: bool = False, force: bool = False,
                  what: str = "--out") -> Target:
    """How a run of the study with hash ``digest`` may use ``out`` (see the module
    docstring); OutputError when it may not. Writes nothing."""
    if resume and force:
        raise OutputError("--resume keeps a directory's cells and --force replaces them; "
                          "give one of them")
    out = check_out_path(out, what)
    if not out.exists() or not any(out.iterdir()):
        return Target(out, out, "fresh")
    try:
        run = read_run(out)
    except OutputError:
        if force:
            return _replacement(out, what)
        raise
    label = short(str(out))
    if run is None or "mcqcl_version" not in run:
        raise OutputError(f"{what} {label}: exists and is not an mcqcl results directory "
                          "(no mcqcl run.json); choose another --out, or empty it yourself")
    theirs = run_study_hash(run)
    same = theirs == digest
    name = (run.get("study") or {}).get("name") if isinstance(run.get("study"), dict) else None
    status = run.get("status")
    if force:
        return _replacement(out, what)
    if resume:
        if not same:
            raise OutputError(
                f"{what} {label}: holds the results of another study ({short(name)}, "
                f"study hash {str(theirs)[:12]}, this one {digest[:12]}); --resume only "
                "continues the same study: choose another --out, or --force to replace "
                "them")
        return Target(out, out, "resume")
    if same:
        raise OutputError(f"{what} {label}: already holds a run of this study (status "
                          f"{short(status)}); use --resume to keep its cells, or --force to "
                          "run it again from scratch")
    raise OutputError(f"{what} {label}: holds the results of another study "
                      f"({short(name)}); choose another --out, or --force to replace them")


def _replacement(out: Path, what: str) -> Target:
    work = out.with_name(f".{out.name}.mcqcl-new-{os.getpid()}")
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {short(str(out))}: --force writes the new run beside "
                          f"it first, and {out.parent} is not writable")
    if work.exists():
        shutil.rmtree(work)
    return Target(out, work, "replace")


# ---- cells -----------------------------------------------------------------------------
def write_cell(cells_dir: Path, cell_id: str, frame: pd.DataFrame) -> str:
    """``cells/<cell_id>.csv`` and its sidecar (rows, SHA-256), each atomically. Returns
    the CSV's text (the runner's trials.csv reuses its rows instead of formatting them
    again)."""
    text = csv_text(frame)
    digest = atomic_write_text(cells_dir / f"{cell_id}.csv", text)
    meta = {"rows": len(frame), "sha256": digest, "columns": list(frame.columns)}
    atomic_write_text(cells_dir / f"{cell_id}.json", json.dumps(meta))
    return text


def remove_cell(cells_dir: Path, cell_id: str) -> None:
    for ext in (".csv", ".json"):
        (cells_dir / f"{cell_id}{ext}").unlink(missing_ok=True)


def parse_cell(data: bytes, columns: list[str]) -> pd.DataFrame:
    """A cell's CSV with explicit types (:mod:`mcqcl.results.schema`) and no guessing:
    names stay text, integers must be integers, floats are parsed by Python's correctly
    rounded ``float`` (so %.17g round-trips bit for bit) and only an empty float field
    is NaN."""
    from .schema import BY_NAME

    def kind(c: str) -> str:
        if c in BY_NAME:
            return BY_NAME[c].dtype
        return "int64" if c in INT_COLUMNS else "float64" if c in FLOAT_COLUMNS else "str"

    kinds = {c: kind(c) for c in columns}
    frame = pd.read_csv(io.BytesIO(data), keep_default_na=False,
                        dtype={c: "int64" if k == "int64" else str for c, k in kinds.items()})
    for c in frame.columns:
        if kinds.get(c) == "float64":
            frame[c] = np.array([float(v) if v != "" else np.nan for v in frame[c]],
                                dtype=np.float64)
    return frame


def read_cell(cells_dir: Path, cell_id: str, expected_rows: int, columns: list[str],
              keys: dict | None = None) -> pd.DataFrame | None:
    """A cell written by :func:`write_cell`, or None (with the reason on stderr) when it
    is missing, damaged or not what the plan expects: such a cell runs again."""
    path = cells_dir / f"{cell_id}.csv"
    if not path.exists():
        return None
    frame, reason = _check_cell(cells_dir, cell_id, expected_rows, columns, keys)
    if frame is not None:
        return frame
    print(f"mcqcl: {path}: {reason}; running the cell again", file=sys.stderr)
    remove_cell(cells_dir, cell_id)
    return None


def _check_cell(cells_dir, cell_id, expected_rows, columns, keys):
    """(the parsed cell, None) or (None, what is wrong with it)."""
    path = cells_dir / f"{cell_id}.csv"
    try:
        data = path.read_bytes()
        meta = json.loads((cells_dir / f"{cell_id}.json").read_text())
    except FileNotFoundError:
        return None, "no checksum sidecar (written by an older mcqcl, or cut off)"
    except (OSError, ValueError) as exc:
        return None, f"unreadable ({short(str(exc), 100)})"
    if not isinstance(meta, dict):
        return None, "damaged checksum sidecar"
    if hashlib.sha256(data).hexdigest() != meta.get("sha256"):
        return None, "checksum mismatch (truncated or changed since it was written)"
    if meta.get("rows") != expected_rows:
        return None, f"{meta.get('rows')} rows recorded, the plan expects {expected_rows}"
    try:
        frame = parse_cell(data, columns)
    except (ValueError, TypeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        return None, f"does not parse ({short(str(exc), 100)})"
    if list(frame.columns) != list(columns):
        return None, "unexpected columns"
    if len(frame) != expected_rows:
        return None, f"{len(frame)} rows, the plan expects {expected_rows}"
    for k, v in (keys or {}).items():
        if not (frame[k] == v).all():
            return None, f"column {k} is not {v!r} throughout"
    return frame, None
