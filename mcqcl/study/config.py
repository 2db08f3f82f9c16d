"""Study files: load a YAML study, validate it, and resolve it into a plan of cells.

Errors name the YAML path of the mistake (``samplers[3].randomize``) and the allowed
values, and are raised before anything is computed or written. The resolved study (every
default filled in) is what the runner records in ``run.json``.
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import numbers
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any


from ..catalog.criteria import CONE_POINT_SETS, criteria_for
from ..catalog.estimators import DOMAINS
from ..catalog.estimators import normalize as normalize_estimator
from ..errors import McqclError, StudyError, short
from ..catalog.expr import check_exact
from ..catalog.integrands import resolve_integrand
from ..catalog.registry import INTEGRAND_FAMILIES, RANDOMIZATIONS, SAMPLERS, design_for


TOP_KEYS = {
    "name": "study name; results go to results/<name>/ by default",
    "description": "free text, copied into run.json",
    "seed": "integer seed of every randomization (default 0)",
    "trials": "independent randomizations per cell (default 16)",
    "n": "sample sizes: a list of integers, or {powers_of_two: [lo, hi]} for 2^lo .. 2^hi",
    "dims": "list of dimensions (default [2])",
    "samplers": "list of samplers: a name, or {name, randomize, dims, trials, n}",
    "integrands": "list of integrands: a name, {name, a, u, dims, trials, n}, or "
                  "{name, expr, exact, domain, dims, trials, n} (docs/expressions.md); "
                  "any may add "
                  "estimator or estimators",
    "estimators": "list of estimators applied to every integrand without its own "
                  "(default [mc]); see mcqcl.catalog.estimators: mc, is, mis, control_variate, "
                  "antithetic",
    "estimator": "one estimator for every integrand (instead of 'estimators')",
    "fit": "slope-fit window {n_min, n_max} (optional)",
    "expect": "list of slope expectations checked by 'mcqcl check'",
    "targets": "RMSE targets of the accuracy-vs-time table (default [1e-2, 1e-3, 1e-4]): a "
               "list (absolute RMSE) or {absolute: [...], relative: [...]} (RMSE / |exact|)",
    "executor": "where the cells run: {type: local} (default, in-process) or {type: dask, "
                "address: tcp://host:8786 | local:N, unit_samples}",
    "metrics": "point-set discrepancies written to quality.csv after the cells: a list of "
               "l2_star, centered, wrap_around, mixture (default none; see mcqcl.execute.metrics)",
    "metrics_max_n": "largest N whose discrepancies 'metrics' computes (default 8192)",
    "metrics_trials": "most trial point sets 'metrics' measures per N (default 16)",
    "tolerances": "integrate to these tolerances after the cells: {absolute: [..], "
                  "relative: [..], criteria, alpha, n_max, replications} (see "
                  "docs/integrate.md); writes tolerance.csv and tolerance_summary.csv",
    "replications_of_run": "independent runs of every criterion at every tolerance "
                           "(default 20; with 'tolerances')",
}
ENTRY_OVERRIDES = ("dims", "trials", "n")
SAMPLER_KEYS = ("name", "randomize") + ENTRY_OVERRIDES + ("allow_larger_n",)
EXPECT_SELECTORS = ("sampler", "randomize", "integrand", "d", "estimator")
EXPECT_SLOPE_CONDITIONS = ("slope", "slope_below", "slope_above", "heavy_tail", "status",
                           "acceptance", "iat", "iat_inflation")
EXPECT_TOLERANCE_SELECTORS = ("criterion", "tolerance_kind", "tolerance")
EXPECT_TOLERANCE_CONDITIONS = ("coverage_at_least", "coverage_below", "seconds_below")
"""Conditions on tolerance_summary.csv (a study with ``tolerances``): the coverage of a
criterion (a share in [0, 1]; ``use: ci`` for its whole 95% interval) and its median
seconds to stop (mcqcl.execute.tolerance.check_tolerance_expectations)."""
EXPECT_CONDITIONS = EXPECT_SLOPE_CONDITIONS + EXPECT_TOLERANCE_CONDITIONS
DEFAULT_TRIALS = 16
DEFAULT_TARGETS = [1e-2, 1e-3, 1e-4]
EXECUTOR_TYPES = ("local", "dask")
EXECUTOR_KEYS = ("type", "address", "unit_samples")
DEFAULT_UNIT_SAMPLES = 1 << 26
"""A Dask work unit's size: a cell above it is split into trial ranges (and, when one
trial's pass is above it, into aligned block ranges)."""
MIN_UNIT_SAMPLES = 1 << 12
MAX_NAME = 128
"""The longest study name (a directory name) or integrand name."""
MAX_SEED = 1 << 64
"""Seeds are 64-bit unsigned in the kernels: 0 <= seed < 2^64."""
MAX_TRIALS = 1 << 20
"""The most trials of a cell (the kernels index trials in 32 bits; the tables hold a row
per trial and N)."""
MAX_N = 1 << 40
"""The largest N of a study (as ``powers_of_two`` allows; --max-samples bounds the total)."""
MAX_D = 21201
"""The largest dimension of a study: the widest sampler (Sobol', Joe-Kuo's 21201
dimensions), which the kernels' stack budget is sized for."""
MAX_WORKERS = 256
"""The most worker processes ``local:N`` starts on this machine."""
SCHEDULER_FORMS = ("local (in-process), local:N (a LocalCluster of N worker processes) "
                   "or a Dask scheduler address such as tcp://host:8786")


def _err(path: str, msg: str) -> StudyError:
    return StudyError(f"{path}: {msg}")


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _named(value, table) -> bool:
    """``value`` is one of ``table``'s names (False for a list or mapping, which YAML
    can give anywhere and which no table can hold)."""
    try:
        return value in table
    except TypeError:
        return False


def _is_num(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _target_list(v, path: str, allow_empty: bool = False) -> list:
    if not isinstance(v, list) or (not v and not allow_empty) or not all(
            _is_num(t) and 0 < t < math.inf for t in v):
        raise _err(path, f"expected a list of positive finite RMSE targets, got {short(v)}")
    return v


def _targets(v) -> tuple[list, list]:
    """``targets``: a list of absolute RMSE targets, or a mapping {absolute: [...],
    relative: [...]} (relative: RMSE / |exact|, e.g. 1e-3 for three digits)."""
    if isinstance(v, dict):
        _check_keys(v, ("absolute", "relative"), "targets")
        absolute = _target_list(v.get("absolute", []), "targets.absolute", True)
        relative = _target_list(v.get("relative", []), "targets.relative", True)
        if not absolute and not relative:
            raise _err("targets", "expected at least one target in absolute or relative")
        return absolute, relative
    return _target_list(v, "targets"), []


def _pos_int(v, path: str, minimum: int = 1, maximum: int | None = None,
             raise_hint: str = "") -> int:
    if not _is_int(v) or v < minimum:
        raise _err(path, f"expected an integer >= {minimum}, got {short(v)}")
    if maximum is not None and v > maximum:
        raise _err(path, f"{short(v)} is above the limit {maximum}" + raise_hint)
    return int(v)


def _int_list(v, path: str, minimum: int = 1, maximum: int | None = None) -> list[int]:
    if not isinstance(v, list) or not v:
        raise _err(path, f"expected a non-empty list of integers, got {short(v)}")
    out = [_pos_int(x, f"{path}[{i}]", minimum, maximum) for i, x in enumerate(v)]
    if len(set(out)) != len(out):
        raise _err(path, f"duplicate values in {short(out)}")
    return out


def check_name(name, path: str = "name", *, component: bool = True) -> str:
    """A study name (``component``: it names the results directory, so it must be one
    path component) or an integrand name: a non-empty string of at most MAX_NAME
    printable characters."""
    if not isinstance(name, str) or not name.strip():
        raise _err(path, f"expected a non-empty string, got {short(name)}")
    if len(name) > MAX_NAME:
        raise _err(path, f"{len(name)} characters; a name may have at most {MAX_NAME}")
    bad = next((ch for ch in name if ch == "\0" or not ch.isprintable()), None)
    if bad is not None:
        raise _err(path, f"{short(name)} contains the control character {bad!r}; "
                   "use printable characters")
    if component:
        if name in (".", "..") or name != name.strip():
            raise _err(path, f"{short(name)} is not a directory name; use letters, digits, "
                       "'-', '_' or '.' (not '.' or '..', no leading or trailing spaces)")
        sep = next((ch for ch in name if ch in "/\\"), None)
        if sep is not None:
            raise _err(path, f"{short(name)} contains {sep!r}; the name is one directory "
                       "name (results/<name>/), without path separators")
    return name


def _n_values(v, path: str) -> list[int]:
    if isinstance(v, dict):
        unknown = set(v) - {"powers_of_two"}
        if unknown or "powers_of_two" not in v:
            raise _err(path, "expected a list of integers or {powers_of_two: [lo, hi]}")
        pw = v["powers_of_two"]
        p = f"{path}.powers_of_two"
        if not isinstance(pw, list) or len(pw) != 2 or not all(_is_int(x) for x in pw):
            raise _err(p, f"expected [lo, hi] exponents, got {short(pw)}")
        lo, hi = pw
        if not 0 <= lo <= hi <= 40:
            raise _err(p, f"expected 0 <= lo <= hi <= 40, got {short(pw)}")
        return [1 << k for k in range(lo, hi + 1)]
    return sorted(_int_list(v, path, maximum=MAX_N))


def _check_keys(d: dict, allowed, path: str) -> None:
    unknown = [k for k in d if k not in allowed]
    if unknown:
        raise _err(f"{path}.{unknown[0]}" if path else str(unknown[0]),
                   f"unknown key; allowed keys are {', '.join(allowed)}")


def _narrow(entry: dict, path: str, key: str, axis: list[int]) -> list[int]:
    """An entry's override of an axis must be a subset of the study's axis."""
    if key not in entry:
        return axis
    vals = _n_values(entry[key], f"{path}.{key}") if key == "n" else _int_list(
        entry[key], f"{path}.{key}")
    missing = [x for x in vals if x not in axis]
    if missing:
        raise _err(f"{path}.{key}", f"{short(missing)} not in the study's {key} "
                   f"{short(axis)}; "
                   "an entry may only narrow an axis")
    return [x for x in axis if x in vals]


@dataclass(frozen=True)
class Cell:
    """One (sampler, randomize, integrand, d) combination and how to run it."""

    sampler: str
    randomize: str
    integrand: str
    d: int
    trials: int
    ns: tuple[int, ...]
    integrand_spec: dict = field(compare=False, hash=False)
    deterministic: bool = False
    estimator: str = "mc"
    """The estimator's label (trials.csv column ``estimator``)."""
    point_d: int = 0
    """The sampler's dimension (an estimator may need more uniforms than d); 0: d."""
    smoothness: str = field(default="smooth", compare=False)
    """The theory class of the function of the uniforms (the resolved integrand's)."""
    index: int = field(default=-1, compare=False, hash=False)
    """The cell's place in YAML order (samplers x integrands x dims x estimators), the
    index ``mcqcl list-cells`` prints, ``mcqcl run --dry-run`` lists and ``mcqcl source
    --cell`` takes. The plan order (of trials.csv) groups cells by compiled variant
    instead."""
    channels: int = field(default=1, compare=False)
    """Sums per trial the kernel writes (mcqcl.catalog.registry.Integrand.channels)."""
    allow_larger_n: bool = False
    """A fixed-size design may exceed the cell's largest N (the sampler entry's key)."""
    chain_steps: tuple[int, int] | None = field(default=None, compare=False)
    """A Metropolis cell's (burn_in, thin): each trial's chain takes burn_in steps, then
    thin steps per sample; None for every other estimator."""

    @property
    def n_max(self) -> int | None:
        """The bound on a fixed-size design's N: the cell's largest requested N."""
        return None if self.allow_larger_n else max(self.ns)

    @property
    def key(self) -> tuple:
        if self.estimator == "mc":
            return (self.sampler, self.randomize, self.integrand, self.d)
        return (self.sampler, self.randomize, self.integrand, self.d, self.estimator)

    @property
    def sampler_d(self) -> int:
        return self.point_d or self.d

    @property
    def cell_id(self) -> str:
        blob = json.dumps([self.key, self.trials, list(self.ns), self.integrand_spec],
                          sort_keys=True, default=str)
        h = hashlib.sha256(blob.encode()).hexdigest()[:10]
        name = "".join(ch if ch.isalnum() or ch in "-_" else "_"
                       for ch in self.integrand)[:80]
        if self.estimator != "mc":
            name += "-" + "".join(ch if ch.isalnum() or ch in "-_" else "_"
                                  for ch in self.estimator)[:40]
        return f"{self.sampler}-{self.randomize}-{name}-d{self.d}-{h}"

    @property
    def samples(self) -> int:
        """Samples the cell evaluates: extensible samplers run one pass to max N."""
        s = SAMPLERS[self.sampler]
        return self.trials * (max(self.ns) if s.extensible else sum(self.ns))

    @property
    def steps(self) -> int:
        """What the cell costs in evaluations, as the sample limit counts it: its
        samples, and for a Metropolis chain every trial's burn-in and thinned steps
        (burn_in + thin x N, each an evaluation of the target)."""
        if self.chain_steps is None:
            return self.samples
        burn_in, thin = self.chain_steps
        return self.trials * (burn_in + thin * max(self.ns))


@dataclass
class Study:
    name: str
    seed: int
    trials: int
    ns: list[int]
    dims: list[int]
    samplers: list[dict]
    integrands: list[dict]
    fit: dict
    expect: list[dict]
    targets: list[float]
    description: str = ""
    source: str = ""
    cells: list[Cell] = field(default_factory=list)
    executor: dict = field(default_factory=lambda: {"type": "local"})
    metrics: dict = field(default_factory=dict)  # mcqcl.execute.metrics.metrics_spec
    tolerances: dict = field(default_factory=dict)  # config.tolerance_spec
    relative_targets: list[float] = field(default_factory=list)
    estimator_paths: dict = field(default_factory=dict)
    """Integrand index -> each of its own estimators' place in the study file
    (``integrands[0].estimator`` for a single one): error messages name it. Not part of
    :meth:`resolved` (nor of the study's hash)."""
    """Relative RMSE targets (RMSE / |exact|) of the accuracy-vs-time table."""

    def resolved(self) -> dict:
        targets = ({"absolute": self.targets, "relative": self.relative_targets}
                   if self.relative_targets else self.targets)
        return {"name": self.name, "description": self.description, "seed": self.seed,
                "trials": self.trials, "n": self.ns, "dims": self.dims,
                "samplers": self.samplers, "integrands": self.integrands, "fit": self.fit,
                "expect": self.expect, "targets": targets,
                **({"metrics": self.metrics} if self.metrics else {}),
                **({"tolerances": self.tolerances} if self.tolerances else {})}

    def cells_in_yaml_order(self) -> list[Cell]:
        """The cells in the study file's order (:attr:`Cell.index`)."""
        return sorted(self.cells, key=lambda c: c.index)


def load_study(path: str | Path, *, trusted_code: bool = False) -> Study:
    """Read and validate a study file (``trusted_code``: see :func:`parse_study`)."""
    from ..safeyaml import load_yaml, read_study_text

    path = Path(path)
    text = read_study_text(path)  # a bounded regular file of UTF-8 text
    try:
        data = load_yaml(text)     # no alias bombs, duplicate keys or deep nesting
    except StudyError as exc:
        raise StudyError(f"{path}: {exc}") from None
    try:
        study = parse_study(data, trusted_code=trusted_code)
    except StudyError as exc:
        raise StudyError(f"{path.name}: {exc}") from None
    study.source = text
    return study


def _sampler_entry(raw, i: int) -> dict:
    path = f"samplers[{i}]"
    entry = {"name": raw} if isinstance(raw, str) else raw
    if not isinstance(entry, dict):
        raise _err(path, f"expected a sampler name or a mapping, got {short(raw)}")
    _check_keys(entry, SAMPLER_KEYS, path)
    name = entry.get("name")
    if not _named(name, SAMPLERS):
        raise _err(f"{path}.name", f"unknown sampler {short(name)}; choose one of "
                   f"{', '.join(SAMPLERS)}")
    s = SAMPLERS[name]
    entry = dict(entry)
    randomize = entry.setdefault("randomize", "none")
    if not _named(randomize, RANDOMIZATIONS):
        raise _err(f"{path}.randomize", f"unknown randomization {short(randomize)}; choose one "
                   f"of {', '.join(s.randomizations)} for {name}")
    try:
        s.check_randomize(randomize, f"{path}.randomize")
    except McqclError as exc:
        raise StudyError(str(exc)) from None
    if "allow_larger_n" in entry and not isinstance(entry["allow_larger_n"], bool):
        raise _err(f"{path}.allow_larger_n", f"expected true or false, got "
                   f"{entry['allow_larger_n']!r}")
    return entry


# ---- scene integrands (issue 7, mcqcl/catalog/scene.py) -----------------------------------------
def _scene_entry(entry: dict, path: str, i: int) -> dict:
    """{name, scene, strategy, reference, trials, n}: validated without the device. The
    strategy is the scene's estimator, so study-wide estimators do not apply to it."""
    from ..catalog.scene import check_entry

    try:
        check_entry(entry, path)
    except McqclError as exc:
        raise StudyError(str(exc)) from None
    entry.setdefault("name", f"scene{i}")
    entry["estimators"] = [{"type": "mc"}]
    return entry


def _scene_dims(g: dict, gpath: str) -> list[int] | None:
    """[the fixed dimension] of a scene entry (the uniforms one sample of its strategy
    uses; the study's dims do not apply), None for any other entry."""
    if "scene" not in g:
        return None
    from ..catalog.scene import entry_dim

    try:
        return [entry_dim({k: v for k, v in g.items() if k != "estimators"}, gpath)]
    except McqclError as exc:
        raise StudyError(str(exc)) from None
# ---- end of scene integrands ---------------------------------------------------------------


def _integrand_entry(raw, i: int, estimator_paths: dict | None = None) -> dict:
    path = f"integrands[{i}]"
    entry = {"name": raw} if isinstance(raw, str) else raw
    if not isinstance(entry, dict):
        raise _err(path, f"expected an integrand name or a mapping, got {short(raw)}")
    entry = dict(entry)
    if "scene" in entry:
        return _scene_entry(entry, path, i)
    paths = _estimator_keys(entry, path)
    if paths is not None and estimator_paths is not None:
        estimator_paths[i] = paths
    if "expr" in entry or "opencl" in entry:
        key = "expr" if "expr" in entry else "opencl"
        _check_keys(entry, ("name", key, "exact", "domain") + ESTIMATOR_KEYS
                    + ENTRY_OVERRIDES, path)
        if "domain" in entry and not _named(entry["domain"], DOMAINS):
            raise _err(f"{path}.domain", f"unknown domain {entry['domain']!r}; choose one "
                       f"of {', '.join(DOMAINS)}")
        if entry.get("domain", "cube") != "cube" and "dims" in entry:
            raise _err(f"{path}.dims", f"the {entry['domain']} domain has a fixed "
                       f"dimension ({DOMAINS[entry['domain']].uniforms}); drop 'dims'")
        entry.setdefault("name", f"expr{i}")
        if not isinstance(entry["name"], str):
            raise _err(f"{path}.name", f"expected a string, got {entry['name']!r}")
        if not isinstance(entry[key], str) or not entry[key].strip():
            raise _err(f"{path}.{key}", "expected a non-empty expression (docs/expressions.md)")
        if "exact" in entry:
            try:
                check_exact(entry["exact"], f"{path}.exact")
            except McqclError as exc:
                raise StudyError(str(exc)) from None
        return entry
    name = entry.get("name")
    if not _named(name, INTEGRAND_FAMILIES):
        raise _err(f"{path}.name", f"unknown integrand {short(name)}; choose one of "
                   f"{', '.join(INTEGRAND_FAMILIES)}, or give an 'expr'")
    _check_keys(entry, ("name", *INTEGRAND_FAMILIES[name].params) + ESTIMATOR_KEYS
                + ENTRY_OVERRIDES, path)
    return entry


ESTIMATOR_KEYS = ("estimator", "estimators")


def _estimator_keys(entry: dict, path: str) -> list[str] | None:
    """``estimator: X`` and ``estimators: [X, ...]`` (not both) as a validated list;
    returns each estimator's path in the study file (None without either key)."""
    def at(key: str) -> str:
        return f"{path}.{key}" if path else key

    if "estimator" in entry and "estimators" in entry:
        raise _err(path or "estimator", "give 'estimator' or 'estimators', not both")
    if "estimator" in entry:
        raw, paths = [entry.pop("estimator")], [at("estimator")]
    elif "estimators" in entry:
        raw = entry["estimators"]
        if not isinstance(raw, list) or not raw:
            raise _err(at("estimators"), "expected a non-empty list of estimators")
        paths = [f"{at('estimators')}[{i}]" for i in range(len(raw))]
    else:
        return None
    try:
        entry["estimators"] = [normalize_estimator(e, p) for e, p in zip(raw, paths)]
    except McqclError as exc:
        raise StudyError(str(exc)) from None
    return paths


def _expect_entry(raw, i: int, samplers: list[dict], integrands: list[dict],
                  dims: list[int]) -> dict:
    path = f"expect[{i}]"
    if not isinstance(raw, dict):
        raise _err(path, f"expected a mapping, got {short(raw)}")
    _check_keys(raw, EXPECT_SELECTORS + EXPECT_TOLERANCE_SELECTORS + EXPECT_CONDITIONS
                + ("use", "baseline"), path)
    conds = [k for k in EXPECT_CONDITIONS if k in raw]
    if len(conds) != 1:
        raise _err(path, f"give exactly one of {', '.join(EXPECT_CONDITIONS)}")
    c = conds[0]
    v = raw[c]
    if ("baseline" in raw) != (c == "iat_inflation"):
        raise _err(f"{path}.baseline", "goes with iat_inflation (and iat_inflation needs "
                   "it): the selectors of the one cell of independent sampling")
    if c == "iat_inflation":
        b = raw["baseline"]
        if not (isinstance(b, dict) and b and set(b) <= set(EXPECT_SELECTORS)):
            raise _err(f"{path}.baseline", f"expected a mapping of selectors (any of "
                       f"{', '.join(EXPECT_SELECTORS)}), got {short(b)}")
    tol_sel = [k for k in EXPECT_TOLERANCE_SELECTORS if k in raw]
    if tol_sel and c not in EXPECT_TOLERANCE_CONDITIONS:
        raise _err(f"{path}.{tol_sel[0]}", f"selects tolerance runs, so it needs a "
                   f"condition on them: one of {', '.join(EXPECT_TOLERANCE_CONDITIONS)}")
    if c in ("coverage_at_least", "coverage_below"):
        if not (_is_num(v) and 0 <= v <= 1):
            raise _err(f"{path}.{c}", f"expected a share in [0, 1] (0.95 for 95 %), got "
                       f"{short(v)}")
    elif c == "seconds_below":
        if not (_is_num(v) and 0 < v < float("inf")):
            raise _err(f"{path}.{c}", f"expected a finite number of seconds > 0, got "
                       f"{short(v)}")
        if "use" in raw:
            raise _err(f"{path}.use", "applies to slope and coverage conditions; "
                       "seconds_below compares the median seconds")
    elif c in ("slope", "acceptance", "iat", "iat_inflation"):
        if not (isinstance(v, list) and len(v) == 2 and all(_is_num(x) for x in v)
                and v[0] <= v[1]):
            raise _err(f"{path}.{c}", f"expected [low, high] with low <= high, got {short(v)}")
    elif c == "heavy_tail":
        if not isinstance(v, bool):
            raise _err(f"{path}.heavy_tail", f"expected true or false, got {short(v)}")
    elif c == "status":
        from ..analysis import FIT_STATUSES
        vs = [v] if isinstance(v, str) else v
        if not (isinstance(vs, list) and vs and all(x in FIT_STATUSES for x in vs)):
            raise _err(f"{path}.status", f"expected a fit status or a list of them, got "
                       f"{short(v)}; choose from {', '.join(FIT_STATUSES)}")
    elif not _is_num(v):
        raise _err(f"{path}.{c}", f"expected a number, got {short(v)}")
    if "use" in raw and raw["use"] not in ("ci", "point"):
        raise _err(f"{path}.use", f"expected 'ci' or 'point', got {short(raw['use'])}")
    names = {"sampler": {s["name"] for s in samplers},
             "randomize": {s["randomize"] for s in samplers},
             "integrand": {g["name"] for g in integrands},
             "d": set(dims) | {DOMAINS[g["domain"]].uniforms for g in integrands
                               if g.get("domain", "cube") != "cube"}
                  | {d for i, g in enumerate(integrands)
                     for d in (_scene_dims(g, f"integrands[{i}]") or [])}}
    # (estimator labels are known once the cells are planned: not checked here)
    for sel in EXPECT_SELECTORS:
        if sel in raw and sel in names and not _named(raw[sel], names[sel]):
            raise _err(f"{path}.{sel}", f"{short(raw[sel])} matches nothing in this study; "
                       f"choose one of {', '.join(map(str, sorted(names[sel], key=str)))}")
    return dict(raw)


def check_scheduler(value, path: str) -> str:
    """A scheduler: ``local``, ``local:N`` or a Dask address (``tcp://host:8786``,
    ``host:8786``); returns it normalized."""
    if not isinstance(value, str) or not value.strip():
        raise _err(path, f"expected {SCHEDULER_FORMS}, got {short(value)}")
    value = value.strip()
    if value == "local":
        return value
    if value.startswith("local:"):
        n = value[len("local:"):]
        if not n.isdigit() or int(n) < 1:
            raise _err(path, f"local:N needs a number of workers N >= 1, got {short(value)}")
        if int(n) > MAX_WORKERS:
            raise _err(path, f"local:{int(n)}: at most {MAX_WORKERS} worker processes on "
                       "this machine; for more, start a Dask cluster and give its address")
        return f"local:{int(n)}"
    if "://" in value:
        protocol, rest = value.split("://", 1)
        if protocol.isidentifier() and rest:
            return value
    else:
        host, _, port = value.rpartition(":")
        if host and port.isdigit():
            return value
    raise _err(path, f"expected {SCHEDULER_FORMS}, got {short(value)}")


def executor_spec(raw, path: str = "executor") -> dict:
    """Validate an executor mapping: {type: local} or {type: dask, address, unit_samples}."""
    if raw is None:
        return {"type": "local"}
    if not isinstance(raw, dict):
        raise _err(path, f"expected a mapping {{type, address, unit_samples}}, got {short(raw)}")
    _check_keys(raw, EXECUTOR_KEYS, path)
    kind = raw.get("type", "dask" if "address" in raw else "local")
    if kind not in EXECUTOR_TYPES:
        raise _err(f"{path}.type", f"unknown executor {short(kind)}; choose one of "
                   f"{', '.join(EXECUTOR_TYPES)}")
    out = {"type": kind}
    if kind == "local":
        extra = [k for k in ("address", "unit_samples") if k in raw]
        if extra:
            raise _err(f"{path}.{extra[0]}", "only for type dask; the local executor runs "
                       "every cell in this process")
        return out
    if "address" not in raw:
        raise _err(f"{path}.address", "missing; type dask needs a scheduler address "
                   "such as tcp://host:8786, or local:N for N worker processes here")
    address = check_scheduler(raw["address"], f"{path}.address")
    if address == "local":
        raise _err(f"{path}.address", "'local' is the in-process executor; for Dask give "
                   "local:N or a scheduler address such as tcp://host:8786")
    out["address"] = address
    out["unit_samples"] = _pos_int(raw.get("unit_samples", DEFAULT_UNIT_SAMPLES),
                                   f"{path}.unit_samples", MIN_UNIT_SAMPLES)
    return out


def _raw_code_keys(v, path: str = "", depth: int = 0, seen: set | None = None):
    """The paths of every ``opencl`` key (raw OpenCL C) in a study mapping (each shared
    YAML alias visited once)."""
    seen = set() if seen is None else seen
    if depth > 64 or id(v) in seen:
        return
    if isinstance(v, dict):
        seen.add(id(v))
        for k, x in v.items():
            p = f"{path}.{str(k)[:40]}" if path else str(k)[:40]
            if k == "opencl":
                yield p
            else:
                yield from _raw_code_keys(x, p, depth + 1, seen)
    elif isinstance(v, list):
        seen.add(id(v))
        for i, x in enumerate(v):
            yield from _raw_code_keys(x, f"{path}[{i}]", depth + 1, seen)


def parse_study(data: Any, *, trusted_code: bool = False) -> Study:
    """Validate a study mapping (the parsed YAML) and plan its cells.

    A study is untrusted input: its expressions are parsed (mcqcl.catalog.expr) and only the
    generated code is compiled. Raw OpenCL C (an ``opencl`` key) runs inside this process
    and is refused unless ``trusted_code`` (``mcqcl run --trusted-code``)."""
    if not isinstance(data, dict):
        raise StudyError("the study must be a YAML mapping of keys such as name, samplers, "
                         "integrands")
    if not trusted_code:
        for p in _raw_code_keys(data):
            raise _err(p, "raw OpenCL C is trusted code (it runs inside mcqcl's process); "
                       "write it as an expression ('expr', docs/expressions.md), or run a "
                       "study you trust with mcqcl run --trusted-code")
    data = copy.deepcopy(data)
    _check_keys(data, tuple(TOP_KEYS), "")
    for req in ("name", "samplers", "integrands", "n"):
        if req not in data:
            raise _err(req, f"missing; {TOP_KEYS[req]}")
    name = check_name(data["name"])
    seed = data.get("seed", 0)
    if not _is_int(seed) or not 0 <= seed < MAX_SEED:
        raise _err("seed", f"expected an integer in 0 .. 2^64 - 1, got {short(seed)}")
    trials = _pos_int(data.get("trials", DEFAULT_TRIALS), "trials", maximum=MAX_TRIALS)
    ns = _n_values(data["n"], "n")
    dims = _int_list(data.get("dims", [2]), "dims")
    if not isinstance(data["samplers"], list) or not data["samplers"]:
        raise _err("samplers", "expected a non-empty list")
    if not isinstance(data["integrands"], list) or not data["integrands"]:
        raise _err("integrands", "expected a non-empty list")
    samplers = [_sampler_entry(s, i) for i, s in enumerate(data["samplers"])]
    estimator_paths: dict[int, list[str]] = {}   # where each integrand's estimators are
    integrands = [_integrand_entry(g, i, estimator_paths)
                  for i, g in enumerate(data["integrands"])]
    top = {k: data[k] for k in ESTIMATOR_KEYS if k in data}
    _estimator_keys(top, "")
    if "estimators" in top:   # (errors then name integrands[i].estimators[j]: the list
        for g in integrands:  # the integrand inherited, whose estimator fails for it)
            g.setdefault("estimators", top["estimators"])
    seen = set()
    for i, g in enumerate(integrands):
        check_name(g["name"], f"integrands[{i}].name", component=False)
        if g["name"] in seen:
            raise _err(f"integrands[{i}].name", f"duplicate integrand name {short(g['name'])}")
        seen.add(g["name"])
    fit = data.get("fit") or {}
    if not isinstance(fit, dict):
        raise _err("fit", f"expected a mapping {{n_min, n_max}}, got {short(fit)}")
    _check_keys(fit, ("n_min", "n_max"), "fit")
    for k in fit:
        _pos_int(fit[k], f"fit.{k}")
    if "n_min" in fit and "n_max" in fit and fit["n_min"] > fit["n_max"]:
        raise _err("fit", f"n_min {fit['n_min']} is above n_max {fit['n_max']}; the fit "
                   "window is n_min <= N <= n_max")
    expect_raw = data.get("expect") or []
    if not isinstance(expect_raw, list):
        raise _err("expect", "expected a list of expectations")
    expect = [_expect_entry(e, i, samplers, integrands, dims) for i, e in enumerate(expect_raw)]
    targets, relative_targets = _targets(data.get("targets", DEFAULT_TARGETS))
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _err("description", "expected a string")
    executor = executor_spec(data.get("executor"))

    study = Study(name=name, seed=int(seed), trials=trials, ns=ns, dims=dims,
                  samplers=samplers, integrands=integrands, fit=fit, expect=expect,
                  targets=[float(t) for t in targets], description=description,
                  executor=executor, relative_targets=[float(t) for t in relative_targets],
                  estimator_paths=estimator_paths)
    study.cells = plan_cells(study)
    study.metrics = metrics_spec(data, ns)
    study.tolerances = tolerance_spec(data)
    if study.tolerances and "criteria" in data["tolerances"]:
        _check_criteria_apply(study, data["tolerances"]["criteria"])
    _check_tolerance_expectations(study)
    return study

# ---- metrics: point-set quality (computed by mcqcl.execute.metrics) ----------------------------
METRICS = ("l2_star", "centered", "wrap_around", "mixture")
"""Names accepted in ``metrics:`` (those of :data:`mcqcl.quality.DISCREPANCIES`; a test keeps them equal)."""

METRICS_DEFAULT_MAX_N = 1 << 13
METRICS_MAX_MAX_N = 1 << 16
METRICS_DEFAULT_TRIALS = 16



def metrics_spec(data: dict, ns: list[int] | None = None) -> dict:
    """Validate ``metrics``, ``metrics_max_n`` and ``metrics_trials`` of a study mapping.

    Returns ``{}`` when ``metrics`` is absent (or an empty list), else
    ``{"metrics": [...], "max_n": int, "trials": int}``. ``ns``, the study's N ladder,
    lets a ``metrics_max_n`` below every N be refused.
    """
    raw = data.get("metrics")
    if raw is None or raw == []:
        for k in ("metrics_max_n", "metrics_trials"):
            if k in data:
                raise _err(k, "only with a non-empty 'metrics' list")
        return {}
    if not isinstance(raw, list):
        raise _err("metrics", f"expected a list of metric names ({', '.join(METRICS)}), "
                   f"got {raw!r}")
    for i, m in enumerate(raw):
        if m not in METRICS:
            raise _err(f"metrics[{i}]", f"unknown metric {m!r}; choose one of "
                       f"{', '.join(METRICS)}")
    if len(set(raw)) != len(raw):
        raise _err("metrics", f"duplicate values in {raw}")
    max_n = data.get("metrics_max_n", METRICS_DEFAULT_MAX_N)
    if not _is_int(max_n) or not 1 <= max_n <= METRICS_MAX_MAX_N:
        raise _err("metrics_max_n", f"expected an integer in 1 .. {METRICS_MAX_MAX_N}, got {max_n!r}")
    trials = data.get("metrics_trials", METRICS_DEFAULT_TRIALS)
    if not _is_int(trials) or trials < 1:
        raise _err("metrics_trials", f"expected an integer >= 1, got {trials!r}")
    if ns and min(ns) > max_n:
        raise _err("metrics_max_n", f"{max_n} is below every N of the study (smallest "
                   f"{min(ns)}): no discrepancy to compute")
    return {"metrics": list(raw), "max_n": int(max_n), "trials": int(trials)}


def plan_cells(study: Study) -> list[Cell]:
    """Every runnable cell, grouped so cells sharing a compiled variant run together."""
    cells = []
    for si, s in enumerate(study.samplers):
        spath = f"samplers[{si}]"
        sampler = SAMPLERS[s["name"]]
        s_dims = _narrow(s, spath, "dims", study.dims)
        s_ns = _narrow(s, spath, "n", study.ns)
        s_trials = (_pos_int(s["trials"], f"{spath}.trials", maximum=MAX_TRIALS)
                    if "trials" in s else None)
        for gi, g in enumerate(study.integrands):
            gpath = f"integrands[{gi}]"
            g_dims = _narrow(g, gpath, "dims", study.dims)
            g_ns = _narrow(g, gpath, "n", study.ns)
            g_trials = (_pos_int(g["trials"], f"{gpath}.trials", maximum=MAX_TRIALS)
                        if "trials" in g else None)
            overrides = [t for t in (s_trials, g_trials) if t is not None]
            trials = min(overrides) if overrides else study.trials
            # none, and deterministic choices such as faure's permutations: every trial
            # would give the same points
            deterministic = (not RANDOMIZATIONS[s["randomize"]].random
                             and not sampler.always_random)
            if deterministic:
                trials = 1  # a deterministic point set: every trial would be the same
            ns = tuple(n for n in s_ns if n in g_ns)
            domain = g.get("domain", "cube")
            # A domain other than the cube has its own dimension, whatever the dims axis.
            ds = ([DOMAINS[domain].uniforms] if domain != "cube"
                  else _scene_dims(g, gpath) or [x for x in s_dims if x in g_dims])
            base = {k: v for k, v in g.items()
                    if k not in ENTRY_OVERRIDES and k != "estimators"}
            for d in ds:
                for ei, est in enumerate(g.get("estimators") or [None]):
                    # plain MC on the cube is the bare integrand (its cell id unchanged)
                    plain = est is None or (est == {"type": "mc"} and domain == "cube")
                    spec = dict(base) if plain else dict(base, estimator=est)
                    epath = (gpath if est is None else
                             (study.estimator_paths.get(gi) or [])[ei:ei + 1]
                             or [f"{gpath}.estimators[{ei}]"])
                    epath = epath if isinstance(epath, str) else epath[0]
                    try:
                        # validation only: a scene's estimated reference is run by
                        # the executor, on the study's device
                        f = resolve_integrand(spec, d, gpath, estimator_where=epath,
                                              reference=False)
                        if trials < f.min_trials:
                            raise StudyError(
                                f"{epath}: {f.estimator} needs at least {f.min_trials} "
                                f"trials; this cell has {trials}"
                                + (" (a deterministic point set runs one)"
                                   if deterministic else ""))
                        if f.chain is not None and (s["name"], s["randomize"]) != (
                                "random", "none"):
                            raise StudyError(
                                f"{spath}: {epath} is a metropolis estimator, whose chains "
                                f"run on the random sampler's streams: a study with "
                                f"metropolis estimators takes samplers: [random] (got "
                                f"{s['name']}/{s['randomize']}); compare QMC in another study")
                        D = f.dim or d
                        sampler.check_d(D, f"{spath} at d={D}")
                        if D > MAX_D:
                            raise StudyError(f"{spath} at d={D}: mcqcl supports point "
                                             f"dimensions up to {MAX_D}")
                        allow = bool(s.get("allow_larger_n", False))
                        if sampler.grid and ns:
                            for n in ns:
                                try:
                                    design_for(sampler, n, D, None if allow else max(ns))
                                except McqclError as exc:
                                    raise StudyError(f"{spath}.n at d = {D}: {exc}") from None
                    except StudyError:
                        raise
                    except McqclError as exc:
                        raise StudyError(str(exc)) from None
                    if ns:
                        cells.append(Cell(s["name"], s["randomize"], g["name"], d, trials,
                                          ns, spec, deterministic, f.estimator,
                                          D if D != d else 0, f.smoothness,
                                          channels=f.channels,
                                          allow_larger_n=bool(s.get("allow_larger_n",
                                                                    False)),
                                          chain_steps=None if f.chain is None else
                                          (f.chain.burn_in, f.chain.thin)))
    if not cells:
        raise StudyError("samplers x integrands x dims: no cell to run (the entries' "
                         "dims and n overrides leave nothing in common)")
    labels: dict[tuple, str] = {}
    for c in cells:
        k = (c.sampler, c.randomize, c.integrand, c.d, c.estimator)
        if k in labels:
            raise StudyError(f"integrands {short(c.integrand)}: two estimators have the label "
                             f"{short(c.estimator)}; give one a 'name'")
        labels[k] = c.estimator
    cells = [replace(c, index=i) for i, c in enumerate(cells)]
    # Cells of one compiled variant (sampler, randomize, integrand code, d) are adjacent.
    return sorted(cells, key=lambda c: (c.sampler, c.randomize, c.integrand, c.d,
                                        c.estimator))


# ---- tolerances: integrate to a tolerance (run by mcqcl.execute.tolerance) ----------------------
TOLERANCE_KEYS = ("absolute", "relative", "criteria", "alpha", "n_max", "replications")
TOLERANCE_CRITERIA = ("clt", "mc_guaranteed", "rqmc_t", "fourier_cone", "walsh_cone")
"""mcqcl.integrate.CRITERIA (a test keeps them equal; config does not import the engine)."""
DEFAULT_REPLICATIONS_OF_RUN = 20
DEFAULT_TOLERANCE_N_MAX = 1 << 26


def _check_criteria_apply(study: "Study", given: list) -> None:
    """A criterion the study names must apply to one of its cells (a cell runs those of
    them its sampler admits; one that applies to none is a mistake, not a skip)."""
    cells = sorted({(c.sampler, c.randomize) for c in study.cells})
    admitted = list(dict.fromkeys(k for s, r in cells for k in criteria_for(s, r)))
    for i, crit in enumerate(given):
        if crit in admitted:
            continue
        if crit in CONE_POINT_SETS:
            name, rands = CONE_POINT_SETS[crit]
            needs = f"sampler {name} with randomize one of {', '.join(rands)}"
        elif crit == "rqmc_t":
            needs = "a randomized sampler"
        else:
            needs = "iid points (sampler random)"
        raise _err(f"tolerances.criteria[{i}]",
                   f"{crit!r} applies to none of this study's samplers (it needs {needs}); "
                   f"samplers here: {', '.join(f'{s}/{r}' for s, r in cells)}; choose from "
                   f"{', '.join(admitted) or '(none: randomize a sampler)'}")


def _check_tolerance_expectations(study: "Study") -> None:
    """Expectations on tolerance runs need ``tolerances``, and their criterion,
    tolerance_kind and tolerance selectors must name what the study runs."""
    spec = study.tolerances
    for i, e in enumerate(study.expect):
        cond = next(k for k in EXPECT_CONDITIONS if k in e)
        if cond not in EXPECT_TOLERANCE_CONDITIONS:
            continue
        path = f"expect[{i}]"
        if not spec:
            raise _err(f"{path}.{cond}", "is a condition on the runs of 'tolerances', "
                       "which this study does not have")
        crit = e.get("criterion")
        if crit is not None and crit not in spec["criteria"]:
            raise _err(f"{path}.criterion", f"{short(crit)} is not run by this study; "
                       f"choose one of {', '.join(spec['criteria'])}")
        kinds = [k for k in ("absolute", "relative") if spec[k]]
        kind = e.get("tolerance_kind")
        if kind is not None and kind not in kinds:
            raise _err(f"{path}.tolerance_kind", f"expected one of {', '.join(kinds)} "
                       f"(those in 'tolerances'), got {short(kind)}")
        tol = _float_text(e.get("tolerance"))
        if tol is not None:
            pool = spec[kind] if kind else spec["absolute"] + spec["relative"]
            if not (_is_num(tol) and float(tol) in pool):
                raise _err(f"{path}.tolerance", f"{short(e.get('tolerance'))} is not one "
                           f"of the study's tolerances: {', '.join(f'{t:g}' for t in pool)}")
            e["tolerance"] = float(tol)


def _float_text(v):
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    return v


def tolerance_spec(data: dict) -> dict:
    """Validate ``tolerances`` and ``replications_of_run`` of a study mapping.

    Returns ``{}`` without ``tolerances``, else ``{"absolute": [...], "relative": [...],
    "criteria": [...], "alpha", "n_max", "replications", "runs"}``.
    """
    raw = data.get("tolerances")
    if raw is None:
        if "replications_of_run" in data:
            raise _err("replications_of_run", "only with 'tolerances'")
        return {}
    if not isinstance(raw, dict):
        raise _err("tolerances", f"expected a mapping {{absolute: [..], relative: [..]}}, "
                   f"got {raw!r}")
    _check_keys(raw, TOLERANCE_KEYS, "tolerances")
    out = {}
    for kind in ("absolute", "relative"):
        v = raw.get(kind, [])
        v = [v] if _is_num(v) or isinstance(v, str) else v
        # PyYAML (YAML 1.1) reads 1e-3 as a string (it wants 1.0e-3): take numeric text.
        v = [_float_text(t) for t in v] if isinstance(v, list) else v
        if not isinstance(v, list) or not all(
                _is_num(t) and t == t and 0 < t < float("inf") for t in v):
            raise _err(f"tolerances.{kind}", f"expected a list of finite numbers > 0, "
                       f"got {raw.get(kind)!r}")
        out[kind] = [float(t) for t in v]
    if not (out["absolute"] or out["relative"]):
        raise _err("tolerances", "give at least one tolerance in 'absolute' or 'relative'")
    crit = raw.get("criteria", list(TOLERANCE_CRITERIA))
    if not isinstance(crit, list) or not crit or any(c not in TOLERANCE_CRITERIA
                                                     for c in crit):
        raise _err("tolerances.criteria", f"expected a non-empty list of "
                   f"{', '.join(TOLERANCE_CRITERIA)}, got {crit!r}")
    out["criteria"] = list(dict.fromkeys(crit))
    alpha = raw.get("alpha", 0.01)
    if not _is_num(alpha) or not 0 < alpha < 1:
        raise _err("tolerances.alpha", f"expected a number in (0, 1), got {alpha!r}")
    out["alpha"] = float(alpha)
    out["n_max"] = _pos_int(raw.get("n_max", DEFAULT_TOLERANCE_N_MAX), "tolerances.n_max",
                            1024)
    out["replications"] = _pos_int(raw.get("replications", 16), "tolerances.replications", 2)
    out["runs"] = _pos_int(data.get("replications_of_run", DEFAULT_REPLICATIONS_OF_RUN),
                           "replications_of_run")
    return out
