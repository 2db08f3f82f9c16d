"""``mcqcl run STUDY --dry-run``: the plan, before anything runs or is written.

One row per cell in YAML order (samplers x integrands x dims x estimators) with the index
``mcqcl source --cell`` takes, the N each cell will really use (a fixed-size design maps a
requested N to a k^d grid, never above the cell's largest N unless ``allow_larger_n``),
the samples it evaluates, an estimated time and warnings.
"""
from __future__ import annotations

import math

from .config import Cell, Study
from ..catalog.registry import SAMPLERS, design_for, plan_passes

NOMINAL_NS_PER_SAMPLE = 10.0
"""The rate a dry run without ``--probe`` assumes (ns per sample): PoCL on a 2-core
AVX-512 machine measured 1.4-18 ns per sample for the Genz integrands at d = 8."""

PASS_OVERHEAD_S = 1e-3
"""Seconds a dry run adds per pass (launch, read-back, host tree) without a probe."""

MANY_SAMPLES = 10 ** 12
"""A cell above this many samples gets a warning (hours to days on a CPU)."""


def planned_n(cell: Cell) -> dict[int, int]:
    """Requested N -> the N the cell will really use."""
    s = SAMPLERS[cell.sampler]
    if not s.grid:
        return {n: n for n in cell.ns}
    return {n: design_for(s, n, cell.sampler_d, cell.n_max).n for n in cell.ns}


def planned_passes(cell: Cell) -> list[int]:
    """The N of each fused pass of a cell (one pass to max N for a one-pass ladder of
    powers of two)."""

    _, passes = plan_passes(SAMPLERS[cell.sampler], cell.ns, cell.sampler_d, cell.n_max)
    return [design.n for _, design in passes]


def cell_warnings(cell: Cell) -> list[str]:
    s = SAMPLERS[cell.sampler]
    used = planned_n(cell)
    out = []
    moved = {r: u for r, u in used.items() if r != u}
    if moved:
        shown = ", ".join(f"{r}->{u}" for r, u in list(moved.items())[:4])
        more = f" (+{len(moved) - 4} more)" if len(moved) > 4 else ""
        out.append(f"N remapped to the {cell.sampler} grid: {shown}{more}")
        distinct = len(set(used.values()))
        if distinct < len(used):
            out.append(f"{len(used)} requested N give {distinct} distinct N"
                       + (" (one point: no slope)" if distinct == 1 else ""))
    if s.grid and not cell.allow_larger_n:
        nearest = {r: s.design(r, cell.sampler_d).n for r in cell.ns}
        capped = [r for r in cell.ns if nearest[r] > max(cell.ns)]
        if capped:
            r = capped[-1]
            out.append(f"N = {r} would be {nearest[r]} (nearest grid), above the ladder's "
                       f"largest N: capped at {used[r]} (allow_larger_n: true to allow)")
    top = max(used.values())
    if top > max(cell.ns):
        out.append(f"N = {top} is larger than the ladder's largest N ({max(cell.ns)})")
    samples = _work(cell, planned_passes(cell))
    if samples > MANY_SAMPLES:
        out.append(f"{samples:.3g} samples (> 1e12)")
    return out


def _work(cell: Cell, passes: list[int]) -> int:
    """Evaluations of a cell whose passes have these N: its samples, and for a
    Metropolis chain its burn-in and thinned steps (burn_in + thin x N a trial)."""
    if cell.chain_steps is None:
        return cell.trials * sum(passes)
    burn_in, thin = cell.chain_steps
    return cell.trials * (burn_in + thin * max(passes))


def remapped_cells(study: Study) -> int:
    """How many cells use an N other than one they requested (a fixed-size design)."""
    return sum(any(r != u for r, u in planned_n(c).items()) for c in study.cells
               if SAMPLERS[c.sampler].grid)


def _probe_rate(cell: Cell, dev) -> float:
    """Seconds per sample from one short pass (N = min(2^16, largest N used), up to 8 of
    the cell's trials: enough work-items to fill the device as the cell will), after
    building and first-launching the program."""
    from .. import engine
    from ..catalog.integrands import resolve_integrand

    f = resolve_integrand(cell.integrand_spec, cell.d, reference=False)  # timing only
    D = cell.sampler_d
    engine.prepare(dev, cell.sampler, cell.randomize, f, D)
    s = SAMPLERS[cell.sampler]
    n = min(1 << 16, max(planned_n(cell).values()))
    trials = min(cell.trials, 8)
    k, table = 0, None
    if s.grid:
        design = design_for(s, n, D, n)
        n, k, table = design.n, design.k, design.table
    res = engine.run_pass(dev, cell.sampler, cell.randomize, f, D, n, trials, 0,
                          strata_k=k, design_table=table, report_powers=False)
    return res.seconds / (n * trials)


def _seconds(x: float) -> str:
    if not math.isfinite(x):
        return "-"
    for unit, scale in (("d", 86400), ("h", 3600), ("min", 60), ("s", 1), ("ms", 1e-3)):
        if x >= scale:
            return f"{x / scale:.3g} {unit}"
    return f"{x * 1e6:.3g} µs"


def _ns_text(used: dict[int, int]) -> str:
    vals = sorted(set(used.values()))
    if len(vals) <= 4:
        return ", ".join(str(v) for v in vals)
    return f"{vals[0]}..{vals[-1]} ({len(vals)} N)"


def dry_run_table(study: Study, *, probe: bool = False, device=None) -> str:
    """The plan of a study as text (see the module's docstring)."""
    dev = None
    if probe:
        from ..device import get_device

        dev = get_device(device)
    cells = sorted(study.cells, key=lambda c: c.index)
    rows, total_s, total_samples, n_warn = [], 0.0, 0, 0
    for c in cells:
        passes = planned_passes(c)
        samples = _work(c, passes)
        if probe:
            est = _probe_rate(c, dev) * samples
        else:
            est = samples * NOMINAL_NS_PER_SAMPLE * 1e-9 + PASS_OVERHEAD_S * len(passes)
        total_s += est
        total_samples += samples
        warns = cell_warnings(c)
        n_warn += bool(warns)
        label = f"{c.sampler}/{c.randomize}" if c.randomize != "none" else c.sampler
        est_label = c.estimator if c.estimator != "mc" else ""
        rows.append([str(c.index), label, c.integrand + (f" [{est_label}]" if est_label else ""),
                     str(c.d), str(c.trials), _ns_text(planned_n(c)), f"{samples:.3g}",
                     _seconds(est), "; ".join(warns)])
    header = ["#", "sampler", "integrand", "d", "trials", "N used", "samples", "est. time",
              "warnings"]
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(len(header) - 1)]

    def line(r):
        return "  ".join(v.ljust(w) if i not in (0, 3, 4, 6) else v.rjust(w)
                         for i, (v, w) in enumerate(zip(r, widths))) + "  " + r[-1]

    how = ("probed: one short pass per cell after its build" if probe else
           f"at a nominal {NOMINAL_NS_PER_SAMPLE:g} ns/sample (--probe measures)")
    out = [f"study {study.name}: {len(cells)} cells, {total_samples:.3g} samples, "
           f"est. {_seconds(total_s)} of device time ({how}; builds not included)",
           "", line(header).rstrip()]
    out += [line(r).rstrip() for r in rows]
    if n_warn:
        out += ["", f"warnings: {n_warn} of {len(cells)} cells"]
    return "\n".join(out)
