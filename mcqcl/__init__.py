"""mcqcl: an OpenCL batch engine for convergence studies of numerical integration.

Public API: :func:`points`, :func:`estimate` (and, with the study runner,
:func:`run_study`). See README.md.
"""
from __future__ import annotations

__version__ = "0.1.0"

from .api import estimate, points  # noqa: E402

__all__ = ["estimate", "points", "__version__"]
