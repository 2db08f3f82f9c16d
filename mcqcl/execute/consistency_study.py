"""``kind: bias_variance`` study files (run by :mod:`mcqcl.execute.lecture`): validate them, run
the consistent estimators of :mod:`mcqcl.consistency` on the device, and write
``trials.csv``, ``bias_variance.csv``, the slopes and the plots.

```yaml
name: bias_variance
kind: bias_variance
seed: 11
trials: 256
n: {powers_of_two: [6, 16]}
sampler: random                       # or {name, randomize}
fit: {n_min: 256}
estimators:
  - {name: snis, type: snis, target: "exp(-20*x[0])", g: "x[0]", trials: 4096}
  - {name: density, type: density, d: 1, point: [0.0], radius: 1.5,
     radius_exponent: [0.1, 0.2, 0.5]}
expect:
  - {estimator: snis, component: bias2, slope: [-2.4, -1.6]}
```
"""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from .. import consistency as cs
from ..errors import short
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

TOP_KEYS = ("name", "kind", "description", "seed", "trials", "n", "sampler", "fit",
            "estimators", "expect", "bootstrap")
ENTRY_KEYS = ("trials", "n")
MAX_SAMPLES = 10 ** 10


def parse(data: dict) -> dict:
    """Validate a bias_variance study mapping; StudyError naming the key."""
    check_keys(data, TOP_KEYS)
    seed = seed_value(data)
    trials = pos_int(data.get("trials", 64), "trials", 2, 1 << 16)
    if "n" not in data:
        raise _err("n", "missing; a list of sizes or {powers_of_two: [lo, hi]}")
    ns = n_values(data["n"])
    sampler, randomize = sampler_entry(data.get("sampler", "random"))
    fit = fit_window(data)
    boot = pos_int(data.get("bootstrap", 1000), "bootstrap", 100, 100_000)
    raw = data.get("estimators")
    if not isinstance(raw, list) or not raw:
        raise _err("estimators", "expected a non-empty list of {type: snis | density, ...}")
    estimators, per = [], {}
    for i, e in enumerate(raw):
        path = f"estimators[{i}]"
        if isinstance(e, dict):
            over = {k: e[k] for k in ENTRY_KEYS if k in e}
            e = {k: v for k, v in e.items() if k not in ENTRY_KEYS}
        else:
            over = {}
        t = pos_int(over.get("trials", trials), f"{path}.trials", 2, 1 << 16)
        n = n_values(over["n"], f"{path}.n") if "n" in over else ns
        for est in cs.parse_estimator(e, path):
            if est.name in per:
                raise _err(f"{path}.name", f"duplicate estimator name {est.name!r}")
            estimators.append(est)
            per[est.name] = (t, n)
    total = sum(t * (max(n) if est.type == "snis" else sum(n))
                for est in estimators for t, n in [per[est.name]])
    if total > MAX_SAMPLES:
        raise _err("trials", f"the study asks for {total:.3g} samples, above the "
                   f"{MAX_SAMPLES:.0e} this kind allows; lower trials or n")
    expect = expect_list(data)
    keys = {"sampler", "randomize", "integrand", "d", "estimator", "component", "alpha",
            "slope", "slope_below", "slope_above", "status", "use"}
    for i, x in enumerate(expect):
        for k in x:
            if k not in keys:
                raise _err(f"expect[{i}].{k}", f"unknown key; selectors estimator, "
                           f"component ({', '.join(cs.COMPONENTS)}), alpha, d, integrand "
                           "(the type) and one of slope, slope_below, slope_above, status")
        if "component" in x and x["component"] not in cs.COMPONENTS:
            raise _err(f"expect[{i}].component", f"{short(x['component'])}; choose one of "
                       f"{', '.join(cs.COMPONENTS)}")
        if "estimator" in x and x["estimator"] not in per:
            raise _err(f"expect[{i}].estimator", f"{short(x['estimator'])} matches no "
                       f"estimator; choose one of {', '.join(per)}")
    return {"seed": int(seed), "sampler": sampler, "randomize": randomize, "fit": fit,
            "estimators": estimators, "per": per, "expect": expect, "bootstrap": boot}


def execute(spec: dict, dev, out: Path, *, make_plots: bool = True,
            quiet: bool = False) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run the estimators, write trials.csv, bias_variance.csv and plots/; return the
    slopes and checks frames (the caller writes them)."""
    from .progress import StudyProgress

    progress = StudyProgress(quiet)
    frames = []
    ests = spec["estimators"]
    for k, est in enumerate(ests, 1):
        progress.step("estimators", k, len(ests))
        t, ns = spec["per"][est.name]
        frames.append(cs.run_estimator(dev, est, spec["sampler"], spec["randomize"], ns, t,
                                       spec["seed"]))
    progress.close()
    trials = pd.concat(frames, ignore_index=True)
    atomic_csv(out / "trials.csv", trials)
    table = cs.decompose(trials, ests, n_boot=spec["bootstrap"], seed=spec["seed"])
    atomic_csv(out / "bias_variance.csv", table)
    slopes = cs.fit_components(trials, ests, table, sampler=spec["sampler"],
                               randomize=spec["randomize"], fit=spec["fit"],
                               n_boot=spec["bootstrap"], seed=spec["seed"])
    if make_plots:
        cs.write_plots(table, slopes, ests, out / "plots")
    checks = expectations(spec["expect"], slopes)
    return slopes, checks
