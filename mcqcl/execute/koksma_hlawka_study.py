"""``kind: koksma_hlawka`` study files (run by :mod:`mcqcl.execute.lecture`): per cell (sampler,
randomize, Genz product family, d) and N, the error of the equal-weight rule on the
sampler's points beside the Koksma–Hlawka bound V_HK(f) D*(P) (:mod:`mcqcl.koksma_hlawka`);
writes ``koksma_hlawka.csv``, the slopes of the error, D* and the bound, and a plot per
cell.

D* is exact while the critical grid has at most ``max_cells`` cells, else the grid upper
bound of :func:`mcqcl.koksma_hlawka.star_discrepancy_upper` (``star_kind``
``upper_bound``): either way V_HK D* bounds the error, and ``holds`` says whether it did.
Two conditions of its own in ``expect``: ``bound_holds: true`` (the bound held at every N
and trial of the matched cells) and ``ratio_above: x`` (the bound over the RMSE exceeds x
at every N: loose by that factor at least).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .. import koksma_hlawka as kh
from ..catalog import genz
from ..errors import McqclError, short
from ..results.store import atomic_csv
from ..study.kinds import (
    check_keys,
    expect_list,
    expectations,
    fit_window,
    n_values,
    pos_int,
    sampler_entry,
    seed_value,
)
from ..study.kinds import field_error as _err

TOP_KEYS = ("name", "kind", "description", "seed", "trials", "n", "dims", "samplers",
            "integrands", "max_cells", "bound_cells", "fit", "expect")
QUANTITIES = ("error", "star", "bound")
OWN_CONDITIONS = ("bound_holds", "ratio_above")
SLOPE_CONDITIONS = ("slope", "slope_below", "slope_above", "status")
SELECTORS = ("sampler", "randomize", "integrand", "d", "quantity")
MAX_N = 1 << 16
MAX_CELLS = 1 << 26


def parse(data: dict) -> dict:
    """Validate a koksma_hlawka study mapping; StudyError naming the key."""
    from ..catalog.registry import SAMPLERS

    check_keys(data, TOP_KEYS)
    seed = seed_value(data)
    trials = pos_int(data.get("trials", 8), "trials", 1, 1024)
    if "n" not in data:
        raise _err("n", "missing; a list of sizes or {powers_of_two: [lo, hi]}")
    ns = n_values(data["n"], "n", MAX_N)
    dims = data.get("dims", [2])
    if not isinstance(dims, list) or not dims:
        raise _err("dims", f"expected a list of dimensions, got {short(dims)}")
    dims = [pos_int(d, f"dims[{i}]", 1, 8) for i, d in enumerate(dims)]
    max_cells = pos_int(data.get("max_cells", 1 << 24), "max_cells", 1 << 10, MAX_CELLS)
    bound_cells = pos_int(data.get("bound_cells", 1 << 21), "bound_cells", 1 << 6,
                          MAX_CELLS)
    fit = fit_window(data)
    raw = data.get("samplers")
    if not isinstance(raw, list) or not raw:
        raise _err("samplers", "expected a non-empty list of names or {name, randomize}")
    samplers = [sampler_entry(s, f"samplers[{i}]") for i, s in enumerate(raw)]
    raw = data.get("integrands")
    if not isinstance(raw, list) or not raw:
        raise _err("integrands", "expected a non-empty list of {name, a, u, dims, n}")
    integrands = []
    for i, g in enumerate(raw):
        path = f"integrands[{i}]"
        if isinstance(g, str):
            g = {"name": g}
        if not isinstance(g, dict):
            raise _err(path, f"expected a mapping {{name, a, u, dims}}, got {short(g)}")
        check_keys(g, ("name", "a", "u", "dims", "n"), path)
        if g.get("name") not in kh.PRODUCT_FAMILIES:
            raise _err(f"{path}.name", f"{short(g.get('name'))} has no closed-form "
                       f"Hardy–Krause variation here; choose one of "
                       f"{', '.join(kh.PRODUCT_FAMILIES)}")
        gd = g.get("dims", dims)
        if not isinstance(gd, list) or not gd:
            raise _err(f"{path}.dims", f"expected a list of dimensions, got {short(gd)}")
        gd = [pos_int(d, f"{path}.dims[{j}]", 1, 8) for j, d in enumerate(gd)]
        for d in gd:
            try:
                kh.hardy_krause_variation(g["name"], d, g.get("a"), g.get("u"))
            except McqclError as exc:
                raise _err(path, str(exc)) from None
        gn = n_values(g["n"], f"{path}.n", MAX_N) if "n" in g else ns
        integrands.append((g["name"], g.get("a"), g.get("u"), gd, gn))
    for (s, r) in samplers:
        for name, _, _, gd, _ in integrands:
            for d in gd:
                if SAMPLERS[s].max_d is not None and d > SAMPLERS[s].max_d:
                    raise _err("dims", f"{s} supports d <= {SAMPLERS[s].max_d}, got {d}")
    expect = expect_list(data)
    for i, e in enumerate(expect):
        conds = [k for k in OWN_CONDITIONS + SLOPE_CONDITIONS if k in e]
        for k in e:
            if k not in SELECTORS + OWN_CONDITIONS + SLOPE_CONDITIONS + ("use",):
                raise _err(f"expect[{i}].{k}", f"unknown key; selectors "
                           f"{', '.join(SELECTORS)} and one condition of "
                           f"{', '.join(OWN_CONDITIONS + SLOPE_CONDITIONS)}")
        if len(conds) != 1:
            raise _err(f"expect[{i}]", f"give exactly one of "
                       f"{', '.join(OWN_CONDITIONS + SLOPE_CONDITIONS)}")
        if "bound_holds" in e and not isinstance(e["bound_holds"], bool):
            raise _err(f"expect[{i}].bound_holds", f"expected true or false, got "
                       f"{short(e['bound_holds'])}")
        if "ratio_above" in e and (isinstance(e["ratio_above"], bool) or not isinstance(
                e["ratio_above"], (int, float)) or not e["ratio_above"] > 0):
            raise _err(f"expect[{i}].ratio_above", f"expected a number > 0, got "
                       f"{short(e['ratio_above'])}")
        if "quantity" in e and e["quantity"] not in QUANTITIES:
            raise _err(f"expect[{i}].quantity", f"{short(e['quantity'])}; choose one of "
                       f"{', '.join(QUANTITIES)}")
        if conds[0] in SLOPE_CONDITIONS and "quantity" not in e:
            raise _err(f"expect[{i}].quantity", f"a slope condition needs the quantity "
                       f"whose slope it tests: one of {', '.join(QUANTITIES)}")
    cells = [(s, r, name, a, u, d, gn) for s, r in samplers
             for name, a, u, gd, gn in integrands for d in gd]
    return {"seed": int(seed), "trials": trials, "ns": ns, "max_cells": max_cells,
            "bound_cells": bound_cells,
            "fit": fit, "cells": cells, "expect": expect}


def _deterministic(sampler: str, randomize: str) -> bool:
    from ..catalog.registry import SAMPLERS

    return randomize == "none" and not SAMPLERS[sampler].always_random


def cell_table(dev, sampler, randomize, name, a, u, d, ns, trials, seed,
               max_cells, cache: dict | None = None, bound_cells: int = 1 << 21) -> tuple[pd.DataFrame, dict]:
    """The rows of koksma_hlawka.csv of one cell: per N the error of every trial's
    equal-weight rule (trial t: ``mcqcl.points(sampler, N, d, randomize, seed, t)``), D*
    of every trial's points (exact, or the grid upper bound) and the bound; and N -> the
    trials' errors. ``cache``: (sampler, randomize, d, N, trial) -> (D*, kind), shared
    by the cells whose points are the same."""
    from ..api import points

    pa, pu = genz.broadcast_params(name, d, a, u)
    exact = genz.exact(name, pa, pu)
    var = kh.hardy_krause_variation(name, d, a, u)
    trials = 1 if _deterministic(sampler, randomize) else trials
    rows, per_n = [], {}
    for n in ns:
        errors, stars, kinds = [], [], []
        for t in range(trials):
            x = points(sampler, int(n), int(d), randomize=randomize, seed=seed, trial=t,
                       device=dev)
            errors.append(float(np.mean(genz.evaluate(name, x, pa, pu)) - exact))
            key = (sampler, randomize, int(d), int(n), t)
            if cache is None or key not in cache:
                got = kh.star_discrepancy_bound(x, max_cells=max_cells,
                                                bound_cells=bound_cells)
                if cache is None:
                    value, kind = got
                else:
                    cache[key] = got
            if cache is not None:
                value, kind = cache[key]
            stars.append(value)
            kinds.append(kind)
        errors, stars = np.asarray(errors), np.asarray(stars)
        per_n[int(n)] = errors
        ok = np.abs(errors) <= var * stars * (1 + 1e-12) + 1e-15
        rmse = float(np.sqrt(np.mean(errors ** 2)))
        rows.append({"sampler": sampler, "randomize": randomize, "integrand": name,
                     "d": int(d), "n": int(n), "trials": trials, "exact": exact,
                     "variation": var, "star": float(np.mean(stars)),
                     "star_max": float(np.max(stars)),
                     "star_kind": "exact" if all(k == "exact" for k in kinds)
                     else "upper_bound",
                     "bound": var * float(np.mean(stars)),
                     "abs_error": abs(float(errors[0])), "rmse": rmse,
                     "max_abs_error": float(np.max(np.abs(errors))),
                     "holds": bool(ok.all()), "holds_trials": int(ok.sum()),
                     "ratio": var * float(np.mean(stars)) / rmse if rmse > 0 else np.inf})
    return pd.DataFrame(rows), per_n


def _fit(ns, y) -> tuple[float, float, float, int]:
    """OLS slope of log y on log N and its 95% t interval."""
    from scipy import stats

    ok = np.isfinite(y) & (y > 0)
    x, y = np.log(np.asarray(ns, float)[ok]), np.log(np.asarray(y)[ok])
    if len(x) < 3:
        return float("nan"), float("nan"), float("nan"), int(len(x))
    r = stats.linregress(x, y)
    h = stats.t.ppf(0.975, len(x) - 2) * r.stderr
    return float(r.slope), float(r.slope - h), float(r.slope + h), int(len(x))


def slopes_of(table: pd.DataFrame, fit: dict) -> pd.DataFrame:
    """Per cell and quantity (error: the RMSE over trials, or |error| of a deterministic
    point set; star; bound) the slope over the fit window with its t interval."""
    rows = []
    keys = ["sampler", "randomize", "integrand", "d"]
    for key, grp in table.groupby(keys, sort=False):
        g = grp[(grp.n >= fit.get("n_min", 0)) & (grp.n <= fit.get("n_max", np.inf))]
        for q, col in (("error", "rmse"), ("star", "star"), ("bound", "bound")):
            s, lo, hi, k = _fit(g.n, g[col].to_numpy())
            rows.append(dict(zip(keys, key), quantity=q, slope=s, ci_low=lo, ci_high=hi,
                             n_lo=int(g.n.min()) if len(g) else np.nan,
                             n_hi=int(g.n.max()) if len(g) else np.nan, n_points=k,
                             method="ols_t", status="ok" if np.isfinite(s) else
                             "insufficient", note="",
                             star_kind="exact" if (g.star_kind == "exact").all()
                             else "upper_bound"))
    return pd.DataFrame(rows)


def _own_condition(table: pd.DataFrame):
    keys = ["sampler", "randomize", "integrand", "d"]

    def check(i: int, e: dict):
        cond = next((c for c in OWN_CONDITIONS if c in e), None)
        if cond is None:
            return None
        sel = {k: e[k] for k in keys if k in e}
        mask = np.ones(len(table), dtype=bool)
        for k, v in sel.items():
            col = table[k]
            mask &= ((col == v) if k == "d" else (col.astype(str) == str(v))).to_numpy()
        desc = ", ".join(f"{k}={v}" for k, v in sel.items()) or "all cells"
        text = (f"bound holds is {str(e[cond]).lower()}" if cond == "bound_holds"
                else f"bound / rmse > {e[cond]:g} at every N")
        rows = []
        matched = table[mask]
        if matched.empty:
            return pd.DataFrame([{"expectation": i, "selector": desc, **sel,
                                  "slope": np.nan, "ci_low": np.nan, "ci_high": np.nan,
                                  "condition": text, "passed": False,
                                  "note": "matches no cell"}])
        for key, grp in matched.groupby(keys, sort=False):
            if cond == "bound_holds":
                held = grp.holds.astype(bool)
                passed = bool(held.all()) == e[cond]
                bad = grp[~held]
                note = (f"held at {int(held.sum())} of {len(grp)} N "
                        f"({int(grp.holds_trials.sum())} of {int(grp.trials.sum())} "
                        "point sets)" + (f"; fails at N = {int(bad.n.iloc[0])}"
                                         if len(bad) else ""))
            else:
                worst = grp.loc[grp.ratio.idxmin()]
                passed = bool((grp.ratio > e[cond]).all())
                note = f"smallest ratio {worst.ratio:.3g} at N = {int(worst.n)}"
            rows.append({"expectation": i, "selector": desc, **dict(zip(keys, key)),
                         "quantity": "bound", "slope": np.nan, "ci_low": np.nan,
                         "ci_high": np.nan, "condition": text, "passed": passed,
                         "note": note})
        return pd.DataFrame(rows)

    return check


def write_plots(table: pd.DataFrame, trials_errors: dict, out_dir: Path) -> list:
    """``plots/koksma_hlawka_<integrand>_d<d>_<sampler>[_<randomize>].png``: every
    trial's |error| (dots), the RMSE, D* and the bound V_HK D* against N (open markers:
    D* only bounded from above)."""
    # The object-oriented API on an Agg canvas: no pyplot, no global backend switch.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    def subplots():
        fig = Figure(figsize=(6.4, 4.6))
        FigureCanvasAgg(fig)
        return fig, fig.subplots()

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    keys = ["sampler", "randomize", "integrand", "d"]
    for key, grp in table.groupby(keys, sort=False):
        s, r, name, d = key
        fig, ax = subplots()
        errs = trials_errors[key]
        for n, e in errs.items():
            ax.plot([n] * len(e), np.maximum(np.abs(e), 1e-300), ".", color="gray",
                    ms=3, alpha=0.6)
        ax.plot(grp.n, grp.rmse, "o-", color="black", ms=4,
                label="|error|" if grp.trials.iloc[0] == 1 else "RMSE over trials "
                "(dots: each trial)")
        exact = grp.star_kind == "exact"
        ax.plot(grp.n, grp.bound, "-", color="tab:red", lw=1.5,
                label=f"bound V_HK D* (V_HK = {grp.variation.iloc[0]:.3g})")
        ax.plot(grp.n[exact], grp.bound[exact], "s", color="tab:red", ms=5)
        ax.plot(grp.n[~exact], grp.bound[~exact], "s", mfc="none", color="tab:red", ms=6,
                label="D* an upper bound (grid)" if (~exact).any() else None)
        ax.plot(grp.n, grp.star, "--", color="tab:blue", lw=1, label="D* (star discrepancy)")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("N")
        ax.set_ylabel("error")
        ratio = grp.ratio.to_numpy()
        held = "holds at every N" if grp.holds.all() else "FAILS"
        samp = s if r == "none" else f"{s}/{r}"
        ax.set_title(f"Koksma–Hlawka: {name}, d = {d}, {samp}\nbound {held}; "
                     f"bound / error {np.min(ratio):.3g} to {np.max(ratio):.3g}",
                     fontsize=10)
        ax.legend(fontsize=7, loc="lower left")
        ax.grid(True, which="both", alpha=0.25)
        fig.tight_layout()
        path = out_dir / ("koksma_hlawka_" + "_".join(
            [name, f"d{d}", s] + ([r] if r != "none" else [])) + ".png")
        fig.savefig(path, dpi=110)
        written.append(path)
    return written


def execute(spec: dict, dev, out: Path, *, make_plots: bool = True,
            quiet: bool = False) -> tuple[pd.DataFrame, pd.DataFrame]:
    from .progress import StudyProgress

    progress = StudyProgress(quiet)
    frames, errors, stars = [], {}, {}
    for k, (s, r, name, a, u, d, ns) in enumerate(spec["cells"], 1):
        progress.step("cells", k, len(spec["cells"]))
        tab, errors[(s, r, name, d)] = cell_table(
            dev, s, r, name, a, u, d, ns, spec["trials"], spec["seed"],
            spec["max_cells"], stars, spec["bound_cells"])
        frames.append(tab)
    progress.close()
    table = pd.concat(frames, ignore_index=True)
    atomic_csv(out / "koksma_hlawka.csv", table)
    slopes = slopes_of(table, spec["fit"])
    if make_plots:
        write_plots(table, errors, out / "plots")
    checks = expectations(spec["expect"], slopes, extra=_own_condition(table))
    return slopes, checks

