"""variance_table groups the trials once, with arrays, and computes the resamples'
variances from their counts (issue 18): its table is, bit for bit, the one a cell-by-cell
pandas grouping with np.var gives with the same bootstrap draws, except the interval's
ends, which are the same resamples' quantiles to a few ulps."""
from __future__ import annotations

import numpy as np
import pytest
import pandas as pd

from mcqcl.catalog import estimators


def _reference(trials, seed=0, n_boot=2000, confidence=0.95):
    # the definition: (integrand, d, n) groups in order, their cells in order, each
    # cell's trials in order; the same bootstrap draws in the same sequence
    trials = trials.assign(estimator=trials["estimator"].fillna("mc"))
    rng = np.random.default_rng([seed, 0x5a11])
    alpha = (1.0 - confidence) / 2.0
    rows = []
    draws = {}
    for (integrand, d, n), grp in trials.groupby(["integrand", "d", "n"], sort=True):
        cells = {k: g.sort_values("trial") for k, g in
                 grp.groupby(["sampler", "randomize", "estimator"], sort=True)}
        for key, g in cells.items():
            base_key = estimators.PLAIN_MC if estimators.PLAIN_MC in cells else (
                key[0], key[1], "mc")
            base = cells.get(base_key)
            est = g["estimate"].to_numpy(float)
            T = len(est)
            var = float(np.var(est, ddof=1)) if T >= 2 else float("nan")
            err = g["error"].to_numpy(float)
            rmse = float(np.sqrt(np.mean(err * err)))
            sec = float(g["seconds"].mean())
            eff = 1.0 / (var * sec) if var > 0 and sec > 0 else (
                float("inf") if var == 0 else float("nan"))
            ratio = lo = hi = eff_ratio = float("nan")
            if base is not None and T >= 2 and len(base) >= 2:
                b = base["estimate"].to_numpy(float)
                vb = float(np.var(b, ddof=1))
                ratio = var / vb
                bsec = float(base["seconds"].mean())
                if var > 0 and sec > 0 and bsec > 0:
                    eff_ratio = (vb * bsec) / (var * sec)
                # one resample set per (role, T) for the whole table, drawn in order
                # at its first use: paired cells share theirs with their baseline
                if np.array_equal(g["trial"].to_numpy(), base["trial"].to_numpy()):
                    sets = (("paired", T), ("paired", T))
                else:
                    sets = (("cell", T), ("base", len(b)))
                for role, size in sets:
                    if (role, size) not in draws:
                        draws[role, size] = rng.integers(0, size, size=(n_boot, size))
                va = np.var(est[draws[sets[0]]], axis=1, ddof=1)
                vbb = np.var(b[draws[sets[1]]], axis=1, ddof=1)
                with np.errstate(divide="ignore", invalid="ignore"):
                    r = va / vbb
                lo, hi = (float(x) for x in np.quantile(r[np.isfinite(r)],
                                                        [alpha, 1 - alpha]))
            rows.append([key[0], key[1], integrand, d, n, key[2], T, var, rmse, sec, eff,
                         "/".join(base_key) if base is not None else "", ratio, lo, hi,
                         eff_ratio])
    return pd.DataFrame(rows, columns=estimators.VARIANCE_COLUMNS)


def _trials():
    rng = np.random.default_rng(5)
    rows = []
    cells = [("random", "none", "mc", 16), ("random", "none", "is", 16),
             ("sobol", "owen", "mc", 8), ("sobol", "owen", "antithetic", 8),
             ("halton", "none", "mc", 1), ("jittered", "none", "mc", 12)]
    for integrand in ("g", "a b"):
        for d in (2, 5):
            for n in (16, 64, 256):
                for sampler, randomize, est, trials in cells:
                    order = rng.permutation(trials)          # rows not in trial order
                    for t in order:
                        e = rng.standard_normal() / n ** 0.5
                        rows.append(dict(sampler=sampler, randomize=randomize,
                                         integrand=integrand, d=d, n=n, trial=int(t),
                                         estimate=1.0 + e, error=e, estimator=est,
                                         seconds=(np.nan if t == 3 else 1e-6 * n
                                                  * (1 + rng.random()))))
    df = pd.DataFrame(rows).sample(frac=1.0, random_state=3).reset_index(drop=True)
    legacy = df.index[df["estimator"] == "mc"][:7]
    df.loc[legacy, "estimator"] = None                       # rows of old files: mc
    return df


def test_variance_table_is_the_cell_by_cell_table():
    trials = _trials()
    got = estimators.variance_table(trials, seed=11, n_boot=300).reset_index(drop=True)
    want = _reference(trials, seed=11, n_boot=300)
    assert len(got) == len(want) > 0
    ends = ["ratio_ci_low", "ratio_ci_high"]
    pd.testing.assert_frame_equal(got.drop(columns=ends), want.drop(columns=ends),
                                  check_exact=True)
    assert want[ends].notna().sum().sum() > 20
    pd.testing.assert_frame_equal(got[ends], want[ends], check_exact=False, rtol=1e-13,
                                  atol=0)


@pytest.mark.parametrize("T", [2, 3, 5, 16, 256])
def test_resample_variances_are_np_var(T):
    rng = np.random.default_rng(T)
    idx = rng.integers(0, T, size=(500, T))
    cases = [1.0 + 1e-7 * rng.standard_normal(T),             # a large mean, a small spread
             rng.standard_normal(T) * 1e3,
             np.round(rng.random(T) * 3) / 16,                   # ties: many exact zeros
             np.full(T, 0.1)]                                    # no spread at all
    shared = estimators.shared_resample_variances(cases, idx)
    for x, together in zip(cases, shared):
        want = np.var(x[idx], axis=1, ddof=1)
        for got in (estimators.shared_resample_variances([x], idx)[0], together):
            zero = want == 0
            assert np.array_equal(got == 0, zero)                # zeros exactly
            np.testing.assert_allclose(got[~zero], want[~zero], rtol=1e-12, atol=0)
    bad = np.where(np.arange(T) == 1, np.inf, 1.0)               # overflow, NaN as np.var
    with np.errstate(invalid="ignore"):
        want = np.var(bad[idx], axis=1, ddof=1)
        np.testing.assert_array_equal(estimators.shared_resample_variances([bad], idx)[0],
                                      want)
