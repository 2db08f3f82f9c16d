"""Compare the trials.csv of two results trees, every column but the timings, bit for bit.

    python tools/compare_trials.py BEFORE_DIR AFTER_DIR

Each directory holds one results directory per study (as `mcqcl run CONFIG --out
DIR/<name>` writes them). A restructuring must print "identical" for every study; a
deliberate fix names the columns and rows it changed. Columns only one side has are
listed, not compared (a new column is not a change of numbers).
"""
from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

TIMING = {"seconds", "build_seconds"}
KEY = ["sampler", "randomize", "integrand", "d", "estimator", "n", "trial"]


def read(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def compare(before: Path, after: Path) -> bool:
    ok = True
    for b in sorted(before.glob("*/trials.csv")):
        name = b.parent.name
        a = after / name / "trials.csv"
        if not a.exists():
            print(f"{name}: missing in {after}")
            ok = False
            continue
        x, y = read(b), read(a)
        common = [c for c in x.columns if c in y.columns and c not in TIMING]
        extra = sorted(set(x.columns) ^ set(y.columns))
        partial = len(x) != len(y)
        if partial:
            # rows of one side only (a deliberate change of the N a cell uses), then the
            # rows both sides have, compared as below
            key = [c for c in KEY if c in common]
            both = x.merge(y[key], on=key, how="inner")
            only = len(x) - len(both), len(y) - len(both)
            print(f"{name}: {len(x)} rows before, {len(y)} after; {only[0]} only before, "
                  f"{only[1]} only after (n: {sorted(set(x.n) ^ set(y.n), key=int)})")
            ok = False
            x = both.reset_index(drop=True)
            y = y.merge(x[key], on=key, how="inner").reset_index(drop=True)
        diff = [c for c in common if not x[c].equals(y[c])]
        note = f" (columns on one side only: {', '.join(extra)})" if extra else ""
        if diff:
            ok = False
            rows = int((x[diff] != y[diff]).any(axis=1).sum())
            print(f"{name}: DIFFERENT in {', '.join(diff)} ({rows} of {len(x)} rows){note}")
        else:
            print(f"{name}: identical, {len(x)} {'common ' if partial else ''}rows x "
                  f"{len(common)} columns{note}")
    return ok


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(0 if compare(Path(sys.argv[1]), Path(sys.argv[2])) else 1)
