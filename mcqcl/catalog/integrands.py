"""A user's integrand spec (a family name, an expression, a scene entry, with a domain and
an estimator) resolved at one dimension into the :class:`~mcqcl.catalog.registry.Integrand` the
kernel sums.

Reads the catalogue (:mod:`mcqcl.catalog.registry`, :mod:`mcqcl.catalog.estimators`, :mod:`mcqcl.catalog.scene`)
and parses expressions (:mod:`mcqcl.catalog.expr`); it sits above them, so the catalogue never
imports it. Validation calls it with ``reference=False`` (no device); execution with the
device a scene's estimated reference runs on.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from . import estimators, genz, scene
from . import expr as expr_lang
from ..errors import McqclError
from .registry import INTEGRAND_FAMILIES, Integrand

__all__ = ["reference_job", "resolve_integrand"]


def resolve_integrand(spec, d: int, where: str = "integrand", *,
                      estimator_where: str | None = None, reference: bool = True,
                      device=None) -> Integrand:
    """Turn a user's integrand spec (a name, or a dict) into an :class:`Integrand` at d.

    An ``expr`` integrand may name its ``domain`` (cube, disk, hemisphere, sphere,
    half_line; see :mod:`mcqcl.catalog.estimators`) and any integrand an ``estimator``; the result
    is then the composed integrand the kernel sums (its ``dim`` is the point dimension).

    A scene without an analytic reference needs an estimated one, a device run: with
    ``reference=False`` (validation and planning) its ``exact`` is NaN and nothing runs;
    otherwise the reference runs on ``device`` (cached by content, see
    :func:`mcqcl.catalog.scene.estimated_reference`).
    """
    if isinstance(spec, str):
        spec = {"name": spec}
    if not isinstance(spec, Mapping):
        raise McqclError(f"{where}: expected a name or a mapping, got {type(spec).__name__}")
    spec = dict(spec)
    if "scene" in spec:  # a rendering scene + strategy (mcqcl/catalog/scene.py): its own fixed dim
        return scene.entry_integrand(spec, d, where, reference=reference, device=device)
    estimator = spec.pop("estimator", None)
    domain = spec.pop("domain", "cube")
    base = _base(spec, d, where, domain)
    if estimator is None and domain == "cube":
        return base
    dom = estimators.domain_of(domain, f"{where}.domain")
    return estimators.compose(base, estimator, dom.name, d,
                              estimator_where or f"{where}.estimator")


def reference_job(spec, where: str = "integrand"):
    """The planned reference run an integrand spec needs before its cells can report
    errors (a :class:`mcqcl.catalog.scene.ReferenceJob`), or None: only a scene without an
    analytic reference has one."""
    if isinstance(spec, Mapping) and "scene" in spec:
        return scene.reference_job(spec, where)
    return None


def _base(spec: dict, d: int, where: str, domain: str) -> Integrand:
    if "expr" in spec or "opencl" in spec:
        key = "expr" if "expr" in spec else "opencl"
        unknown = set(spec) - {"name", key, "exact", "dims", "trials", "n"}
        if unknown:
            also = " ('expr' and 'opencl' exclude each other)" if {"expr", "opencl"} <= set(
                spec) else ""
            raise McqclError(f"{where}: unknown key(s) {sorted(unknown)}{also}; "
                             f"an expression integrand takes name, {key}, exact, domain, "
                             f"estimator")
        exact = spec.get("exact")
        exact = float("nan") if exact is None else expr_lang.exact_value(
            exact, d, f"{where}.exact")
        helpers, smooth = None, "smooth"
        if key == "opencl":  # trusted raw OpenCL C (docs/expressions.md)
            code = spec["opencl"]
            if not isinstance(code, str) or not code.strip():
                raise McqclError(f"{where}.opencl: expected a non-empty OpenCL C expression")
        else:
            xd = d
            if domain != "cube":
                xd = estimators.domain_of(domain, f"{where}.domain").coords or d
            c = expr_lang.compile_expr(spec["expr"], f"{where}.expr",
                                       expr_lang.point_scope(xd), "mcq_uexpr_f")
            code, helpers, smooth = c.expr, c.helpers or None, c.smoothness
        return Integrand(spec.get("name") or "expr", "integrand_expr.h", None,
                         np.zeros(1), exact, code, helpers=helpers, smoothness=smooth)
    name = spec.get("name")
    if name not in INTEGRAND_FAMILIES:
        raise McqclError(f"{where}.name: unknown integrand {name!r}; choose one of "
                         f"{', '.join(INTEGRAND_FAMILIES)} or give an 'expr'")
    if domain != "cube":
        raise McqclError(f"{where}.domain: {name} is defined on the unit cube; a domain "
                         f"other than cube needs an 'expr' integrand")
    fam = INTEGRAND_FAMILIES[name]
    unknown = set(spec) - {"name", *fam.params, "dims", "trials", "n"}
    if unknown:
        raise McqclError(f"{where}: unknown key(s) {sorted(unknown)} for {name}; "
                         f"its parameters are {', '.join(fam.params)}, estimator")
    try:
        a, u = genz.broadcast_params(name, d, spec.get("a"), spec.get("u"))
    except ValueError as exc:
        raise McqclError(f"{where}: {exc}") from None
    return Integrand(name, fam.header, fam.define, np.concatenate([a, u]),
                     float(genz.exact(name, a, u)), smoothness=fam.smoothness)
