"""The shared schema of ``kind`` study files (bias_variance, koksma_hlawka):
keys, N values, a sampler entry and the expect list, with errors naming the key."""
from __future__ import annotations

import pandas as pd

from .. import analysis
from ..errors import StudyError, short


def field_error(path: str, msg: str) -> StudyError:
    return StudyError(f"{path}: {msg}")


# ---- common keys -------------------------------------------------------------------------
def check_keys(data: dict, allowed, path: str = "") -> None:
    for k in data:
        if k not in allowed:
            where = f"{path}.{k}" if path else str(k)
            raise field_error(where, f"unknown key; the keys are {', '.join(allowed)}")


def seed_value(data: dict) -> int:
    """``seed``: an integer in 0 .. 2^64 - 1 (default 0)."""
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 1 << 64:
        raise field_error("seed", f"expected an integer in 0 .. 2^64 - 1, got {short(seed)}")
    return int(seed)


def fit_window(data: dict) -> dict:
    """``fit``: an optional {n_min, n_max} of positive integers."""
    fit = data.get("fit") or {}
    if not isinstance(fit, dict):
        raise field_error("fit", f"expected {{n_min, n_max}}, got {short(fit)}")
    check_keys(fit, ("n_min", "n_max"), "fit")
    for k, v in fit.items():
        pos_int(v, f"fit.{k}")
    return fit


def pos_int(v, path: str, minimum: int = 1, maximum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum or (
            maximum is not None and v > maximum):
        rng = f"in {minimum} .. {maximum}" if maximum is not None else f">= {minimum}"
        raise field_error(path, f"expected an integer {rng}, got {short(v)}")
    return int(v)


def n_values(v, path: str = "n", maximum: int = 1 << 24) -> list[int]:
    """``n``: a list of sizes or ``{powers_of_two: [lo, hi]}``."""
    if isinstance(v, dict):
        check_keys(v, ("powers_of_two",), path)
        p = v.get("powers_of_two")
        if not (isinstance(p, list) and len(p) == 2 and all(
                isinstance(x, int) and not isinstance(x, bool) for x in p)
                and 0 <= p[0] <= p[1] <= maximum.bit_length() - 1):
            raise field_error(f"{path}.powers_of_two", f"expected [lo, hi] with 0 <= lo <= hi <= "
                       f"{maximum.bit_length() - 1}, got {short(p)}")
        return [1 << k for k in range(p[0], p[1] + 1)]
    if not isinstance(v, list) or not v:
        raise field_error(path, "expected a list of sizes or {powers_of_two: [lo, hi]}")
    return sorted({pos_int(x, f"{path}[{i}]", 1, maximum) for i, x in enumerate(v)})


def sampler_entry(v, path: str = "sampler") -> tuple[str, str]:
    """``sampler``: a name or ``{name, randomize}``, checked against the catalogue."""
    from ..catalog.registry import RANDOMIZATIONS, SAMPLERS

    if isinstance(v, str):
        v = {"name": v}
    if not isinstance(v, dict):
        raise field_error(path, f"expected a sampler name or {{name, randomize}}, got {short(v)}")
    check_keys(v, ("name", "randomize"), path)
    name, rand = v.get("name"), v.get("randomize", "none")
    if name not in SAMPLERS or SAMPLERS[name].grid:
        ok = [s for s, e in SAMPLERS.items() if not e.grid]
        raise field_error(f"{path}.name", f"{short(name)} is not a point-set sampler here; choose "
                   f"one of {', '.join(ok)}")
    allowed = SAMPLERS[name].randomizations
    if rand not in allowed:
        raise field_error(f"{path}.randomize", f"{short(rand)} is not available for {name!r}; "
                   f"choose one of {', '.join(allowed)}")
    if rand not in RANDOMIZATIONS:  # pragma: no cover - the catalogue is consistent
        raise field_error(f"{path}.randomize", f"unknown randomization {short(rand)}")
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
        raise field_error("expect", "expected a list of mappings (selectors and one condition)")
    return raw
