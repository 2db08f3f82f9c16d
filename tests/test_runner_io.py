"""trials.csv is written from the cells' own CSV rows (issue 18: each number formatted
once): its bytes are those ``to_csv`` of the combined cells gives, in plan order, for a
fresh run and for a resumed one (which formats the frames again)."""
from __future__ import annotations

import pandas as pd

import mcqcl
from mcqcl.results import store
from mcqcl.study.config import parse_study

STUDY = {"name": "io", "seed": 3, "trials": 4, "n": {"powers_of_two": [4, 6]},
         "dims": [2], "samplers": ["random", {"name": "sobol", "randomize": "owen"}],
         "integrands": [{"name": "genz_gaussian", "a": 2.0}],
         "estimators": ["mc", {"type": "is", "warp": "power", "exponent": 1.0}]}


def _written(monkeypatch):
    frames = {}
    real = store.write_cell

    def spy(cells_dir, cell_id, frame):
        frames[cell_id] = frame.copy()
        return real(cells_dir, cell_id, frame)

    monkeypatch.setattr(store, "write_cell", spy)
    return frames


def test_trials_csv_is_the_combined_frames_bytes(tmp_path, monkeypatch):
    frames = _written(monkeypatch)
    out = mcqcl.run_study(STUDY, tmp_path / "a", quiet=True, make_plots=False)
    plan = [c.cell_id for c in parse_study(STUDY).cells]
    assert sorted(frames) == sorted(plan) and len(plan) == 4
    want = store.csv_text(pd.concat([frames[c] for c in plan], ignore_index=True))
    assert (out / "trials.csv").read_text() == want
    # resumed: one cell runs again, the others are read back; the file is written from
    # the frames then, and is the same table
    (out / "cells" / f"{plan[1]}.csv").unlink()
    frames.clear()
    mcqcl.run_study(STUDY, out, resume=True, quiet=True, make_plots=False)
    assert list(frames) == [plan[1]]
    again = pd.read_csv(out / "trials.csv")
    first = pd.read_csv(pd.io.common.StringIO(want))
    pd.testing.assert_frame_equal(again.drop(columns="seconds"), first.drop(columns="seconds"))
