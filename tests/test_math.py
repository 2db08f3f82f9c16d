"""The estimator's arithmetic against direct oracles: mcq_exp (mcq_common.h), which the
Genz integrands use instead of the OpenCL builtin, against NumPy. (The samplers'
incremental point streams against their direct formulas: test_conformance.py, for
every catalogue pair.)"""
import numpy as np
import pyopencl as cl
import pytest

from mcqcl import codegen

_KERNEL = """
__kernel void mcq_exp_probe(__global const double *x, __global double *y)
{
    const size_t g = get_global_id(0);
#if MCQ_W == 1
    y[g] = mcq_exp(x[g]);
#else
    MCQ_CAT(vstore, MCQ_W)(mcq_exp(MCQ_CAT(vload, MCQ_W)(g, x)), g, y);
#endif
}
"""


def _exp(dev, x: np.ndarray, lanes: int) -> np.ndarray:
    src = f"#define MCQ_W {lanes}\n" + codegen.expand("mcq_common.h") + _KERNEL
    prg = dev.program(("test_math", lanes, codegen.kernels_version()), src,
                      codegen.BUILD_OPTIONS)
    x = np.ascontiguousarray(x, dtype=np.float64)
    pad = (-len(x)) % lanes
    xp = np.concatenate([x, np.zeros(pad)])
    mf = cl.mem_flags
    xb = cl.Buffer(dev.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=xp)
    yb = cl.Buffer(dev.context, mf.WRITE_ONLY, size=xp.nbytes)
    cl.Kernel(prg, "mcq_exp_probe")(dev.queue, (len(xp) // lanes,), None, xb, yb)
    y = np.empty_like(xp)
    cl.enqueue_copy(dev.queue, y, yb)
    return y[:len(x)]


def _ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in units in the last place between non-negative finite doubles (the
    integer views of consecutive doubles, subnormals included, are consecutive)."""
    return np.abs(a.view(np.int64) - b.view(np.int64))


@pytest.mark.parametrize("lanes", [1, 8, 16])
@pytest.mark.parametrize("lo,hi", [(-50.0, 0.0),       # Genz Gaussian / continuous
                                   (-1.0, 1.0), (-1e-6, 1e-6),
                                   (-708.0, 709.0),    # the whole normal range
                                   (-745.0, -708.0)])  # subnormal results
def test_exp_within_2_ulp_of_numpy(dev, lanes, lo, hi):
    rng = np.random.default_rng(17)
    x = rng.uniform(lo, hi, size=20000)
    ours, ref = _exp(dev, x, lanes), np.exp(x)
    assert _ulps(ours, ref).max() <= 2


def test_exp_around_reduction_boundaries(dev):
    # x near k ln2 / 2, where the rounded multiple of ln2 changes.
    k = np.arange(-2100, 2040)
    x = np.concatenate([k * np.log(2) / 2 + d for d in (-1e-12, 0.0, 1e-12)])
    x = x[(x > -745.0) & (x < 709.7)]
    assert _ulps(_exp(dev, x, 8), np.exp(x)).max() <= 2


@pytest.mark.parametrize("lanes", [1, 8])
def test_exp_limits(dev, lanes):
    x = np.array([0.0, -0.0, -745.2, -746.0, -800.0, -1e300, -np.inf,
                  709.78, 709.79, 710.0, 1e300, np.inf, np.nan, 1.0, -1.0])
    with np.errstate(over="ignore"):
        ref = np.exp(x)
    ours = _exp(dev, x, lanes)
    assert ours[0] == 1.0 and ours[1] == 1.0
    np.testing.assert_array_equal(ours[2:7], 0.0)          # large negative -> +0
    assert not np.signbit(ours[2:7]).any()
    assert _ulps(ours[7:8], ref[7:8]).max() <= 2           # just below overflow
    np.testing.assert_array_equal(ours[8:12], np.inf)
    assert np.isnan(ours[12])
    assert _ulps(ours[13:], ref[13:]).max() <= 1
