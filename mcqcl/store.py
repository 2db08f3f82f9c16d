"""Writing results files: atomically, so a reader (or a resumed run) never sees half a file.

The one place results reach the disk; the runner, the report and the metrics write
through it. Numbers are written with 17 significant digits, so a float read back is the
float written.
"""
from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

FLOAT_FORMAT = "%.17g"


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary sibling and a rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text, encoding="utf-8")   # the reports carry "—", "µ", "†"
    os.replace(tmp, path)


def atomic_csv(path: Path, frame: pd.DataFrame) -> None:
    """A table as CSV, atomically, floats round-tripping exactly."""
    atomic_write_text(path, frame.to_csv(index=False, float_format=FLOAT_FORMAT))
