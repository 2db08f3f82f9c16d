"""Crossover direction, accuracy-vs-time at the smallest N, relative targets and the
below-theory status, on synthetic frames whose answer is known and on the quickstart's
numbers (issue 16)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from mcqcl import analysis
from mcqcl.study.config import parse_study
from mcqcl.errors import StudyError

KEYS = ["sampler", "randomize", "integrand", "d", "estimator"]


def _summary(curves: dict, exact: float = 1.0, seconds=lambda n: 1e-8 * n) -> pd.DataFrame:
    rows = []
    for (smp, rnd), pts in curves.items():
        for n, rmse in pts:
            rows.append(dict(sampler=smp, randomize=rnd, integrand="f", d=8, estimator="mc",
                             n=n, rmse=rmse, exact=exact, seconds_per_trial=seconds(n)))
    return pd.DataFrame(rows)


def _slopes(summary: pd.DataFrame, slope=None) -> pd.DataFrame:
    rows = []
    for key, g in summary.groupby(KEYS):
        x, y = np.log(g["n"].to_numpy(float)), np.log(g["rmse"].to_numpy(float))
        ok = np.isfinite(y)
        b, a = np.polyfit(x[ok], y[ok], 1) if ok.sum() >= 2 else (np.nan, np.nan)
        rows.append(dict(zip(KEYS, key), slope=b if slope is None else slope, intercept=a))
    return pd.DataFrame(rows)


# The quickstart's genz_product_peak d = 8 RMSEs (main at f53f93a): halton is ahead at
# N = 16, behind at 32, ahead from 64 on (1.22e6 vs 4.65e6 at 65536).
NS = [16, 32, 64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384, 32768, 65536]
HALTON = [2.049357e+08, 2.359505e+08, 1.345500e+08, 9.916633e+07, 5.443038e+07,
          3.928567e+07, 2.220032e+07, 1.384619e+07, 8.175212e+06, 5.857493e+06,
          3.394878e+06, 1.435763e+06, 1.221839e+06]
RANDOM = [2.592377e+08, 1.842170e+08, 1.405164e+08, 9.960691e+07, 7.421978e+07,
          5.454233e+07, 4.078716e+07, 2.834769e+07, 1.953378e+07, 1.373836e+07,
          9.666343e+06, 6.380952e+06, 4.653623e+06]


def test_crossover_quickstart_product_peak_d8_names_halton_ahead():
    summ = _summary({("random", "none"): list(zip(NS, RANDOM)),
                     ("halton", "permute_digits"): list(zip(NS, HALTON))})
    cross = analysis.crossover(summ, _slopes(summ), cell_keys=KEYS)
    r = cross.iloc[0]
    # The last crossing lies between 32 (random ahead) and 64 (halton ahead).
    assert 32 < r["n_crossover"] < 64
    assert r["baseline_wins_above"] is False or r["baseline_wins_above"] == False  # noqa: E712
    assert r["note"].startswith("halton more accurate above the crossover")
    # It agrees with the RMSEs: above the crossing halton is lower at every N.
    assert all(h < m for n, h, m in zip(NS, HALTON, RANDOM) if n > r["n_crossover"])


@pytest.mark.parametrize("flat_first", [True, False])
def test_crossover_single_crossing_either_side(flat_first):
    # random: N^-1/2; other: flat 1e-2 -> equal at N = 1e4. Random wins above.
    ns = [4 ** k for k in range(2, 10)]
    other = [(n, 1e-2) for n in ns] if flat_first else [(n, 1e-2 * (n / 1e4) ** -1.0) for n in ns]
    summ = _summary({("random", "none"): [(n, n ** -0.5) for n in ns],
                     ("trapezoid", "none"): other})
    r = analysis.crossover(summ, _slopes(summ), cell_keys=KEYS).iloc[0]
    assert r["n_crossover"] == pytest.approx(1e4, rel=0.05)
    assert bool(r["baseline_wins_above"]) is flat_first
    winner = "random" if flat_first else "trapezoid"
    assert r["note"] == f"{winner} more accurate above the crossover"


def test_accuracy_target_met_at_smallest_n_reads_that_n():
    # lattice/shift on a trigonometric polynomial: exact up to rounding (8.3e-17 at
    # N = 16, no usable slope); shift_baker: 1e-2 at N = 16, then N^-2.
    ns = [16, 64, 256, 1024]
    summ = _summary({("lattice", "shift"): [(n, 8.3e-17) for n in ns],
                     ("lattice", "shift_baker"): [(n, 1e-2 * (n / 16) ** -2) for n in ns]},
                    seconds=lambda n: 1e-6 + 1e-9 * n)
    slopes = _slopes(summ)
    slopes.loc[slopes.randomize == "shift", "slope"] = np.nan   # rounding floor: no slope
    acc = analysis.accuracy_vs_time(summ, slopes, targets=[1e-2, 1e-4], cell_keys=KEYS)
    shift = acc[acc.randomize == "shift"].set_index("target_rmse")
    for t in (1e-2, 1e-4):
        assert shift.loc[t, "n_needed"] == 16 and shift.loc[t, "upper_bound"]
        assert shift.loc[t, "seconds_needed"] == pytest.approx(1e-6 + 16e-9)
        assert not shift.loc[t, "extrapolated"]
    baker = acc[acc.randomize == "shift_baker"].set_index("target_rmse")
    assert baker.loc[1e-2, "n_needed"] == 16 and not baker.loc[1e-2, "upper_bound"]
    assert baker.loc[1e-4, "n_needed"] == pytest.approx(160.0)   # 16 * 10
    # The fastest for 1e-4 is the exact lattice (16 points), not shift_baker (160).
    best = acc[acc.target_rmse == 1e-4].sort_values("seconds_needed").iloc[0]
    assert best["randomize"] == "shift"


def test_accuracy_relative_targets():
    # I = 4e8 (product peak at d = 8): RMSE = 4e8 N^-1/2. A relative 1e-2 is RMSE 4e6,
    # reached at N = 1e4.
    ns = [16 * 4 ** k for k in range(6)]
    summ = _summary({("random", "none"): [(n, 4e8 * n ** -0.5) for n in ns]}, exact=4e8)
    acc = analysis.accuracy_vs_time(summ, _slopes(summ), targets=[1e-2],
                                    relative_targets=[1e-2, 1e-3], cell_keys=KEYS)
    assert list(acc["target_kind"]) == ["absolute", "relative", "relative"]
    rel = acc[acc.target_kind == "relative"].set_index("target")
    assert rel.loc[1e-2, "target_rmse"] == pytest.approx(4e6)
    assert rel.loc[1e-2, "n_needed"] == pytest.approx(1e4, rel=1e-9)
    assert rel.loc[1e-3, "n_needed"] == pytest.approx(1e6, rel=1e-9)
    assert rel.loc[1e-3, "extrapolated"]           # beyond the largest N, 16384
    absolute = acc[acc.target_kind == "absolute"].iloc[0]
    assert absolute["n_needed"] == pytest.approx((4e8 / 1e-2) ** 2, rel=1e-9)
    # Exact value 0: a relative target cannot be met; said, not guessed.
    zero = analysis.accuracy_vs_time(_summary({("random", "none"): [(16, 1.0), (64, 0.5)]},
                                              exact=0.0), _slopes(_summary(
        {("random", "none"): [(16, 1.0), (64, 0.5)]})), targets=[],
        relative_targets=[1e-2], cell_keys=KEYS)
    assert math.isnan(zero["n_needed"].iloc[0]) and "exact" in zero["note"].iloc[0]


def _study(targets):
    return {"name": "t", "n": [16, 64], "dims": [2], "samplers": ["random"],
            "integrands": [{"name": "genz_gaussian"}], "targets": targets}


def test_targets_key_forms():
    s = parse_study(_study([1e-2, 1e-3]))
    assert s.targets == [1e-2, 1e-3] and s.relative_targets == []
    assert s.resolved()["targets"] == [1e-2, 1e-3]
    s = parse_study(_study({"relative": [1e-3], "absolute": [1e-2]}))
    assert s.targets == [1e-2] and s.relative_targets == [1e-3]
    assert s.resolved()["targets"] == {"absolute": [1e-2], "relative": [1e-3]}
    for bad, where in [({"relativ": [1e-3]}, "targets.relativ"), ({}, "targets"),
                       ({"relative": [-1]}, "targets.relative"), ([math.inf], "targets")]:
        with pytest.raises(StudyError, match=f"^{where.replace('.', '[.]')}:"):
            parse_study(_study(bad))


def _slope_rows(rows):
    return pd.DataFrame([dict(sampler="sobol", randomize="owen", integrand="f", d=10,
                              estimator="mc", slope=s, ci_low=lo, ci_high=hi, status=st,
                              note="", theory_slope=th, window_slope=np.nan)
                         for s, lo, hi, st, th in rows])


def test_below_theory_status_and_gap():
    sl = _slope_rows([
        (-0.69, -0.74, -0.64, "ok", -1.5),            # sobol/owen d = 10: far below
        (-0.96, -1.00, -0.92, "heavy_tail", -2.0),    # lattice/shift_baker
        (-1.45, -1.48, -1.42, "ok", -1.5),            # a log factor: gap 0.05 < tol
        (-1.40, -1.60, -1.20, "ok", -1.5),            # interval holds the rate
        (-0.70, -0.80, -0.60, "pre_asymptotic", -1.5),  # the data show the shape
        (-2.10, -2.20, -2.00, "ok", -1.5),            # faster than theory: fine
        (np.nan, np.nan, np.nan, "plateau", -1.5),
    ])
    out = analysis.flag_below_theory(sl)
    assert list(out["status"]) == ["below_theory", "below_theory", "ok", "ok",
                                   "pre_asymptotic", "ok", "plateau"]
    assert out["theory_gap"].iloc[0] == pytest.approx(0.81)
    assert out["theory_gap"].iloc[1] == pytest.approx(1.04)
    assert "gap +0.81" in out["note"].iloc[0] and "gap +0.81" not in out["note"].iloc[2]
    assert "below theory" in out["note"].iloc[4]        # the gap said, status kept
    assert math.isnan(out["theory_gap"].iloc[6])
    assert "below_theory" in analysis.FIT_STATUSES
    # A tensor rule is compared with its window's model slope, not the asymptote.
    rule = _slope_rows([(-0.3, -0.35, -0.25, "ok", -0.4)]).assign(window_slope=-0.31)
    assert analysis.flag_below_theory(rule)["status"].iloc[0] == "ok"
