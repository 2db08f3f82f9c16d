"""The estimator's arithmetic against direct oracles: mcq_exp (mcq_common.h), which the
Genz integrands use instead of the OpenCL builtin, against NumPy; and the samplers'
incremental point streams (what the estimator walks: Gray code for Sobol, phase tables
for Halton) against their direct formulas, i.e. mcqcl.points, bit for bit."""
import numpy as np
import pyopencl as cl
import pytest

import mcqcl
from mcqcl import codegen, tables
from mcqcl.registry import RANDOMIZATIONS, SAMPLERS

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


# ---- streams ---------------------------------------------------------------------------
_STREAM_PROBE = """
__kernel void mcq_stream_probe(const ulong first_block, const uint steps, const uint trial,
                               const ulong seed, __global const ulong *table,
                               __global double *out)
{
    mcq_ctx ctx;
    ctx.seed = seed; ctx.trial = trial; ctx.d = MCQ_D; ctx.n = 0; ctx.k = 0;
    ctx.table = table;
    const mcq_ulong i0 = (first_block + MCQ_LANE_IOTA) << MCQ_LOG2_BLOCK;
    mcq_stream st;
    mcq_stream_begin(&st, i0, &ctx);
    for (uint k = 0; k < steps; ++k) {
        mcq_real x[MCQ_D];
        mcq_stream_point(&st, i0 + k, x, &ctx);
        for (uint j = 0; j < MCQ_D; ++j) {
            double xl[MCQ_W];
#if MCQ_W == 1
            xl[0] = x[j];
#else
            MCQ_CAT(vstore, MCQ_W)(x[j], 0, xl);
#endif
            for (uint l = 0; l < MCQ_W; ++l) out[((size_t)l * steps + k) * MCQ_D + j] = xl[l];
        }
        mcq_stream_next(&st, k + 1, &ctx);
    }
}
"""


def _stream_points(dev, sampler, randomize, d, lanes, first_block, seed, trial):
    """Points of blocks first_block .. + lanes - 1 as the estimator's stream walks them:
    shape (lanes, block, d)."""
    s = SAMPLERS[sampler]
    defines = {"MCQ_W": lanes, "MCQ_D": d, "MCQ_LOG2_BLOCK": codegen.LOG2_BLOCK,
               RANDOMIZATIONS[randomize].define: 1}
    if s.halton_bases:
        defines["MCQ_HALTON_BASES"] = ",".join(str(int(p)) for p in tables.first_primes(d))
    seen: set = set()
    src = "".join(f"#define {k} {v}\n" for k, v in defines.items())
    src += codegen.expand("mcq_common.h", seen) + codegen.expand(s.header, seen) + _STREAM_PROBE
    prg = dev.program(("test_stream", sampler, randomize, d, lanes, codegen.kernels_version()),
                      src, codegen.BUILD_OPTIONS)
    steps = 1 << codegen.LOG2_BLOCK
    mf = cl.mem_flags
    tb = cl.Buffer(dev.context, mf.READ_ONLY | mf.COPY_HOST_PTR,
                   hostbuf=np.ascontiguousarray(s.table(d), dtype=np.uint64))
    ob = cl.Buffer(dev.context, mf.WRITE_ONLY, size=lanes * steps * d * 8)
    cl.Kernel(prg, "mcq_stream_probe")(dev.queue, (1,), (1,), np.uint64(first_block),
                                       np.uint32(steps), np.uint32(trial), np.uint64(seed),
                                       tb, ob)
    out = np.empty((lanes, steps, d))
    cl.enqueue_copy(dev.queue, out, ob)
    return out


@pytest.mark.parametrize("sampler,randomize", [("sobol", "none"), ("sobol", "shift"),
                                                ("sobol", "owen"), ("halton", "none"),
                                                ("halton", "permute_digits")])
@pytest.mark.parametrize("d,lanes", [(8, 16), (3, 1), (40, 4)])
def test_stream_equals_direct_formula(dev, sampler, randomize, d, lanes):
    # Block 0, an odd block, blocks that straddle 2^32 and 2^53 (where the streams change
    # arithmetic), and far beyond.
    for first_block in [0, 77, (2**32 >> 12) - 1, (2**53 >> 12) - 2, (2**60 >> 12) + 7]:
        got = _stream_points(dev, sampler, randomize, d, lanes, first_block, 11, 3)
        for lane in range(lanes):
            ref = mcqcl.points(sampler, got.shape[1], d, randomize=randomize, seed=11,
                               trial=3, start=(first_block + lane) << codegen.LOG2_BLOCK,
                               device=dev)
            np.testing.assert_array_equal(got[lane], ref,
                                          err_msg=f"block {first_block + lane}")
