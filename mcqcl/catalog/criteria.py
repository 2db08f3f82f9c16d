"""Which stopping criterion applies to which point set (no device, no engine: the study
schema checks a study's ``tolerances.criteria`` with it before anything runs).

:mod:`mcqcl.integrate` runs the criteria; ``docs/integrate.md`` says what each assumes.
"""
from __future__ import annotations

from ..errors import McqclValueError
from .registry import RANDOMIZATIONS, SAMPLERS

CRITERIA = ("clt", "mc_guaranteed", "rqmc_t", "fourier_cone", "walsh_cone")
"""The stopping criteria, by name (docs/integrate.md)."""

CONE_CRITERIA = {"fourier_cone": "fourier", "walsh_cone": "walsh"}
"""The cone-of-functions criteria and the transform each takes (:mod:`mcqcl.cone`)."""

CONE_POINT_SETS = {
    # criterion -> (sampler, the randomizations that keep its structure)
    "fourier_cone": ("lattice", ("shift", "shift_baker")),
    "walsh_cone": ("sobol", ("shift", "lms")),
}
"""Where a cone criterion applies: a rank-1 lattice in radical-inverse order randomized
by a shift (and the baker's transform), whose discrete Fourier coefficients are the
FFT of its values; a digital net in base 2 randomized linearly (a digital shift, or
LMS: a linear scramble and a shift), whose discrete Walsh coefficients are the fast
Walsh transform of its values. Nested (owen) scrambling is not linear, so the net's
values do not transform to its Walsh coefficients; the deterministic sets (none) are
refused as in QMCPy: a run's coverage needs independent randomizations."""


def is_randomized(sampler: str, randomize: str) -> bool:
    """True when trials of (sampler, randomize) are independent randomizations."""
    return SAMPLERS[sampler].always_random or RANDOMIZATIONS[randomize].random


def criteria_for(sampler: str, randomize: str) -> tuple[str, ...]:
    """The criteria that apply to (sampler, randomize): clt and mc_guaranteed to iid
    sampling (``random``), rqmc_t to any randomized extensible sampler."""
    s = SAMPLERS[sampler]
    if not s.extensible:
        return ()
    out = []
    if s.family == "mc":
        out += ["clt", "mc_guaranteed"]
    if is_randomized(sampler, randomize):
        out.append("rqmc_t")
    out += [c for c, (name, rands) in CONE_POINT_SETS.items()
            if sampler == name and randomize in rands]
    return tuple(out)


def _cone_refusal(criterion: str, sampler: str, randomize: str, allowed, where: str) -> str:
    name, rands = CONE_POINT_SETS[criterion]
    what = {"fourier_cone": "the discrete Fourier coefficients of a rank-1 lattice (the "
                            "FFT of its values in radical-inverse order)",
            "walsh_cone": "the discrete Walsh coefficients of a digital net in base 2 "
                          "(the fast Walsh transform of its values)"}[criterion]
    if sampler == name:
        why = (f"randomize {randomize!r} " + (
            "is deterministic (the runs of a criterion need independent randomizations)"
            if not RANDOMIZATIONS[randomize].random else
            "is a nested scramble, not linear: the net's values no longer transform to its "
            "Walsh coefficients"))
    else:
        why = f"{sampler!r} is not that point set"
    return (f"{where}: {criterion} reads {what}, so it needs sampler {name!r} with "
            f"randomize one of {', '.join(rands)}; {why}. For {sampler!r} with randomize "
            f"{randomize!r} choose one of {', '.join(allowed) or '(none: randomize it)'}")


def check_criterion(criterion, sampler: str, randomize: str, where: str = "criterion") -> str:
    """The criterion name, or an error naming what applies to this sampler."""
    if criterion not in CRITERIA:
        raise McqclValueError(f"{where}: unknown criterion {criterion!r}; choose one of "
                              f"{', '.join(CRITERIA)}")
    s = SAMPLERS[sampler]
    if not s.extensible:
        ext = [n for n, x in SAMPLERS.items() if x.extensible]
        raise McqclValueError(f"sampler: {sampler!r} is a fixed-size design; integrate "
                              f"extends the point stream stage by stage, so it needs an "
                              f"extensible sampler: {', '.join(ext)}")
    allowed = criteria_for(sampler, randomize)
    if criterion not in allowed:
        if criterion in CONE_CRITERIA:
            raise McqclValueError(_cone_refusal(criterion, sampler, randomize, allowed,
                                                where))
        if criterion == "rqmc_t":
            rand = [r for r in s.randomizations if RANDOMIZATIONS[r].random]
            raise McqclValueError(
                f"{where}: rqmc_t needs independent randomizations, and {sampler!r} with "
                f"randomize {randomize!r} is deterministic; choose randomize one of "
                f"{', '.join(rand)}, or criterion one of {', '.join(allowed) or '(none)'}")
        raise McqclValueError(
            f"{where}: {criterion} assumes iid samples (sampler 'random'); for "
            f"{sampler!r} with randomize {randomize!r} choose one of "
            f"{', '.join(allowed) or '(none: randomize it)'}")
    return criterion
