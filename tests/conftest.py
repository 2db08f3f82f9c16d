"""Shared fixtures: one OpenCL device for the whole session (PoCL's CPU device unless
MCQCL_DEVICE says otherwise); device tests skip cleanly when it lacks fp64."""
import pytest


@pytest.fixture(scope="session")
def dev():
    from mcqcl.device import get_device, has_fp64
    from mcqcl.errors import McqclError

    try:
        d = get_device()
    except McqclError as exc:  # no OpenCL platform at all
        pytest.skip(str(exc))
    if not has_fp64(d.device):
        pytest.skip(f"{d.name} has no fp64")
    return d
