"""The errors mcqcl raises for its users, and the exit codes the CLI maps them to.

The bottom layer: every other module may import this one, and it imports nothing of
mcqcl's. An :class:`McqclError` is caused by the user's input (a study file, an argument,
a device choice) and carries a message meant for them; anything else is a bug.

Exit codes of the ``mcqcl`` command (one table, also in ``docs/cli.md``):

====  =====================================================================
0     success (for ``check``: every expectation holds)
1     one or more expectations failed
2     bad input: a study file, an argument, a results directory
3     the OpenCL device or a kernel build failed
4     ``check`` on a results directory whose run did not complete
130   interrupted (Ctrl-C); completed cells are kept for ``--resume``
141   the reader of stdout went away (``mcqcl list | head -1``), as for SIGPIPE
====  =====================================================================
"""
from __future__ import annotations

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_USAGE = 2
EXIT_DEVICE = 3
EXIT_INCOMPLETE = 4
EXIT_INTERRUPTED = 130
EXIT_PIPE = 141


class McqclError(Exception):
    """An error caused by the user's input, with a message meant for them."""

    exit_code = EXIT_USAGE


class McqclValueError(McqclError, ValueError):
    """An argument or study value outside what mcqcl accepts."""


class McqclTypeError(McqclError, TypeError):
    """An argument or study value of the wrong type."""


class StudyError(McqclValueError):
    """A study file that cannot run as written."""


class McqclBuildError(McqclError):
    """An OpenCL program failed to build; the message carries the build log."""

    exit_code = EXIT_DEVICE


class IncompleteRunError(McqclError):
    """``check`` on a results directory whose run did not complete."""

    exit_code = EXIT_INCOMPLETE


class McqclDeviceError(McqclError):
    """No usable OpenCL device (none found, no fp64, a selector that matches nothing)."""

    exit_code = EXIT_DEVICE


class SingularWarning(UserWarning):
    """An estimate is not finite: the integrand is singular at a point the sampler hits
    (e.g. x = 0, point 0 of an unrandomized net). :func:`mcqcl.estimate` warns with the
    point and the remedies; a study flags the cell ``non_finite``."""


def short(value, limit: int = 80) -> str:
    """A bounded ``repr(value)`` for a message: at most ``limit`` characters, with an
    ellipsis where it was cut. A study value can be huge (a 5000-character name, a list
    of a million items, nested aliases): a message quotes it, never copies it, and never
    walks more of it than it shows."""
    import reprlib

    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxtuple, r.maxdict, r.maxset = 3, 8, 8, 8, 8
    r.maxstring = r.maxother = r.maxlong = max(limit, 12)
    text = r.repr(value)
    if len(text) > limit:
        text = text[:limit - 1] + "…"
    if isinstance(value, str) and len(value) > limit:
        text += f" ({len(value)} characters)"
    return text


class WeightWarning(UserWarning):
    """An estimator's importance weights are unreliable (Pareto k-hat > 0.7 in most
    trials): the estimate may be far off with nothing else to show it. The message names
    the estimator and the diagnostic and says what to change (mcqcl.catalog.weights)."""
