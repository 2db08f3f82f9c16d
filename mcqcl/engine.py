"""Fused launches: points, and per-trial estimates over a whole N ladder.

Data flow: a resolved (sampler, randomize, integrand, d) and the N values -> one pass
per distinct pass length (extensible samplers: one pass to N_max) -> per-block
compensated sums from the device -> a fixed binary tree of double-double additions on
the host -> estimates. The tree is fixed by the block size alone, so the numbers are
bit-identical whatever the lane width, work-group size or launch slicing. A pass can
also be computed in pieces elsewhere (:func:`run_blocks`: trial ranges, aligned ranges of
2^q blocks, each a node of that tree) and merged exactly (:func:`merge_slices`); the
Dask executor does that for cells too big for one work unit.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from . import codegen
from .catalog import weights
from .codegen import LOG2_BLOCK
from .device import Device, require_fp64
from .errors import McqclBuildError, McqclError
from .catalog.registry import SAMPLERS, Integrand

BLOCK = 1 << LOG2_BLOCK
DEFAULT_LANES = 16
"""Lanes per work-item (doubleN). On PoCL with AVX-512, 16 lanes beat 8 for every
sampler (1.1-1.7x): twice the independent work per instruction stream hides the latency
of the exp and hash chains, and 32-bit hashes fill whole registers."""


# ---- double-double tree ------------------------------------------------------------
def _two_sum(a, b):
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _dd_add(x, y):
    """Add double-double arrays (..., 2): error ~ 2^-104 relative, deterministic.

    An infinite sum makes the error term inf - inf = NaN; the callers keep the inf (see
    run_blocks and merge_slices), so numpy's warning about it is silenced here."""
    with np.errstate(invalid="ignore"):
        return _dd_add_(x, y)


def _dd_add_(x, y):
    s, e = _two_sum(x[..., 0], y[..., 0])
    e = e + (x[..., 1] + y[..., 1])
    hi = s + e
    lo = e - (hi - s)
    # An infinite sum (a singular integrand hit exactly) has no error term: keep it inf
    # instead of letting inf - inf turn it into NaN.
    inf = np.isinf(s)
    hi = np.where(inf, s, hi)
    lo = np.where(inf, 0.0, lo)
    return np.stack([hi, lo], axis=-1)


def _combine(x, y, max_rows):
    """A level of the tree: double-double sums, and the maximum in ``max_rows`` (the
    weight diagnostics' max channel, whose compensation is 0)."""
    out = _dd_add(x, y)
    if max_rows is not None:
        out[max_rows] = np.stack([np.fmax(x[max_rows, ..., 0], y[max_rows, ..., 0]),
                                  np.zeros_like(x[max_rows, ..., 0])], axis=-1)
    return out


def max_rows_of(rows: int, channels: int, integrand: Integrand) -> np.ndarray | None:
    """Rows t * channels + q that combine by max (None: every row is a sum)."""
    if not integrand.weight_diag:
        return None
    return np.arange(rows) % channels == channels - 1


def tree_levels(pairs: np.ndarray, max_rows: np.ndarray | None = None) -> list[np.ndarray]:
    """Levels of the pairwise tree over the block axis of ``pairs`` (T, nb, 2).

    nb is padded with zero blocks to a power of two; levels[p][:, k] is the sum of
    blocks [k 2^p, (k + 1) 2^p) (their maximum in ``max_rows``: the weights are >= 0, so
    a zero block changes no maximum).
    """
    t, nb, _ = pairs.shape
    size = 1 << max(0, (nb - 1).bit_length())
    if size != nb:
        pairs = np.concatenate([pairs, np.zeros((t, size - nb, 2))], axis=1)
    levels = [pairs]
    while pairs.shape[1] > 1:
        pairs = _combine(pairs[:, 0::2], pairs[:, 1::2], max_rows)
        levels.append(pairs)
    return levels


# ---- launches -------------------------------------------------------------------------
@dataclass
class PassResult:
    """Sums of f over the first N points, per trial, for the N a pass can report."""

    sums: dict[int, np.ndarray]   # N -> (trials,) float64
    seconds: float                # wall time of the pass (all trials)
    n_total: int
    tails: dict | None = None     # weight diagnostics: N -> per trial the largest weights
    residuals: dict | None = None  # N -> what sums misses (merge_slices), with tails


def table_buffer(dev: Device, sampler: str, d: int, design_table=None) -> cl.Buffer:
    s = SAMPLERS[sampler]
    if design_table is not None:
        host = design_table
    elif s.table is not None:
        host = s.table(d)
    else:
        host = np.zeros(1, dtype=np.uint64)
    return cl.Buffer(dev.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                     hostbuf=np.ascontiguousarray(host, dtype=np.uint64))


STACK_BUDGET = 4 << 20
"""Bytes of a work-item's private state mcqcl allows itself: PoCL's CPU device keeps it on
the stack of the thread that runs the work-group (8 MiB by default here), and a sampler
stream holds per-dimension state for every lane (Owen-scrambled Sobol: ~24 bytes per
lane and ~170 per dimension). Beyond it the process dies with SIGSEGV (seen at d = 18000,
16 lanes), so wide points take fewer lanes; results do not depend on the lane count."""


def lanes_for(d: int, lanes: int) -> int:
    """The lane count (a power of two <= ``lanes``) whose stream state fits
    :data:`STACK_BUDGET` at point dimension d."""
    while lanes > 1 and d * (32 * lanes + 200) > STACK_BUDGET:
        lanes //= 2
    return lanes


def _estimate_program(dev: Device, sampler: str, randomize: str, integrand: Integrand,
                      d: int, lanes: int):
    lanes = lanes_for(d, lanes)
    variant = codegen.estimate_variant(sampler, randomize, integrand, d, lanes)
    try:
        return dev.program(variant.key(), variant.source, codegen.BUILD_OPTIONS), lanes
    except McqclBuildError as exc:
        if integrand.expr is None and integrand.code is None:
            raise
        if lanes != 1:
            # A user expression may not be valid over vector lanes (e.g. a ?: on
            # scalars); a scalar build is slower but takes any expression.
            try:
                return _estimate_program(dev, sampler, randomize, integrand, d, 1)
            except McqclBuildError:
                pass
        if integrand.code is not None:
            raise McqclBuildError(
                f"the generated code of integrand {integrand.name!r} with estimator "
                f"{integrand.estimator!r} does not compile as OpenCL C: check the "
                f"raw OpenCL C it was given (the 'opencl' of the integrand or of the "
                f"estimator's g, map or density); the compiler says:\n{exc}") from None
        # (an expression is generated from its parse tree and compiles; this is the
        # trusted raw 'opencl' text)
        raise McqclBuildError(
            f"integrand code {integrand.expr!r} does not compile as OpenCL C "
            f"(use x[0] .. x[{d - 1}], d, and OpenCL math functions):\n{exc}") from None


def program_key(sampler: str, randomize: str, integrand: Integrand, d: int, *,
                lanes: int = DEFAULT_LANES, local_size: int | None = 1) -> tuple:
    """What identifies one built and first-launched estimation program: its structural
    variant (numbers such as N, seeds and integrand parameters are kernel arguments, so
    cells that differ only in them share it) and the work-group size of its launches."""
    variant = codegen.estimate_variant(sampler, randomize, integrand, d, lanes_for(d, lanes))
    return variant.key() + (local_size,)


def prepare(dev: Device, sampler: str, randomize: str, integrand: Integrand, d: int, *,
            lanes: int = DEFAULT_LANES, local_size: int | None = 1) -> float:
    """Build the estimation program of a variant and launch it once on one point, so
    that no timed pass pays for compilation (PoCL compiles the work-group function at a
    kernel's first enqueue, for each work-group size, which can cost more than the build
    itself). Returns the seconds the build and first launch took when they were done in
    this process (the same value on every later call: a cell is charged its program's
    build even when another cell built it first). Build errors raise
    :class:`~mcqcl.errors.McqclBuildError` here, before anything runs."""
    key = program_key(sampler, randomize, integrand, d, lanes=lanes, local_size=local_size)
    done = dev.build_seconds.get(key)
    if done is not None:
        return done
    require_fp64(dev)
    check_chain_sampler(sampler, randomize, integrand)
    t0 = time.perf_counter()
    prg, used_lanes = _estimate_program(dev, sampler, randomize, integrand, d, lanes)
    if integrand.chain is not None:
        _chain_blocks(dev, prg, used_lanes, integrand, 1, 1, 0, 0, 0, 0)
        seconds = time.perf_counter() - t0
        dev.build_seconds[key] = seconds
        dev.build_lanes[key] = used_lanes
        return seconds
    s = SAMPLERS[sampler]
    # A valid design for the launch (a stratified or tensor sampler reads its table and
    # strata count), of which only point 0 is evaluated.
    k, table = 0, None
    if s.grid:
        design = s.design(1, d)
        k, table = design.k, design.table
    _sum_blocks(dev, prg, used_lanes, sampler, integrand, d, 1, 1, 0, 0, 0, k, table, 0,
                1, local_size)
    if integrand.weight_diag:
        _first_launch_diagnostics(dev, prg, local_size)
    seconds = time.perf_counter() - t0
    dev.build_seconds[key] = seconds
    dev.build_lanes[key] = used_lanes
    return seconds


def _first_launch_diagnostics(dev: Device, prg, local_size: int | None) -> None:
    """Launch the weight diagnostics' two kernels once on nothing, at the work-group sizes
    of their real launches, so that PoCL compiles their work-group functions here (inside
    the program's build_seconds) and not in the first cell that needs the tails (0.3-0.4 s
    of compile no column counted). mcq_weights with no work-items to do; mcq_wtau on one
    sub-block of one trial."""
    group = _work_group(dev, local_size)
    ctx, queue = dev.context, dev.queue

    def one(dtype):   # a buffer of one element, 1 (mcq_wtau: one sub-block, M = 1)
        return cl.Buffer(ctx, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
                         hostbuf=np.ones(1, dtype=dtype))

    u32, u64, f64 = np.uint32, np.uint64, np.float64
    g = 1 if group is None else group
    _kernel(prg, "mcq_weights")(   # n_groups = 0: every work-item returns at once
        queue, (g,), None if group is None else (group,), np.uint64(1), np.uint32(0),
        np.uint64(0), np.uint64(0), np.uint32(0), one(u64), one(f64), one(u32), one(u64),
        one(f64))
    _kernel(prg, "mcq_wtau")(
        queue, (1, 1), None if group is None else (1, 1), np.uint32(1), np.uint32(1),
        np.uint32(1), one(u32), one(u32), one(f64), one(f64), one(f64), one(u32), one(u32),
        one(f64), one(f64), one(u32), one(f64), one(f64))
    queue.finish()


def _work_group(dev: Device, local_size: int | None) -> int | None:
    """The work-group size of the estimator's launches: ``local_size``, and 1 where it
    is None on a CPU device. A CPU runtime's own choice can put thousands of work-items
    in a group, and PoCL keeps every work-item's private memory (the sampler streams'
    tables, up to a few hundred KiB) on the stack of the thread that runs the group: it
    overflows. A work-item runs for ~0.1 ms, so one per group costs nothing."""
    if local_size is None and dev.device.type & cl.device_type.CPU:
        return 1
    return local_size


@dataclass
class BlockSlice:
    """Per-trial partial sums of one aligned slice of a pass's blocks.

    The slice covers blocks [block_first, block_first + 2^log2_blocks) of a pass of
    ``n_total`` points (blocks past the pass's end count as zero), so ``root`` is the
    node of the pass's fixed block tree at level ``log2_blocks``, bit for bit. The slice
    at block 0 also carries the tree's left edge (``edge[p]``: blocks [0, 2^p),
    p = 0 .. log2_blocks) and block 0's prefix record, which give the N ladder.
    Slices of one pass merge exactly with :func:`merge_slices`.
    """

    n_total: int
    block_first: int
    log2_blocks: int
    trial_first: int
    root: np.ndarray                  # (rows, 2) double-double, rows = trials x channels
    edge: list[np.ndarray] | None     # block 0 only: log2_blocks + 1 arrays (rows, 2)
    prefix: np.ndarray | None         # block 0 only: (rows, LOG2_BLOCK, 2)
    seconds: float
    channels: int = 1                 # row t * channels + q: channel q of trial t
    tails: dict | None = None
    """Weight diagnostics: N -> per trial (a list) the largest weights among this
    slice's samples below N, descending, at most :func:`mcqcl.catalog.weights.tail_count` (N)."""
    trace: np.ndarray | None = None
    """Metropolis chains: g at this slice's samples, (trials, samples), in chain order."""

    @property
    def trials(self) -> int:
        return self.root.shape[0] // self.channels


def pass_blocks(n_total: int) -> int:
    """Blocks of a pass of n_total points."""
    return -(-n_total // BLOCK)


def pass_log2_tree(n_total: int) -> int:
    """Levels of a pass's block tree: the blocks padded to 2^levels."""
    return max(0, (pass_blocks(n_total) - 1).bit_length())


def run_blocks(dev: Device, sampler: str, randomize: str, integrand: Integrand, d: int,
               n_total: int, trials: int, seed: int, *, block_first: int = 0,
               log2_blocks: int | None = None, strata_k: int = 0, design_table=None,
               trial_first: int = 0, lanes: int = DEFAULT_LANES,
               max_blocks_per_launch: int = 1 << 14,
               local_size: int | None = 1, progress=None,
               tail_powers: bool = True, tail_ns=None) -> BlockSlice:
    """The block-tree node over blocks [block_first, block_first + 2^log2_blocks) of a
    pass of ``n_total`` points, for trials [trial_first, trial_first + trials).

    ``log2_blocks`` None is the whole pass (the tree's root). ``block_first`` must be a
    multiple of 2^log2_blocks and inside the pass. The sums depend only on the blocks,
    never on the launch geometry. ``progress``, when given, is called after each launch
    with the samples (points x trials) it evaluated, for a progress bar within a pass.
    An integrand with weight diagnostics also gets the slice's largest weights at
    n_total and (``tail_powers``) every power of two below, or at the N in ``tail_ns``
    only (those a caller will report: each N costs its own selection of sub-blocks).
    """
    require_fp64(dev)
    if n_total < 1:
        raise McqclError(f"n must be >= 1, got {n_total}")
    if max_blocks_per_launch < 1 or max_blocks_per_launch & (max_blocks_per_launch - 1):
        raise ValueError("max_blocks_per_launch must be a power of two")
    nb_total = pass_blocks(n_total)
    q = pass_log2_tree(n_total) if log2_blocks is None else int(log2_blocks)
    # A slice wider than the tree would add zero levels the pass's tree does not have.
    if not 0 <= q <= pass_log2_tree(n_total) or block_first % (1 << q) or not (
            0 <= block_first < nb_total):
        raise ValueError(f"blocks [{block_first}, +2^{q}) are not an aligned slice of the "
                         f"{nb_total} blocks' tree")
    prepare(dev, sampler, randomize, integrand, d, lanes=lanes, local_size=local_size)
    # The lanes the prepared program has (a user expression that does not compile over
    # vector lanes falls back to a scalar build once, not at every pass).
    lanes = dev.build_lanes[program_key(sampler, randomize, integrand, d, lanes=lanes,
                                        local_size=local_size)]
    prg, lanes = _estimate_program(dev, sampler, randomize, integrand, d, lanes)
    if integrand.chain is not None:
        return _chain_blocks(dev, prg, lanes, integrand, n_total, trials, seed,
                             block_first, q, trial_first, progress)
    return _sum_blocks(dev, prg, lanes, sampler, integrand, d, n_total, trials, seed,
                       block_first, q, strata_k, design_table, trial_first,
                       max_blocks_per_launch, local_size, progress, tail_powers, tail_ns)


_KERNELS = threading.local()


def _kernel(prg, name: str) -> cl.Kernel:
    """The kernel ``name`` of ``prg``, one object per thread (a new one costs ~1 ms: it
    looks up its argument setter in PyOpenCL's cache on disk; a kernel's arguments are
    its object's state, so threads do not share it). PyOpenCL keeps no reference to the
    arguments; a runtime may hold the last call's buffers until the next call."""
    cache = getattr(_KERNELS, "cache", None)
    if cache is None:
        cache = _KERNELS.cache = {}
    key = (id(prg), name)
    hit = cache.get(key)
    if hit is None or hit[0] is not prg:
        hit = cache[key] = (prg, cl.Kernel(prg, name))
    return hit[1]


def _sum_blocks(dev: Device, prg, lanes: int, sampler: str, integrand: Integrand, d: int,
                n_total: int, trials: int, seed: int, block_first: int, q: int,
                strata_k: int, design_table, trial_first: int, max_blocks_per_launch: int,
                local_size: int | None, progress=None,
                tail_powers: bool = True, tail_ns=None) -> BlockSlice:
    nb_total = pass_blocks(n_total)
    size = 1 << q
    K = integrand.total_channels
    diag = integrand.weight_diag
    tail_at = _tail_ns(n_total, tail_powers, tail_ns) if diag else []
    log2_sub = weights.log2_sub_block(n_total, tail_at) if diag else 0
    subs_per_block = BLOCK >> log2_sub
    kernel = _kernel(prg, "mcq_estimate")
    group = _work_group(dev, local_size)
    ctx, queue = dev.context, dev.queue
    mf = cl.mem_flags
    table = table_buffer(dev, sampler, d, design_table)
    params = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                       hostbuf=np.ascontiguousarray(integrand.params, dtype=np.float64))
    # Launches of m aligned blocks; m divides the slice, so each launch is a subtree.
    m = min(max_blocks_per_launch, size)
    block_end = min(block_first + size, nb_total)
    launches = range(block_first, block_end, m)
    # Bound the partials buffer: trials per launch x blocks per launch <= 2^20.
    trials_per_launch = max(1, min(trials, (1 << 20) // (m * K)))
    n_blocks = block_end - block_first
    if diag:   # and the slice's sub-block maxima: at most 2^23 doubles per trial chunk
        trials_per_launch = max(1, min(trials_per_launch,
                                       (1 << 23) // (n_blocks * subs_per_block)))
    at_zero = block_first == 0
    # Rows t * K + q (trial t, channel q), as the kernel writes them.
    prefix_host = np.zeros((trials * K, LOG2_BLOCK, 2)) if at_zero else None
    roots = np.zeros((trials * K, size // m, 2))
    # The two largest weights of every sub-block stay on the device, in the kernel's
    # layout: (trial, sub-block in its block, block of the slice); sub-block j of the
    # slice is [:, j % spb, j // spb]. For an N with more than M sub-blocks below it,
    # mcq_wtau finds the cutoff there and returns the few sub-blocks above it; the host
    # reads the maxima only for an N with fewer (every weight may count).
    S = 1 << log2_sub
    sub_first, n_sub = block_first * subs_per_block, n_blocks * subs_per_block
    below = {n: min(n // S - sub_first, n_sub) for n in tail_at if n > sub_first * S}
    cut_ns = [n for n, f in below.items() if f > weights.tail_count(n)]
    submax_host = (np.empty((2, trials, subs_per_block, n_blocks))
                   if any(0 < f <= weights.tail_count(n) for n, f in below.items()) else None)
    if cut_ns:
        fulls = np.array([below[n] for n in cut_ns], dtype=np.uint32)
        ms = np.array([weights.tail_count(n) for n in cut_ns], dtype=np.uint32)
        cap, nq = int(ms.max()), len(cut_ns)
        cut = {"tau": np.empty((trials, nq)), "count": np.empty((trials, nq), np.uint32),
               "sub": np.empty((trials, nq, cap), np.uint32),
               "max": np.empty((trials, nq, cap))}
        wtau = _kernel(prg, "mcq_wtau")
        fulls_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=fulls)
        ms_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=ms)
    look = 0.0   # seconds of the cutoffs' search (not the estimate's)
    first_levels = None
    t0 = time.perf_counter()
    for tf in range(0, trials, trials_per_launch):
        nt = min(trials_per_launch, trials - tf)
        rows = slice(tf * K, (tf + nt) * K)
        partials = cl.Buffer(ctx, mf.WRITE_ONLY, size=nt * K * m * 16)
        prefix = cl.Buffer(ctx, mf.WRITE_ONLY, size=nt * K * LOG2_BLOCK * 16)
        rows_max = max_rows_of(nt * K, K, integrand)
        if diag:
            submax = [cl.Buffer(ctx, mf.READ_WRITE, size=nt * n_blocks * subs_per_block * 8)
                      for _ in range(2)]
        for li, b0 in enumerate(launches):
            nb = min(m, nb_total - b0)
            gx = -(-nb // lanes)
            gsize = (gx, nt)
            lsize = None if group is None else (group, 1)
            if lsize is not None:
                gsize = (-(-gx // group) * group, nt)
            kernel(queue, gsize, lsize, np.uint64(n_total), np.uint64(b0), np.uint32(nb),
                   np.uint32(trial_first + tf), np.uint64(seed), np.uint64(strata_k),
                   table, params, partials, prefix,
                   *((np.uint32(log2_sub), np.uint32(n_blocks), np.uint32(b0 - block_first),
                      *submax) if diag else ()))
            host = np.empty((nt * K, nb, 2))
            cl.enqueue_copy(queue, host, partials)   # blocking: the launch is done
            if progress is not None:
                progress(nt * min(nb * BLOCK, n_total - b0 * BLOCK))
            if b0 == 0:
                cl.enqueue_copy(queue, prefix_host[rows], prefix)
                pre = prefix_host[rows]
                pre[..., 1] = np.where(np.isinf(pre[..., 0]), 0.0, pre[..., 1])
            # A block that met +-inf has compensation inf - inf = NaN: the sum is the inf.
            host[..., 1] = np.where(np.isinf(host[..., 0]), 0.0, host[..., 1])
            levels = tree_levels(host if nb == m else np.concatenate(
                [host, np.zeros((nt * K, m - nb, 2))], axis=1), rows_max)
            roots[rows, li] = levels[-1][:, 0]
            if b0 == 0:
                if first_levels is None:
                    first_levels = [np.zeros((trials * K, 2)) for _ in levels]
                for lv, full in zip(levels, first_levels):
                    full[rows] = lv[:, 0]
        if diag:
            t1 = time.perf_counter()
            if submax_host is not None:
                for which, buf in enumerate(submax):
                    cl.enqueue_copy(queue, submax_host[which, tf:tf + nt], buf)
            if cut_ns:
                outs = {k: cl.Buffer(ctx, mf.READ_WRITE, size=nt * v[0].nbytes)
                        for k, v in cut.items()}
                scratch = [cl.Buffer(ctx, mf.READ_WRITE, size=nt * nq * cap * size)
                           for size in (8, 4, 8, 8)]
                wtau(queue, (nq, nt), None if group is None else (1, 1),
                     np.uint32(subs_per_block), np.uint32(n_blocks), np.uint32(cap),
                     fulls_buf, ms_buf, *submax, outs["tau"], outs["count"], outs["sub"],
                     outs["max"], *scratch)
                for k, buf in outs.items():
                    cl.enqueue_copy(queue, cut[k][tf:tf + nt], buf)
            look += time.perf_counter() - t1
    queue.finish()
    # The estimator's time: the diagnostics' second look at the largest weights (below)
    # is not the estimate's cost (it is benchmarks/bench_weights.py's).
    seconds = time.perf_counter() - t0 - look
    tails = None
    if diag:
        cuts = {n: tuple(cut[k][:, i] for k in ("tau", "count", "sub", "max"))
                for i, n in enumerate(cut_ns)}
        tails = _weight_tails(dev, prg, lanes, group, n_total, trial_first, seed, strata_k,
                              table, params, log2_sub, sub_first, n_sub, trials, submax_host,
                              list(below), cuts)
    # launch roots (zero past the pass) up to the slice root
    upper = tree_levels(roots, max_rows_of(trials * K, K, integrand))
    edge = None
    if at_zero:
        edge = first_levels + [lv[:, 0] for lv in upper[1:]]
    return BlockSlice(n_total, block_first, q, trial_first, upper[-1][:, 0], edge,
                      prefix_host, seconds, K, tails)


def check_chain_sampler(sampler: str, randomize: str, integrand: Integrand) -> None:
    """Metropolis chains draw their steps from the ``random`` sampler's Philox streams
    (the state is sequential; a QMC sequence driving a chain is another method)."""
    if integrand.chain is not None and (sampler, randomize) != ("random", "none"):
        raise McqclError(f"sampler: estimator {integrand.estimator} runs Metropolis chains "
                         f"on the random sampler's streams; use sampler random (randomize "
                         f"none), got {sampler}/{randomize}")


def _chain_blocks(dev: Device, prg, lanes: int, integrand: Integrand, n_total: int,
                  trials: int, seed: int, block_first: int, q: int, trial_first: int,
                  progress=None) -> BlockSlice:
    """The block-tree node of blocks [block_first, +2^q) of ``trials`` Metropolis chains
    of n_total samples (kernels/metropolis.cl, one chain per lane): the same partials
    and prefix rows as :func:`_sum_blocks`, so :func:`merge_slices` gives the N ladder,
    and the trace of g over the slice's samples. One launch: a chain runs from its
    start (burn-in included) to the slice's end, recording only the slice."""
    chain = integrand.chain
    K = integrand.channels
    nb_total = pass_blocks(n_total)
    size = 1 << q
    nb = min(block_first + size, nb_total) - block_first
    span = nb * BLOCK
    groups = -(-trials // lanes)
    ctx, queue, mf = dev.context, dev.queue, cl.mem_flags
    params = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                       hostbuf=np.ascontiguousarray(integrand.params, dtype=np.float64))
    partials = cl.Buffer(ctx, mf.WRITE_ONLY, size=trials * K * nb * 16)
    prefix = cl.Buffer(ctx, mf.WRITE_ONLY, size=trials * K * LOG2_BLOCK * 16)
    trace = cl.Buffer(ctx, mf.WRITE_ONLY, size=groups * lanes * span * 8 if chain.trace else 8)
    bad = cl.Buffer(ctx, mf.WRITE_ONLY, size=trials * 8)
    t0 = time.perf_counter()
    _kernel(prg, "mcq_metropolis")(
        queue, (groups,), (1,), np.uint64(n_total), np.uint64(chain.burn_in),
        np.uint32(chain.thin), np.uint64(block_first), np.uint32(nb), np.uint32(trial_first),
        np.uint32(trials), np.uint64(seed), np.uint32(chain.trace), params, partials, prefix,
        trace, bad)
    host = np.empty((trials * K, nb, 2))
    cl.enqueue_copy(queue, host, partials)
    seconds = time.perf_counter() - t0
    nbad = np.empty(trials)
    cl.enqueue_copy(queue, nbad, bad)
    if (nbad > 0).any():
        t = int(np.argmax(nbad > 0))
        raise McqclError(
            f"{chain.path}.target: the density is negative or not finite at "
            f"{int(nbad[t])} point(s) the chain of trial {trial_first + t} evaluated (or "
            f"not positive at its start); a target density must be >= 0 and finite on the "
            f"domain, and > 0 at the start")
    if progress is not None:
        progress(trials * min(span, n_total - block_first * BLOCK))
    at_zero = block_first == 0
    prefix_host = None
    if at_zero:
        prefix_host = np.empty((trials * K, LOG2_BLOCK, 2))
        cl.enqueue_copy(queue, prefix_host, prefix)
        prefix_host[..., 1] = np.where(np.isinf(prefix_host[..., 0]), 0.0, prefix_host[..., 1])
    host[..., 1] = np.where(np.isinf(host[..., 0]), 0.0, host[..., 1])
    if nb < size:
        host = np.concatenate([host, np.zeros((trials * K, size - nb, 2))], axis=1)
    levels = tree_levels(host)
    edge = [lv[:, 0] for lv in levels] if at_zero else None
    g_trace = None
    if chain.trace:
        raw = np.empty((groups, span, lanes))
        cl.enqueue_copy(queue, raw, trace)
        used = min(span, n_total - block_first * BLOCK)
        g_trace = raw.transpose(0, 2, 1).reshape(groups * lanes, span)[:trials, :used]
    return BlockSlice(n_total, block_first, q, trial_first, levels[-1][:, 0], edge,
                      prefix_host, seconds, K, None, g_trace)


def _tail_ns(n_total: int, powers: bool, wanted) -> list[int]:
    """The N of a pass that get the largest weights: n_total and the powers of two below
    it (``powers``), those in ``wanted`` if given."""
    ns = {n_total} | ({1 << p for p in range(64) if (1 << p) < n_total} if powers else set())
    if wanted is not None:
        ns &= {int(n) for n in wanted}
    return sorted(ns)


def _weight_tails(dev, prg, lanes, group, n_total, trial_first, seed, strata_k, table,
                  params, log2_sub, sub_first, n_sub, trials, submax, ns: list[int],
                  cuts: dict) -> dict:
    """N -> per trial the largest weights of a slice's samples below N (descending).

    Every sub-block of S samples has its largest and second largest weight recorded.
    For each N, let tau be the M-th largest maximum of the sub-blocks below N (M =
    tail_count(N)). Where more than M sub-blocks lie below N, mcq_wtau has found tau on
    the device (``cuts``: N -> per trial tau, and the fewer than M sub-blocks whose
    maximum exceeds it, with a flag where their second largest does too). At least M
    weights equal or exceed tau, so the M largest are the weights above tau and, if there
    are fewer than M of those, copies of tau. A weight above tau lies in a sub-block whose
    maximum is above tau: where the second largest is not, the maximum is the only one,
    and it is known; only the others are evaluated again by mcq_weights, and the one N
    cuts, if any. Where at most M sub-blocks lie below N (tau = 0: every weight may
    count), the host reads their maxima (``submax``: the largest and second largest, in
    the kernel's layout): each stands for its sub-block, and those whose second largest is
    above 0 are evaluated again (the rest of the others are zeros). Either way the result
    is the top M of the slice's samples below N, exactly (ties: equal values). For
    weights that are not too dependent within a sub-block, ~(S - 1) M^2 / (2 N) ~ 4.5
    (S - 1) sub-blocks per N are evaluated again."""
    S = 1 << log2_sub
    spb = BLOCK >> log2_sub

    def region(a: np.ndarray, F: int) -> np.ndarray:
        """The values of the sub-blocks j < F, (trials, F) in the layout's order: the
        whole blocks below F, then the part of the next."""
        fb, fs = divmod(F, spb)
        whole = a[:, :, :fb].reshape(trials, -1)
        return whole if not fs else np.concatenate([whole, a[:, :fs, fb]], axis=1)

    def sub_of(F: int, p: np.ndarray) -> np.ndarray:
        """The sub-block j at position p of region(., F)."""
        fb = F // spb
        if not fb:
            return p
        return np.where(p < spb * fb, p % fb * spb + p // fb, p - spb * fb + fb * spb)

    again = [np.zeros(0, dtype=np.intp)]             # t * n_sub + j, evaluated again
    known = {}   # N -> (trial, j, maximum): the maxima that stand for their sub-blocks
    above = {}   # N -> (valid, j, maximum), (trials, cap): those above tau (from cuts)
    for n in ns:
        full = min(n // S - sub_first, n_sub)
        if n in cuts:    # (trials, cap): the first count[t] entries of row t
            _, count, sub, mx = cuts[n]
            valid = np.arange(sub.shape[1]) < count[:, None].astype(np.intp)
            j = (sub & 0x7FFFFFFF).astype(np.intp)
            above[n] = (valid, j, mx)
            t, c = np.nonzero(valid & (sub >= 0x80000000))
            again.append(t * n_sub + j[t, c])
        elif full > 0:                               # tau = 0: every weight may count
            t, p = np.nonzero(region(submax[1], full) > 0)
            again.append(t * n_sub + sub_of(full, p))
            known[n] = (np.repeat(np.arange(trials), full),
                        np.tile(sub_of(full, np.arange(full)), trials),
                        region(submax[0], full).reshape(-1))
        cut = n // S - sub_first
        if n % S and cut < n_sub:
            again.append(np.arange(trials) * n_sub + cut)
    keys = np.unique(np.concatenate(again))
    if submax is not None:   # a sub-block of zeros adds nothing (nor does it harm)
        keys = keys[submax[0][keys // n_sub, keys % n_sub % spb, keys % n_sub // spb] > 0]
    # Work-items of `lanes` sub-blocks of one trial, ascending (padded with the last).
    trial_of, subs = [], []
    bounds = np.searchsorted(keys, np.arange(trials + 1) * n_sub)
    for t in range(trials):
        w = keys[bounds[t]:bounds[t + 1]] - t * n_sub
        if len(w):
            w = np.concatenate([w, np.full(-len(w) % lanes, w[-1])]).reshape(-1, lanes)
            subs.append(w)
            trial_of.append(np.full(len(w), trial_first + t, dtype=np.uint32))
    vals = np.zeros((len(keys), S))
    if subs:
        ctx, queue, mf = dev.context, dev.queue, cl.mem_flags
        sub_arr = np.concatenate(subs)
        n_groups = len(sub_arr)
        trial_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                              hostbuf=np.concatenate(trial_of))
        sub_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                            hostbuf=np.ascontiguousarray(sub_arr + sub_first, dtype=np.uint64))
        out = cl.Buffer(ctx, mf.WRITE_ONLY, size=n_groups * S * lanes * 8)
        gx = n_groups if group is None else -(-n_groups // group) * group
        _kernel(prg, "mcq_weights")(
            queue, (gx,), None if group is None else (group,), np.uint64(n_total),
            np.uint32(n_groups), np.uint64(seed), np.uint64(strata_k), np.uint32(log2_sub),
            table, params, trial_buf, sub_buf, out)
        host = np.empty((n_groups, S, lanes))
        cl.enqueue_copy(queue, host, out)
        host = host.transpose(0, 2, 1).reshape(-1, S)  # rows in the order of sub_arr
        # drop each trial's padding: its rows follow its keys, in order
        starts = np.cumsum([0] + [len(sa) * lanes for sa in subs[:-1]])
        counts = np.diff(bounds)[np.diff(bounds) > 0]
        vals = host[np.concatenate([np.arange(c) + a for a, c in zip(starts, counts)])]
    owner, jk = keys // n_sub, keys % n_sub          # trials ascending, then sub-blocks
    tails: dict[int, list[np.ndarray]] = {}
    for n in ns:
        M = weights.tail_count(n)
        here = min(n, n_total, (sub_first + n_sub) * S) - sub_first * S
        keep = min(M, here)                          # the tail's length (every trial)
        tau = cuts[n][0] if n in cuts else None
        # negated (a partition of many equal pads near its k-th is slow), padded with
        # +inf: the pads sort last and stand for -tau (or for 0 where there is no tau)
        segs = []
        # the maxima that stand for their sub-blocks (those not evaluated again)
        if n in above:
            valid, j, v = above[n]
            q = np.arange(trials)[:, None] * n_sub + j
            segs.append(np.where(valid & ~_member(q, keys), -v, np.inf))
        elif n in known:
            t, j, v = known[n]
            alone = ~_member(t * n_sub + j, keys)
            segs.append(_packed(t[alone], -v[alone], trials))
        # the evaluated weights below N (above tau, where there is one), NaN aside
        nan = None
        first = (jk + sub_first) * S
        rows = first < n
        if rows.any():
            sel, o, first = ((vals, owner, first) if rows.all() else
                             (vals[rows], owner[rows], first[rows]))
            r, c = np.nonzero(sel > tau[o][:, None] if tau is not None else sel >= 0)
            below = first[r] + c < n
            r, c = r[below], c[below]
            if np.isnan(sel).any():
                rn, cn = np.nonzero(np.isnan(sel))
                nan = np.bincount(o[rn[first[rn] + cn < n]], minlength=trials)
            segs.append(_packed(o[r], -sel[r, c], trials))
        seg = np.concatenate(segs, axis=1) if segs else np.zeros((trials, 0))
        width = seg.shape[1]
        if width > keep:
            seg = np.partition(seg, keep - 1, axis=1)[:, :keep]
        elif width < keep:
            seg = np.concatenate([seg, np.full((trials, keep - width), np.inf)], axis=1)
        top = -np.sort(seg, axis=1)                  # descending, the pads last
        top = np.where(top == -np.inf, 0.0 if tau is None else tau[:, None], top)
        if nan is not None:                          # NaN first, as np.sort(...)[::-1]
            for t in np.nonzero(nan)[0]:
                c = min(int(nan[t]), keep)
                top[t] = np.concatenate([np.full(c, np.nan), top[t, :keep - c]])
        tails[n] = list(top)
    return tails


def _member(q: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Whether each of ``q`` is in the sorted ``keys``."""
    if not len(keys):
        return np.zeros(q.shape, bool)
    return keys[np.minimum(np.searchsorted(keys, q), len(keys) - 1)] == q


def _packed(t: np.ndarray, v: np.ndarray, trials: int) -> np.ndarray:
    """Values ``v`` of trials ``t`` (ascending) as rows of a (trials, most) array padded
    with +inf (above every negated weight)."""
    per = np.bincount(t, minlength=trials)
    out = np.full((trials, int(per.max(initial=0))), np.inf)
    out[t, np.arange(len(t)) - np.repeat(np.cumsum(per) - per, per)] = v
    return out


def merge_tails(slices: list[BlockSlice]) -> dict[int, list[np.ndarray]] | None:
    """The weight tails of a pass from its slices (those of one trial range): per N the
    top :func:`mcqcl.catalog.weights.tail_count` (N) of the slices' tails, descending; for
    Metropolis chains the trace, N -> its first N samples (trials, N)."""
    if slices and slices[0].trace is not None:
        # a Metropolis chain's trace: N -> the first N samples (views)
        whole = np.concatenate([s.trace for s in sorted(slices, key=lambda s: s.block_first)],
                               axis=1)
        n_total = slices[0].n_total
        return {n: whole[:, :n] for n in
                [n_total] + [1 << p for p in range(64) if (1 << p) < n_total]}
    if not slices or slices[0].tails is None:
        return None
    if len(slices) == 1:   # a slice's tails are its top M already, descending (NaN first)
        return dict(slices[0].tails)
    out: dict[int, list[np.ndarray]] = {}
    for n in sorted({n for s in slices for n in s.tails}):
        M = weights.tail_count(n)
        per = []
        for t in range(slices[0].trials):
            w = np.concatenate([s.tails[n][t] for s in slices if n in s.tails])
            per.append(np.sort(w)[::-1][:M])
        out[n] = per
    return out


def merge_slices(slices: list[BlockSlice], report_powers: bool = True,
                 residuals: dict | None = None) -> dict[int, np.ndarray]:
    """Exact sums of a pass from its slices: N -> (trials,) float64, or (trials, K) for
    an integrand of K > 1 channels. ``residuals``, when given, is filled alike with what
    each double sum misses of the double-double one (sum + residual = hi + lo exactly;
    0 where the sum is infinite): Pareto smoothing subtracts the largest weights from a
    sum they may dominate by more than 2^53.

    The slices must share n_total, log2_blocks and trials and cover the pass's blocks
    (in any order); their roots are added in the pass's fixed block tree, so the sums
    equal :func:`run_pass`'s bit for bit. Returns the sum at n_total and, when
    ``report_powers``, at every power of two below it.
    """
    if not slices:
        raise ValueError("no slices to merge")
    n_total, q, tr = slices[0].n_total, slices[0].log2_blocks, slices[0].trials
    if any(s.n_total != n_total or s.log2_blocks != q or s.trials != tr for s in slices):
        raise ValueError("slices of one pass must share n_total, log2_blocks and trials")
    count = -(-pass_blocks(n_total) // (1 << q))
    by_first = {s.block_first: s for s in slices}
    want = [k << q for k in range(count)]
    if len(slices) != len(by_first) or sorted(by_first) != want:
        raise ValueError(f"slices cover blocks {sorted(s.block_first for s in slices)}, "
                         f"expected {want}")
    roots = np.stack([by_first[b].root for b in want], axis=1)
    head = by_first[0]

    def value(pairs: np.ndarray) -> np.ndarray:
        hi = pairs[..., 0]
        v = np.where(np.isinf(hi), hi, hi + pairs[..., 1])
        if residuals is not None:   # Fast2Sum: |hi| >= |lo| in a double-double
            with np.errstate(invalid="ignore"):
                r = pairs[..., 1] - (v - hi)
            pending.append(np.where(np.isfinite(v), r, 0.0))
        return v

    pending: list[np.ndarray] = []

    K = head.channels
    upper = tree_levels(roots, np.arange(roots.shape[0]) % K == K - 1
                        if head.tails is not None else None)
    sums: dict[int, np.ndarray] = {n_total: value(upper[-1][:, 0])}
    if report_powers:
        for p in range(LOG2_BLOCK):
            n = 1 << p
            if n < n_total:
                sums[n] = value(head.prefix[:, p])
        for p in range(0, 64):
            n = BLOCK << p
            if n >= n_total:
                break
            sums[n] = value(head.edge[p] if p <= q else upper[p - q][:, 0])
    if residuals is not None:
        residuals.update({n: r.reshape(tr, K) if K > 1 else r
                          for n, r in zip(sums, pending)})
    if K > 1:
        sums = {n: v.reshape(tr, K) for n, v in sums.items()}
    return sums


def run_pass(dev: Device, sampler: str, randomize: str, integrand: Integrand, d: int,
             n_total: int, trials: int, seed: int, *, strata_k: int = 0, design_table=None,
             trial_first: int = 0,
             lanes: int = DEFAULT_LANES, max_blocks_per_launch: int = 1 << 14,
             local_size: int | None = 1, report_powers: bool = True,
             progress=None, tail_ns=None) -> PassResult:
    """Sum f over points [0, n_total) for ``trials`` trials in fused launches.

    Returns the sums at n_total and, when ``report_powers``, at every power of two
    below it that the block tree or block 0's prefix record can give exactly.
    ``local_size`` None leaves the work-group size to the driver, except on CPU devices
    (one work-item per group, see below); the results do not depend on it.
    ``progress``, ``tail_ns``: as in :func:`run_blocks`.
    """
    whole = run_blocks(dev, sampler, randomize, integrand, d, n_total, trials, seed,
                       strata_k=strata_k, design_table=design_table,
                       trial_first=trial_first, lanes=lanes,
                       max_blocks_per_launch=max_blocks_per_launch, local_size=local_size,
                       progress=progress, tail_powers=report_powers, tail_ns=tail_ns)
    residuals = {} if whole.tails is not None else None
    return PassResult(merge_slices([whole], report_powers, residuals), whole.seconds,
                      n_total, merge_tails([whole]), residuals)


def generate_points(dev: Device, sampler: str, randomize: str, n: int, d: int, *,
                    seed: int = 0, trial: int = 0, start: int = 0, set_n: int = 0,
                    strata_k: int = 0, design_table=None) -> np.ndarray:
    """Points [start, start + n) of one trial, shape (n, d), float64."""
    require_fp64(dev)
    variant = codegen.points_variant(sampler, randomize)
    prg = dev.program(variant.key(), variant.source, codegen.BUILD_OPTIONS)
    out = np.empty((n, d), dtype=np.float64)
    if n == 0 or d == 0:
        return out
    buf = cl.Buffer(dev.context, cl.mem_flags.WRITE_ONLY, size=out.nbytes)
    table = table_buffer(dev, sampler, d, design_table)
    cl.Kernel(prg, "mcq_points")(dev.queue, (n, d), None, np.uint64(n), np.uint32(d), np.uint64(start),
                   np.uint32(trial), np.uint64(seed), np.uint64(set_n), np.uint64(strata_k),
                   table, buf)
    cl.enqueue_copy(dev.queue, out, buf)
    return out


# ---- the value pass ---------------------------------------------------------------------
VALUES_PER_LAUNCH = 1 << 22
"""Values a value pass writes per launch (all its trials): a 32 MiB buffer."""


def _values_program(dev: Device, sampler: str, randomize: str, integrand: Integrand,
                    d: int, lanes: int):
    """The estimation program's source with kernels/values.cl appended (mcq_values)."""
    variant = codegen.estimate_variant(sampler, randomize, integrand, d, lanes)
    return dev.program(variant.key() + ("values",), lambda: variant.source() + "\n"
                       + codegen.expand("values.cl", {"estimate.cl"}), codegen.BUILD_OPTIONS)


def run_values(dev: Device, sampler: str, randomize: str, integrand: Integrand, d: int,
               index_first: int, n: int, trials: int, seed: int, *, trial_first: int = 0,
               lanes: int = DEFAULT_LANES, local_size: int | None = 1) -> np.ndarray:
    """The integrand's values at indices [index_first, index_first + n) of trials
    [trial_first, trial_first + trials): an array (trials, n), in index order.

    The one pass that returns values instead of sums (the cone-of-functions stopping
    criteria of :mod:`mcqcl.integrate` transform them). The values are those the
    estimation kernel sums, bit for bit (the same stream and integrand code). Memory
    grows as 8 bytes x n x trials on the host; the device buffer is bounded by
    :data:`VALUES_PER_LAUNCH`. Only a one-channel integrand has one value per index.
    """
    require_fp64(dev)
    if integrand.channels != 1:
        raise McqclError(f"the value pass needs a one-channel integrand; estimator "
                         f"{integrand.estimator!r} of {integrand.name!r} sums "
                         f"{integrand.channels} channels")
    if n < 1 or index_first < 0:
        raise ValueError(f"run_values: need n >= 1 and index_first >= 0, got {n}, "
                         f"{index_first}")
    prepare(dev, sampler, randomize, integrand, d, lanes=lanes, local_size=local_size)
    lanes = dev.build_lanes[program_key(sampler, randomize, integrand, d, lanes=lanes,
                                        local_size=local_size)]
    prg = _values_program(dev, sampler, randomize, integrand, d, lanes)
    # Runs of 2^r indices aligned to 2^r (the streams step inside aligned runs): the
    # largest r <= LOG2_BLOCK dividing the start and the length that still fills lanes.
    r = LOG2_BLOCK
    while r and ((index_first | n) & ((1 << r) - 1) or (n >> r) < lanes):
        r -= 1
    size = 1 << r
    ctx, queue, mf = dev.context, dev.queue, cl.mem_flags
    table = table_buffer(dev, sampler, d)
    params = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                       hostbuf=np.ascontiguousarray(integrand.params, dtype=np.float64))
    kernel = _kernel(prg, "mcq_values")
    out = np.empty((trials, n))
    runs_per_launch = max(1, VALUES_PER_LAUNCH // (size * lanes)) * lanes
    n_runs_all = n >> r
    for tf in range(trials):
        for run0 in range(0, n_runs_all, runs_per_launch):
            nr = min(runs_per_launch, n_runs_all - run0)
            groups = -(-nr // lanes)
            # work-items past `groups` (a work-group's padding) repeat the last run
            g = groups if local_size is None else -(-groups // local_size) * local_size
            buf = cl.Buffer(ctx, mf.WRITE_ONLY, size=g * lanes * size * 8)
            kernel(queue, (g, 1), None if local_size is None else (local_size, 1),
                   np.uint64(0), np.uint64(index_first + (run0 << r)), np.uint32(nr),
                   np.uint32(r), np.uint32(trial_first + tf), np.uint64(seed),
                   np.uint64(0), table, params, buf)
            host = np.empty((g, size, lanes))
            cl.enqueue_copy(queue, host, buf)
            vals = host.transpose(0, 2, 1).reshape(-1)[:nr * size]
            out[tf, run0 * size:(run0 + nr) * size] = vals
    return out
