"""Limits checked from the plan before anything runs: total samples and host memory.

A study that asks for 2^40 samples, 10^9 trials or N = 2^62 is refused up front with the
key, the value, the limit and how to raise it, instead of running for days or dying of
MemoryError. The memory estimate follows :func:`mcqcl.engine.run_blocks` (its per-trial
block-tree arrays) and the per-trial rows of the tables.
"""
from __future__ import annotations

from .catalog import metropolis
from .codegen import LOG2_BLOCK
from .errors import McqclValueError

DEFAULT_MAX_SAMPLES = 10 ** 11
"""Samples a study may evaluate in total (``--max-samples``): ~1 h on a 16-core CPU."""
DEFAULT_MAX_MEMORY = 4 << 30
"""Host bytes one pass may need (``--max-memory``, in GiB on the command line)."""
MAX_BLOCKS_PER_LAUNCH = 1 << 14
ROW_BYTES = 1024
"""Host memory of one trials-table row while it is built (Python tuples, then pandas)."""
LAUNCH_BYTES = 64 << 20
"""The bounded per-launch buffers of run_blocks (2^20 partial sums and their tree)."""


def pass_host_bytes(n_total: int, trials: int, channels: int = 1,
                    max_blocks_per_launch: int = MAX_BLOCKS_PER_LAUNCH,
                    per_sample: int = 0) -> int:
    """Host bytes :func:`mcqcl.engine.run_blocks` allocates for a whole pass: the launch
    roots and their tree, block 0's prefix record and tree edge, per trial and channel;
    and ``per_sample`` bytes per sample and trial (a Metropolis chain's trace,
    :data:`mcqcl.catalog.metropolis.TRACE_HOST_BYTES`)."""
    blocks = max(1, -(-n_total // (1 << LOG2_BLOCK)))
    size = 1 << max(0, (blocks - 1).bit_length())
    m = min(max_blocks_per_launch, size)
    per_row = 16 * (3 * (size // m) + LOG2_BLOCK + m.bit_length() + 2 * size.bit_length())
    return trials * channels * per_row + LAUNCH_BYTES + trials * n_total * per_sample


def gib(nbytes: float) -> str:
    return f"{nbytes / (1 << 30):.3g} GiB"


def check_pass_memory(n_pass: int, trials: int, channels: int, rows: int, where: str,
                      max_memory: int | None = None, how: str = "max_memory=",
                      per_sample: int = 0) -> None:
    """McqclValueError when a pass of ``n_pass`` points x ``trials`` (and ``rows`` table
    rows) would need more host memory than ``max_memory`` bytes."""
    limit = DEFAULT_MAX_MEMORY if max_memory is None else max_memory
    need = pass_host_bytes(n_pass, trials, channels, per_sample=per_sample) + rows * ROW_BYTES
    if need > limit:
        raise McqclValueError(
            f"{where}: N = {n_pass} with {trials} trials needs about {gib(need)} of host "
            f"memory, above the limit of {gib(limit)}; lower N or trials, or raise the "
            f"limit with {how}")


def expected_passes(cell):
    """(N of each pass, rows) of a cell, as :func:`mcqcl.catalog.registry.plan_passes` runs it."""
    from .catalog.registry import SAMPLERS, plan_passes

    used, passes = plan_passes(SAMPLERS[cell.sampler], cell.ns, cell.sampler_d, cell.n_max)
    rows = len({u.n for u in used.values()}) * cell.trials
    return [design.n for _, design in passes], rows


def check_study(study, *, max_samples: int | None = None,
                max_memory: int | None = None) -> None:
    """Refuse a planned study above the sample or memory limits (McqclValueError naming
    the cell, the value, the limit and the flag that raises it)."""
    limit = DEFAULT_MAX_SAMPLES if max_samples is None else int(max_samples)
    total = sum(c.steps for c in study.cells)
    if total > limit:
        big = max(study.cells, key=lambda c: c.steps)
        chain = ""
        if big.chain_steps is not None:
            burn_in, thin = big.chain_steps
            chain = (f" with its metropolis chains' burn_in = {burn_in} and thin = {thin}: "
                     f"burn_in + thin x N steps a trial")
        raise McqclValueError(
            f"the study evaluates {total:.3g} samples in {len(study.cells)} cells (the "
            f"largest: {big.sampler}/{big.randomize} x {big.integrand} at d={big.d}, "
            f"{big.trials} trials to N = {max(big.ns)}{chain}: {big.steps:.3g}), above the "
            f"limit of {limit:.3g}; lower n or trials{', burn_in or thin' if chain else ''}, "
            f"or raise the limit with --max-samples (run_study(max_samples=...))")
    for c in study.cells:
        passes, rows = expected_passes(c)
        for n_pass in passes:
            check_pass_memory(n_pass, c.trials, c.channels, rows,
                              f"cell {c.sampler}/{c.randomize} x {c.integrand} at d={c.d}",
                              max_memory, "--max-memory GIB (run_study(max_memory=...))",
                              metropolis.trace_host_bytes(c.integrand_spec.get("estimator")))
