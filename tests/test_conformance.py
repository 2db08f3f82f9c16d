"""One conformance suite for the whole sampler catalogue (scipy's ``QMCEngineTests`` is the
model): every (sampler, randomize) pair of :data:`mcqcl.catalog.registry.SAMPLERS` goes through
the same checks, so a new catalogue entry is covered the moment it is registered.

- bounds: points are finite and in [0, 1) (a closed quadrature rule's nodes in [0, 1]);
  randomizations a sampler lacks are refused by name; ``max_d`` works and max_d + 1 is
  refused by points and estimate;
- start offset = continuation (extensible samplers); a fixed-size design refuses start > 0;
- deterministic pairs give the same points for every seed and trial, random pairs differ
  (in every dimension) across trials and across seeds;
- random pairs: the first point is uniform over trials, the mean over trials unbiased;
- estimate = mean of the points (weighted rules: the weighted sum), NumPy oracle;
- lane identity and slice identity of estimates, bit for bit;
- stream = direct formula: the estimate kernel's point stream (and a rule's weights)
  equal the points kernel (and the host's weights), bit for bit;
- pinned arrays: every deterministic pair is pinned to an exact oracle by a named test.

A check that does not apply to a pair says why in its parametrization (a skip with a
reason) or in a plain conditional; :func:`test_every_sampler_is_covered` fails when a
catalogue sampler or pair drops out of a check.

Sizes are small (points: n = 2^8 .. 2^10; d = 1, 3, 8) except where a check needs blocks
of 2^12: lane and slice identity use 17 blocks and a partial one (two 16-lane work-items,
several launches), milliseconds of device time; the stream check walks whole blocks, as
the estimator's loop does. Warm, the cost is mostly the ~6 kernels per pair that PoCL's
cache loads, and the stream check's points (d = 8 and 40).
"""
from __future__ import annotations

import ast
import functools
import math
from pathlib import Path

import numpy as np
import pyopencl as cl
import pytest
from scipy import stats

import mcqcl
from mcqcl import codegen, engine
from mcqcl.catalog import genz, quadrature
from mcqcl.errors import McqclError
from mcqcl.catalog.registry import RANDOMIZATIONS, SAMPLERS

PAIRS = [(name, rnd) for name, s in SAMPLERS.items() for rnd in s.randomizations]
BLOCK = 1 << codegen.LOG2_BLOCK
DIMS = (1, 3, 8)
N_BOUNDS = 512                  # points per bounds call (a 1-D Gauss rule of 512 nodes)
N_POINTS = 1024
N_MAX = 17 * BLOCK + 5          # 18 blocks, the last partial: two 16-lane work-items
LADDER = [1, 2, 16, 256, BLOCK, 2 * BLOCK, 16 * BLOCK, N_MAX]   # extensible: one pass
GRID_NS = [256, N_MAX]          # fixed-size designs: the designs nearest these, a pass each
D_EST = 3
SEED = 2026


def is_random(name: str, rnd: str) -> bool:
    """What the catalogue says: a sampler that is always random, or a random choice."""
    return SAMPLERS[name].always_random or RANDOMIZATIONS[rnd].random


def design_n(name: str, n: int, d: int) -> int:
    """The point count mcqcl.points accepts for about n points in dimension d."""
    s = SAMPLERS[name]
    return s.design(n, d).n if s.grid else n


# ---- the parametrization ------------------------------------------------------------------
CHECKS: dict[str, list] = {}


def check(name: str, skip=None):
    """Parametrize a check over every catalogue pair; ``skip(sampler, randomize)`` returns
    the reason a pair is not put through it, or None."""
    params = []
    for sampler, rnd in PAIRS:
        reason = skip(SAMPLERS[sampler], rnd) if skip else None
        marks = [pytest.mark.skip(reason=reason)] if reason else []
        params.append(pytest.param(sampler, rnd, id=f"{sampler}-{rnd}", marks=marks))
    CHECKS[name] = params
    return pytest.mark.parametrize("sampler,randomize", params)


def _deterministic(s, rnd):
    if not is_random(s.name, rnd):
        return "deterministic: every trial is the same point set (pinned by an exact oracle)"
    return None


def _deterministic_or_fixed_order(s, rnd):
    if s.name == "jittered":
        # A catalogue fact the registry does not flag: jittered's stratum order is fixed.
        return ("point 0 of jittered is uniform in stratum 0 only (the stratum order is "
                "fixed); its strata are tested in test_points.py")
    return _deterministic(s, rnd)


# ---- cached device work shared by several checks --------------------------------------------
def _spec(d: int) -> dict:
    # The Gaussian family with per-dimension parameters: positive (no cancellation in a
    # sum), smooth, and every dimension different.
    return {"name": "genz_gaussian", "a": list(np.linspace(1.0, 3.0, d)),
            "u": list(np.linspace(0.3, 0.7, d))}


def _ns(name: str) -> list[int]:
    return LADDER if SAMPLERS[name].extensible else GRID_NS


_ESTIMATES: dict = {}


def _estimate(dev, sampler, randomize, trials=2, n=None, **geometry):
    """mcqcl.estimate of the suite's integrand at d = D_EST (memoized per arguments)."""
    ns = tuple(_ns(sampler) if n is None else n)
    key = (sampler, randomize, trials, ns, tuple(sorted(geometry.items())))
    if key not in _ESTIMATES:
        _ESTIMATES[key] = mcqcl.estimate(_spec(D_EST), sampler, d=D_EST, n=list(ns),
                                         trials=trials, randomize=randomize, seed=SEED,
                                         device=dev, **geometry)
    return _ESTIMATES[key]


# ---- bounds --------------------------------------------------------------------------------
FAR_STARTS = [0, 2**32 - 7, 2**53 - 1000, 2**62]


@check("bounds")
def test_points_are_finite_and_in_the_unit_cube(dev, sampler, randomize):
    s = SAMPLERS[sampler]
    # A closed rule (trapezoid, Simpson, Boole, Clenshaw-Curtis) has nodes at x = 1: its
    # weights, not the half-open cube, make it exact. Every other point lies in [0, 1).
    closed = s.weighted and not is_random(sampler, randomize)
    starts = FAR_STARTS if s.extensible else [0]
    # One trial of a deterministic pair is all of them (test_trials_and_seeds).
    trials = range(3) if is_random(sampler, randomize) else [0]
    for d in DIMS:
        n = design_n(sampler, N_BOUNDS, d)
        assert mcqcl.points(sampler, 0, d, randomize=randomize, device=dev).shape == (0, d)
        for trial in trials:
            for start in starts:
                pts = mcqcl.points(sampler, n, d, randomize=randomize, seed=trial,
                                   trial=trial, start=start, device=dev)
                where = (d, trial, start)
                assert pts.shape == (n, d) and pts.dtype == np.float64, where
                assert np.isfinite(pts).all() and pts.min() >= 0.0, where
                assert (pts.max() <= 1.0) if closed else (pts.max() < 1.0), where


@check("refused")
def test_unavailable_randomizations_are_refused_clearly(dev, sampler, randomize):
    s = SAMPLERS[sampler]
    n = design_n(sampler, 16, 2)
    for other in RANDOMIZATIONS:
        if other not in s.randomizations:
            with pytest.raises(McqclError, match=f"{other!r} is not available for "
                               f"{sampler!r}; choose one of {', '.join(s.randomizations)}"):
                mcqcl.points(sampler, n, 2, randomize=other, device=dev)


@check("max_d", lambda s, rnd: None if s.max_d else "no dimension limit in the catalogue")
def test_dimension_limit(dev, sampler, randomize):
    s = SAMPLERS[sampler]
    n = design_n(sampler, 4, s.max_d)
    pts = mcqcl.points(sampler, n, s.max_d, randomize=randomize, seed=1, trial=1, device=dev)
    assert np.isfinite(pts).all() and pts.min() >= 0.0 and pts.max() < 1.0
    with pytest.raises(McqclError, match=f"d <= {s.max_d}, got {s.max_d + 1}"):
        mcqcl.points(sampler, n, s.max_d + 1, randomize=randomize, device=dev)
    with pytest.raises(McqclError, match=f"d <= {s.max_d}, got {s.max_d + 1}"):
        mcqcl.estimate(_spec(1) | {"a": 1.0, "u": 0.5}, sampler, d=s.max_d + 1, n=4,
                       randomize=randomize, device=dev)


# ---- start offset = continuation -------------------------------------------------------------
@check("continuation")
def test_start_offset_is_continuation(dev, sampler, randomize):
    s = SAMPLERS[sampler]
    d = 3
    if not s.extensible:
        # A fixed-size design has no continuation: its points are asked for from 0.
        n = design_n(sampler, 256, d)
        with pytest.raises(McqclError, match="start"):
            mcqcl.points(sampler, n, d, randomize=randomize, start=1, device=dev)
        return
    for base in (0, 2**33 + 5):
        full = mcqcl.points(sampler, 1024, d, randomize=randomize, seed=7, trial=3,
                            start=base, device=dev)
        for k in (1, 300, 512):
            tail = mcqcl.points(sampler, 512, d, randomize=randomize, seed=7, trial=3,
                                start=base + k, device=dev)
            np.testing.assert_array_equal(tail, full[k:k + 512], err_msg=f"{base} + {k}")


# ---- deterministic vs random ------------------------------------------------------------------
@check("trials")
def test_trials_and_seeds(dev, sampler, randomize):
    d = 3
    n = design_n(sampler, 256, d)

    def pts(seed, trial):
        return mcqcl.points(sampler, n, d, randomize=randomize, seed=seed, trial=trial,
                            device=dev)

    a = pts(1, 0)
    if not is_random(sampler, randomize):
        for seed, trial in [(1, 5), (9, 0), (123456789, 77)]:
            np.testing.assert_array_equal(pts(seed, trial), a, err_msg=f"{seed}, {trial}")
        return
    for other, what in [(pts(1, 1), "trial"), (pts(2, 0), "seed")]:
        for j in range(d):
            assert not np.array_equal(other[:, j], a[:, j]), f"same {what}: dimension {j}"


@check("uniform", _deterministic_or_fixed_order)
def test_first_point_is_uniform_over_trials(dev, sampler, randomize):
    d = 3
    n = design_n(sampler, 16, d)
    firsts = np.array([mcqcl.points(sampler, n, d, randomize=randomize, seed=5, trial=t,
                                    device=dev)[0] for t in range(128)])
    for j in range(d):
        assert stats.kstest(firsts[:, j], "uniform").pvalue > 1e-3, j


@check("unbiased", _deterministic)
def test_mean_over_trials_is_unbiased(dev, sampler, randomize):
    trials = 32
    df = _estimate(dev, sampler, randomize, trials=trials, n=[N_POINTS])
    est = df.estimate.to_numpy()
    se = est.std(ddof=1) / np.sqrt(trials)
    exact = df.exact.iloc[0]
    assert se > 0
    assert abs(est.mean() - exact) <= 4 * se, (est.mean(), exact, se)


# ---- estimate = mean of the points -------------------------------------------------------------
def _tensor_weights(sampler: str, n: int, d: int) -> np.ndarray:
    """Weights of a tensor rule's points, point i = sum_j i_j k^j (dimension 0 fastest),
    from the rule's own 1-D weights (mcqcl.catalog.quadrature)."""
    design = SAMPLERS[sampler].design(n, d)
    _, w = quadrature.RULES[sampler].sizes(design.size)
    assert len(w) == design.k and design.n == n
    out = np.ones(1)
    for _ in range(d):
        out = np.multiply.outer(w, out).ravel()   # a symmetric product: any axis order
    return out


@check("mean_of_points")
def test_estimate_equals_mean_of_points(dev, sampler, randomize):
    """The kernel's estimate at every N of the ladder against math.fsum of the NumPy
    oracle on mcqcl.points, rel 1e-14 (~45 ulp): mcq_exp is within 2 ulp of np.exp
    (test_math.py) and -cl-mad-enable may contract the exponent's sum, so each f(x_i)
    differs by a few ulp (a rule's weight, a product of d scaled 1-D weights, by d more);
    the kernel's sums are compensated and fsum is exact, and the positive integrand has
    no cancellation, so the means differ by a few ulp too."""
    s = SAMPLERS[sampler]
    trials = 2
    df = _estimate(dev, sampler, randomize, trials=trials)
    a, u = genz.broadcast_params("genz_gaussian", D_EST, _spec(D_EST)["a"],
                                 _spec(D_EST)["u"])
    used = sorted(set(df.n))
    per_trial = []
    for t in range(trials):
        rows = df[df.trial == t]
        for n in ([max(used)] if s.extensible else used):
            x = mcqcl.points(sampler, n, D_EST, randomize=randomize, seed=SEED, trial=t,
                             device=dev)
            f = genz.evaluate("genz_gaussian", x, a, u)
            for m in (used if s.extensible else [n]):
                if s.weighted:   # a rule's estimate is sum_i w_i f(x_i)
                    want = math.fsum(_tensor_weights(sampler, n, D_EST) * f)
                else:
                    want = math.fsum(f[:m]) / m
                got = rows[rows.n == m].estimate.to_numpy()
                assert len(got) >= 1 and (got == got[0]).all()
                assert got[0] == pytest.approx(want, rel=1e-14, abs=0), (m, t)
        per_trial.append(rows.sort_values(["n", "n_requested"]).estimate.to_numpy())
    if is_random(sampler, randomize):
        assert (per_trial[0] != per_trial[1]).all()
    else:
        np.testing.assert_array_equal(per_trial[0], per_trial[1])


# ---- lane and slice identity ------------------------------------------------------------------
@check("lanes")
def test_lane_identity(dev, sampler, randomize):
    base = _estimate(dev, sampler, randomize).estimate.to_numpy()
    assert engine.DEFAULT_LANES > 1
    for geometry in [{"lanes": 1}, {"lanes": 4, "local_size": 4}]:
        other = _estimate(dev, sampler, randomize, **geometry).estimate.to_numpy()
        np.testing.assert_array_equal(base, other, err_msg=str(geometry))


@check("slices")
def test_slice_identity(dev, sampler, randomize):
    base = _estimate(dev, sampler, randomize).estimate.to_numpy()
    for geometry in [{"max_blocks_per_launch": 1}, {"max_blocks_per_launch": 4},
                     {"local_size": None}]:
        other = _estimate(dev, sampler, randomize, **geometry).estimate.to_numpy()
        np.testing.assert_array_equal(base, other, err_msg=str(geometry))


# ---- stream = direct formula --------------------------------------------------------------
_PROBE = """
__kernel void mcq_stream_probe(const ulong first_block, const uint steps, const uint trial,
                               const ulong seed, const ulong set_n, const ulong strata_k,
                               __global const ulong *table, __global double *out,
                               __global double *weights)
{
    mcq_ctx ctx;
    ctx.seed = seed; ctx.trial = trial; ctx.d = MCQ_D; ctx.n = set_n; ctx.k = strata_k;
    ctx.table = table;
    const mcq_ulong i0 = (first_block + MCQ_LANE_IOTA) << MCQ_LOG2_BLOCK;
    mcq_stream st;
    mcq_stream_begin(&st, i0, &ctx);
    for (uint k = 0; k < steps; ++k) {
        mcq_real x[MCQ_D];
        mcq_stream_point(&st, i0 + k, x, &ctx);
        double xl[MCQ_W];
        for (uint j = 0; j < MCQ_D; ++j) {
#if MCQ_W == 1
            xl[0] = x[j];
#else
            MCQ_CAT(vstore, MCQ_W)(x[j], 0, xl);
#endif
            for (uint l = 0; l < MCQ_W; ++l) out[((size_t)l * steps + k) * MCQ_D + j] = xl[l];
        }
#ifdef MCQ_SAMPLER_WEIGHTED
#if MCQ_W == 1
        xl[0] = mcq_stream_weight(&st);
#else
        MCQ_CAT(vstore, MCQ_W)(mcq_stream_weight(&st), 0, xl);
#endif
        for (uint l = 0; l < MCQ_W; ++l) weights[(size_t)l * steps + k] = xl[l];
#endif
        mcq_stream_next(&st, k + 1, &ctx);
    }
}
"""


def stream(dev, sampler, randomize, d, lanes, first_block, seed, trial, design=None):
    """The estimate kernel's stream over blocks first_block .. + lanes - 1, as the
    estimator walks it: points (lanes, 2^12, d) and weights (lanes, 2^12)."""
    s = SAMPLERS[sampler]
    variant = codegen.Variant("estimate", sampler, randomize, d, lanes)
    seen: set = set()
    src = "".join(f"#define {a} {b}\n" for a, b in variant.defines().items())
    src += codegen.sampler_text(sampler, randomize, seen) + _PROBE
    prg = dev.program(("test_conformance_stream", variant, codegen.kernels_version()), src,
                      codegen.BUILD_OPTIONS)
    mf = cl.mem_flags
    if design is not None and design.table is not None:
        table = design.table
    else:
        table = s.table(d) if s.table is not None else np.zeros(1, dtype=np.uint64)
    tb = cl.Buffer(dev.context, mf.READ_ONLY | mf.COPY_HOST_PTR,
                   hostbuf=np.ascontiguousarray(table, dtype=np.uint64))
    ob = cl.Buffer(dev.context, mf.WRITE_ONLY, size=lanes * BLOCK * d * 8)
    wb = cl.Buffer(dev.context, mf.WRITE_ONLY, size=lanes * BLOCK * 8)
    cl.Kernel(prg, "mcq_stream_probe")(
        dev.queue, (1,), (1,), np.uint64(first_block), np.uint32(BLOCK), np.uint32(trial),
        np.uint64(seed), np.uint64(design.n if design else 0),
        np.uint64(design.k if design else 0), tb, ob, wb)
    out = np.empty((lanes, BLOCK, d))
    w = np.empty((lanes, BLOCK))
    cl.enqueue_copy(dev.queue, out, ob)
    cl.enqueue_copy(dev.queue, w, wb)
    return out, w


# Block 0, an odd block, blocks that straddle 2^32 and 2^53 (where streams change
# arithmetic), and far beyond; vector lanes straddle the boundaries themselves (lane l
# walks block first_block + l), the odd and the far blocks are left to the scalar stream.
FAR_BLOCKS = [0, 77, (2**32 >> 12) - 1, (2**53 >> 12) - 2, (2**60 >> 12) + 7]
WIDE_BLOCKS = [0, (2**32 >> 12) - 1, (2**53 >> 12) - 2]
MAX_DESIGN_POINTS = 1 << 20


@check("stream")
@pytest.mark.parametrize("d,lanes", [(3, 1), (8, 16), (40, 2)])
def test_stream_equals_direct_formula(dev, sampler, randomize, d, lanes):
    s = SAMPLERS[sampler]
    seed, trial = 11, 3
    if s.extensible:
        for first_block in FAR_BLOCKS if lanes == 1 else WIDE_BLOCKS:
            got, _ = stream(dev, sampler, randomize, d, lanes, first_block, seed, trial)
            ref = mcqcl.points(sampler, lanes * BLOCK, d, randomize=randomize, seed=seed,
                               trial=trial, start=first_block * BLOCK, device=dev)
            np.testing.assert_array_equal(got.reshape(-1, d), ref,
                                          err_msg=f"blocks from {first_block}")
        return
    if s.weighted and 2**d > MAX_DESIGN_POINTS:
        pytest.skip(f"a tensor rule has >= 2 nodes per axis: >= 2^{d} points at d = {d}")
    design = s.design(lanes * BLOCK // 2, d)
    if design.n > MAX_DESIGN_POINTS:
        pytest.skip(f"the smallest {sampler} grid at d = {d} has {design.n} points")
    ref = mcqcl.points(sampler, design.n, d, randomize=randomize, seed=seed, trial=trial,
                       device=dev)
    if s.weighted:
        # The weight of point i: the product over j of the design table's scaled weights
        # k w[i_j], in the kernel's order (j ascending), so the same roundings.
        scaled = design.table[design.k:].view(np.float64)
        digits = (np.arange(design.n)[:, None] // design.k ** np.arange(d)) % design.k
        wref = np.ones(design.n)
        for j in range(d):
            wref = wref * scaled[digits[:, j]]
    blocks = -(-design.n // BLOCK)
    for first_block in sorted({0, max(0, blocks - lanes)}):
        got, w = stream(dev, sampler, randomize, d, lanes, first_block, seed, trial, design)
        lo = first_block * BLOCK
        hi = min(design.n, lo + lanes * BLOCK)
        np.testing.assert_array_equal(got.reshape(-1, d)[:hi - lo], ref[lo:hi],
                                      err_msg=f"blocks from {first_block}")
        if s.weighted:
            np.testing.assert_array_equal(w.reshape(-1)[:hi - lo], wref[lo:hi])


# ---- pinned arrays ----------------------------------------------------------------------------
TESTS = Path(__file__).resolve().parent
PINNED = {
    ("sobol", "none"): "test_points.py::test_sobol_equals_scipy",
    ("halton", "none"): "test_points.py::test_halton_equals_scipy",
    ("halton", "faure"): "test_samplers.py::test_halton_faure_equals_formula",
    ("hammersley", "none"): "test_samplers.py::test_hammersley_equals_formula",
    ("hammersley", "faure"): "test_samplers.py::test_hammersley_faure_equals_formula",
    ("lattice", "none"): "test_samplers.py::test_lattice_equals_formula",
    ("kronecker", "none"): "test_samplers.py::test_kronecker_equals_formula",
    # every tensor rule, parametrized over the catalogue's weighted samplers
    **{(name, "none"): "test_quadrature.py::test_points_are_the_tensor_grid_of_the_nodes"
       for name, s in SAMPLERS.items() if s.weighted},
}
"""The test that pins each deterministic pair's points to an exact oracle (scipy.stats.qmc
or a formula in exact arithmetic), bit for bit."""


@functools.cache
def _test_functions(module: str) -> frozenset:
    tree = ast.parse((TESTS / module).read_text())
    return frozenset(node.name for node in tree.body if isinstance(node, ast.FunctionDef))


@check("pinned", lambda s, rnd: "random: no fixed array to pin"
       if is_random(s.name, rnd) else None)
def test_deterministic_points_are_pinned(sampler, randomize):
    assert (sampler, randomize) in PINNED, (
        f"{sampler}/{randomize} gives the same points every trial, but no test pins them "
        f"to an exact oracle: add one and name it in PINNED")
    module, func = PINNED[sampler, randomize].split("::")
    assert func in _test_functions(module), PINNED[sampler, randomize]


# ---- coverage ---------------------------------------------------------------------------------
CORE = ["bounds", "continuation", "trials", "mean_of_points", "lanes", "slices", "stream"]


def test_every_sampler_is_covered():
    """Every catalogue pair is in every check's parametrization, and no sampler is skipped
    by a core check for all of its pairs (a check that should run on it does not)."""
    assert set(PAIRS) == {(n, r) for n, s in SAMPLERS.items() for r in s.randomizations}
    assert set(CORE) <= set(CHECKS)
    for check_name, params in CHECKS.items():
        assert [p.values for p in params] == PAIRS, check_name
        runs = {p.values[0] for p in params if not p.marks}
        if check_name in CORE:
            assert runs == set(SAMPLERS), (check_name, set(SAMPLERS) - runs)
    used = {r for s in SAMPLERS.values() for r in s.randomizations}
    assert used == set(RANDOMIZATIONS), set(RANDOMIZATIONS) - used
    assert set(PINNED) <= set(PAIRS), set(PINNED) - set(PAIRS)
