"""What the host offers mcqcl's own threads and processes."""
from __future__ import annotations

import os


def cpus() -> int:
    """The CPUs this process may run on (its affinity; the CPU count where the platform
    has no affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


__all__ = ["cpus"]
