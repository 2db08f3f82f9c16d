"""The RMSE rate theory expects for a cell, from what its catalogue entries declare.

Inputs are the catalogue's own classes, never names: a sampler's ``family`` and
``digital_net`` flag and its ``theory`` hook (:class:`mcqcl.catalog.registry.Sampler`), a
randomization's ``kind`` (:class:`mcqcl.catalog.registry.Randomization`), and the smoothness class
of the function of the uniforms the sampler sees: the integrand family's ``smoothness``
made rougher by what the estimator's warps do to it
(:attr:`mcqcl.catalog.registry.Integrand.smoothness`). A new catalogue entry gets its theory by
declaring these; ``tests/test_catalogue.py`` fails for an entry that does not.
"""
from __future__ import annotations

import math

from ..catalog.registry import (
    INTEGRAND_FAMILIES,
    RANDOMIZATIONS,
    SAMPLERS,
    SMOOTHNESS,
    rougher,
)

__all__ = ["RATE_TABLE", "theory_rate", "label_smoothness"]

#: (family, randomization kind, smoothness) -> (rate(d), description). Lookups fall
#: back from a specific smoothness to "smooth" and from a specific kind to "*"; the
#: family ``net`` is a ``qmc`` sampler that is a digital net under a ``scramble``.
RATE_TABLE = {
    ("mc", "*", "smooth"): (lambda d: -0.5, "MC: N^-1/2"),
    ("lhs", "*", "smooth"): (lambda d: -0.5, "LHS: N^-1/2 (variance reduced by additive part)"),
    ("stratified", "*", "smooth"): (lambda d: -0.5 - 1.0 / d, "stratified: N^(-1/2-1/d) for smooth f"),
    ("stratified", "*", "discontinuous"): (
        lambda d: -0.5 - 0.5 / d,
        "stratified, discontinuous f: N^(-1/2-1/(2d)) (smoothness assumption fails)"),
    ("qmc", "none", "smooth"): (lambda d: -1.0, "QMC: ~N^-1 (log N)^d"),
    ("qmc", "none", "discontinuous"): (
        lambda d: -1.0,
        "QMC: ~N^-1 (log N)^d assumes bounded variation; fails for discontinuous f, rate not guaranteed"),
    ("qmc", "rqmc", "smooth"): (lambda d: -1.0, "RQMC: ~N^-1"),
    ("qmc", "rqmc", "discontinuous"): (
        lambda d: -1.0,
        "RQMC: ~N^-1 assumes bounded variation; fails for discontinuous f, rate not guaranteed"),
    ("net", "scramble", "smooth"): (lambda d: -1.5, "scrambled net: N^-3/2 for smooth f"),
    ("net", "scramble", "kink"): (
        lambda d: -1.0,
        "scrambled net capped at ~N^-1: f not smooth (kink), N^-3/2 smoothness assumption fails"),
    ("net", "scramble", "discontinuous"): (
        lambda d: -0.5 - 0.5 / d,
        "scrambled net, discontinuous f: ~N^-(1/2+1/(2d)) (smoothness assumption fails)"),
}

#: the families and kinds the table and the rules below know (the completeness test)
FAMILIES = ("mc", "stratified", "lhs", "qmc", "rule")
KINDS = ("none", "rqmc", "scramble")


def _rule_rate(sampler: str, smooth: str, d: int) -> tuple[float, str]:
    """Tensor rules: O(N^-r/d) for smooth f; spectral rules have no power law."""
    from ..catalog.quadrature import RULES

    rule = RULES[sampler]
    if smooth not in ("smooth", "kink"):
        return (-1.0 / d, f"tensor {sampler}, discontinuous f: N^-1/d (a jump costs the order)")
    if rule.order is None:
        if smooth == "kink":
            return (-2.0 / d, f"tensor {sampler}, kinked f: ~N^-2/d (no longer spectral)")
        return (math.nan, f"tensor {sampler}: geometric in N^(1/d) on analytic f; "
                          "the log-log slope keeps steepening (no power law)")
    r = rule.order if smooth == "smooth" else min(rule.order, 2)
    what = "" if smooth == "smooth" else " (kink caps the order at 2)"
    return (-r / d, f"tensor {sampler}: N^-{r}/{d}{what}")


def _norm_randomize(randomize) -> str:
    if randomize is None:
        return "none"
    if isinstance(randomize, float) and math.isnan(randomize):
        return "none"
    return str(randomize).strip().lower() or "none"


def label_smoothness(estimator) -> str:
    """The smoothness effect of an estimator from its *generated* label (``is:cone``,
    ``mis_balance_one:a+b``, ``antithetic:w``), read through the warp catalogue. A
    label the user chose says nothing: pass ``smoothness=`` to :func:`theory_rate`
    (studies do, from the resolved integrand)."""
    from ..catalog.estimators import warp_of_label

    if not isinstance(estimator, str) or ":" not in estimator:
        return "smooth"
    kind, _, rest = estimator.partition(":")
    out = "discontinuous" if kind.endswith("_one") else "smooth"
    for part in rest.split("+"):   # name, name(params) or name*count
        w = warp_of_label(part)
        if w is not None:
            out = rougher(out, w.smoothness)
    return out


def theory_rate(sampler: str, randomize: str, integrand: str, d: int, *,
                estimator: str | None = None,
                smoothness: str | None = None) -> tuple[float, str]:
    """RMSE rate exponent expected from theory, and a short description.

    Parameters
    ----------
    sampler, randomize, integrand : str
        Cell description (``randomize`` None/NaN/"" mean "none").
    d : int
        The points' dimension.
    estimator : str, optional
        A generated estimator label, read by :func:`label_smoothness` when
        ``smoothness`` is not given.
    smoothness : str, optional
        The smoothness class of the function of the uniforms
        (:attr:`mcqcl.catalog.registry.Integrand.smoothness`, one of
        :data:`mcqcl.catalog.registry.SMOOTHNESS`); default: the integrand family's, made rougher
        by the estimator label's warps.

    Returns
    -------
    rate : float
        Expected exponent p in RMSE ~ N^p (NaN when theory gives no power law).
    description : str
        Short statement of the theory, e.g. ``"MC: N^-1/2"``.
    """
    s = str(sampler).strip().lower()
    entry = SAMPLERS.get(s)
    if entry is None:
        return (math.nan, "unknown")
    d = max(int(d), 1)
    if smoothness is None:
        fam_entry = INTEGRAND_FAMILIES.get(str(integrand).strip().lower())
        smoothness = rougher(fam_entry.smoothness if fam_entry else "smooth",
                             label_smoothness(estimator))
    elif smoothness not in SMOOTHNESS:
        raise ValueError(f"smoothness: expected one of {', '.join(SMOOTHNESS)}, "
                         f"got {smoothness!r}")
    smooth = smoothness
    if entry.family == "rule":
        return _rule_rate(s, smooth, d)
    fam = entry.family
    r = _norm_randomize(randomize)
    rand = RANDOMIZATIONS.get(r)
    kind = rand.kind if rand is not None else None
    if fam == "qmc":
        if kind is None:
            return (math.nan, f"unknown randomization {randomize!r}")
        if kind == "scramble":
            if entry.digital_net:
                fam = "net"
            else:
                kind = "rqmc"
    if smooth == "rejection":
        if fam != "mc":
            return (-0.5, "rejection sampling: the accepted points are a data-dependent "
                          "subsequence, the point set's structure is lost: ~N^-1/2")
        smooth = "smooth"   # iid points stay iid
    if entry.theory is not None:
        own = entry.theory(r, smooth, d)
        if own is not None:
            return own
    for key in ((fam, kind, smooth), (fam, "*", smooth), (fam, kind, "smooth"),
                (fam, "*", "smooth")):
        if key in RATE_TABLE:
            fn, desc = RATE_TABLE[key]
            return (float(fn(d)), desc)
    return (math.nan, "unknown")
