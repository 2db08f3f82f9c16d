"""mcqcl: an OpenCL batch engine for convergence studies of numerical integration.

Public API: :func:`points`, :func:`estimate`, :func:`integrate` (and, with the study runner,
:func:`run_study`). See README.md.
"""
from __future__ import annotations

__version__ = "0.1.0"

from . import aliases  # noqa: E402  (the modules' former flat paths, e.g. mcqcl.scene)

aliases.install()

from .api import estimate, points  # noqa: E402
from .errors import (McqclError, McqclTypeError, McqclValueError, SingularWarning,  # noqa: E402
                     WeightWarning)
from .integrate import IntegrationResult, integrate  # noqa: E402

__all__ = ["estimate", "points", "integrate", "IntegrationResult", "run_study", "discrepancy",
           "power_spectrum", "McqclError", "McqclTypeError", "McqclValueError",
           "SingularWarning", "WeightWarning", "__version__"]


def __getattr__(name):
    # The runner pulls in matplotlib and the analysis stack: import it on first use.
    if name == "run_study":
        from .execute.runner import run_study

        return run_study
    if name in ("discrepancy", "power_spectrum"):
        from . import quality

        return getattr(quality, name)
    raise AttributeError(f"module 'mcqcl' has no attribute {name!r}")
