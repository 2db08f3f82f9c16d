"""Where a study's cells run: in this process (``local``) or on a Dask cluster (``dask``).

The runner hands an executor the cells still to do and writes each cell as the executor
yields it. The Dask executor cuts the work into units,

- a whole cell, when the cell has at most ``unit_samples`` samples (the common case);
- otherwise one unit per (pass, trial range): trials are independent, so a trial range
  is the same numbers as those trials of the whole cell (``trial_first``);
- and, when one trial's pass alone exceeds ``unit_samples``, one unit per (pass, trial,
  aligned range of 2^q blocks): the range's sum is a node of the pass's fixed block tree
  (:func:`mcqcl.engine.run_blocks`), and the nodes are added in that tree
  (:func:`mcqcl.engine.merge_slices`),

so a Dask run writes the same estimates as a local run, bit for bit. Every worker
process builds its own OpenCL context and program cache (``get_device`` on first use);
nothing OpenCL crosses the wire, only cells, unit descriptions and numpy arrays. Units
are pure functions of (cell, seed, unit): a worker lost mid-run costs the units it held,
which Dask runs again elsewhere.
"""
from __future__ import annotations

import os
import sys
import uuid
import warnings
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

import numpy as np
import pandas as pd

from .. import api
from ..results import schema as results_schema
from ..study.config import DEFAULT_UNIT_SAMPLES, Cell, check_scheduler
from ..errors import McqclError, SingularWarning, WeightWarning
from ..host import cpus
from ..catalog.registry import SAMPLERS, Design, design_for, plan_passes

DASK_HINT = ("install it with: pip install 'mcqcl[dask]' (from a clone: pip install "
             "'.[dask]'; dask[distributed] >= 2024.1), "
             "or run without --scheduler (the in-process local executor)")


# ---- planning ------------------------------------------------------------------------
@dataclass(frozen=True)
class Pass:
    """One fused pass of a cell: ``n`` points per trial, the design of N ``request``."""

    n: int
    request: int


def cell_passes(cell: Cell) -> list[Pass]:
    """The passes :func:`mcqcl.api.estimate` runs for a cell, in its order
    (:func:`mcqcl.catalog.registry.plan_passes`)."""

    _, passes = plan_passes(SAMPLERS[cell.sampler], cell.ns, cell.sampler_d, cell.n_max)
    return [Pass(design.n, request) for request, design in passes]


@dataclass(frozen=True)
class Unit:
    """A piece of a cell. ``pass_index`` None: the whole cell. Otherwise trials
    [trial_first, trial_first + trials) of that pass (``n_pass`` points, the design of N
    ``request``), over all its blocks (``log2_blocks`` None) or over the aligned blocks
    [block_first, block_first + 2^log2_blocks)."""

    cell: Cell
    pass_index: int | None = None
    n_pass: int = 0
    request: int = 0
    trial_first: int = 0
    trials: int = 0
    block_first: int = 0
    log2_blocks: int | None = None

    @property
    def samples(self) -> int:
        if self.pass_index is None:
            return self.cell.samples
        from ..engine import BLOCK

        if self.log2_blocks is None:
            return self.trials * self.n_pass
        first = self.block_first * BLOCK
        return self.trials * max(0, min(BLOCK << self.log2_blocks, self.n_pass - first))


def _split(total: int, parts: int) -> list[tuple[int, int]]:
    """[0, total) in ``parts`` contiguous ranges of near-equal size: (first, count)."""
    base, extra = divmod(total, parts)
    out, first = [], 0
    for i in range(parts):
        count = base + (i < extra)
        out.append((first, count))
        first += count
    return out


def plan_units(cell: Cell, unit_samples: int = DEFAULT_UNIT_SAMPLES) -> list[Unit]:
    """The units of a cell, each of at most ~``unit_samples`` samples where possible."""
    from ..engine import BLOCK, pass_blocks, pass_log2_tree

    if cell.samples <= unit_samples:
        return [Unit(cell)]
    units = []
    for pi, p in enumerate(cell_passes(cell)):
        work = cell.trials * p.n
        if p.n <= unit_samples:
            parts = min(cell.trials, -(-work // unit_samples))
            units += [Unit(cell, pi, p.n, p.request, t0, nt)
                      for t0, nt in _split(cell.trials, parts)]
            continue
        # One trial's pass is too big: aligned slices of 2^q blocks, q the largest with
        # 2^q blocks <= unit_samples (at least one block, at most the whole tree).
        q = max(0, min(pass_log2_tree(p.n), (unit_samples // BLOCK).bit_length() - 1))
        for t in range(cell.trials):
            units += [Unit(cell, pi, p.n, p.request, t, 1, b0, q)
                      for b0 in range(0, pass_blocks(p.n), 1 << q)]
    return units


def plan_references(cells: Iterable[Cell]) -> list:
    """The estimated scene references the cells need (one per distinct content key, in
    plan order): planned work an executor runs on its device before the cells
    (:meth:`LocalExecutor.references`), so that validation and assembly run nothing."""
    from ..catalog.integrands import reference_job

    jobs: dict[str, object] = {}
    for cell in cells:
        job = reference_job(cell.integrand_spec, f"integrands[{cell.integrand!r}]")
        if job is not None:
            jobs.setdefault(job.key, job)
    return list(jobs.values())


# ---- running a unit (on a worker) --------------------------------------------------
def run_reference(job, device=None) -> tuple[float, float]:
    """One planned scene reference on this process's device (a Dask task)."""
    from ..catalog import scene
    from ..device import get_device

    return scene.run_reference(job, get_device(device))


def _kernels_version() -> str:
    from .. import codegen

    return codegen.kernels_version()


def _environment(dev) -> dict:
    from .. import __version__

    return {"mcqcl_version": __version__, "kernels_version": _kernels_version(),
            "device": dev.describe()}


def run_cell(cell: Cell, seed: int, dev, progress=None) -> pd.DataFrame:
    """The trials of one cell, as the trials.csv rows (``progress``: as in
    :func:`mcqcl.api.estimate`)."""
    with warnings.catch_warnings():
        # A study flags such a cell non_finite in slopes.csv (with a note) instead, and
        # unreliable weights as unreliable_weights (and in report.md).
        warnings.simplefilter("ignore", SingularWarning)
        warnings.simplefilter("ignore", WeightWarning)
        df = api.estimate(cell.integrand_spec, cell.sampler, d=cell.d, n=list(cell.ns),
                          trials=cell.trials, randomize=cell.randomize, seed=seed,
                          device=dev, progress=progress, allow_larger_n=cell.allow_larger_n)
    return cell_frame(cell, df)


def cell_frame(cell: Cell, df: pd.DataFrame) -> pd.DataFrame:
    """:func:`mcqcl.api.estimate`'s rows of a cell as its trials.csv rows."""
    df["integrand"] = cell.integrand
    df["estimator"] = cell.estimator
    # Fixed-size designs map several requested N to one design: keep one row per N used.
    df = df.drop_duplicates(subset=["n", "trial"], keep="first")
    return results_schema.conform(df, results_schema.TRIALS_CSV_COLUMNS).reset_index(drop=True)



def run_unit(unit: Unit, seed: int, device=None, references: dict | None = None):
    """Compute one unit: a whole cell's trials.csv rows, or an engine.BlockSlice.

    Returns (result, environment). Runs wherever it is called: in a Dask worker it uses
    that process's own Device (context, queue, program cache), built on first use.
    ``references``: the planned scene references already run ({key: (mean, se)}), so a
    worker does not run them again.
    """
    from .. import engine
    from ..catalog import scene
    from ..device import get_device
    from ..catalog.integrands import resolve_integrand

    if references:
        scene.remember_references(references)
    dev = get_device(device)
    cell = unit.cell
    if unit.pass_index is None:
        return run_cell(cell, seed, dev), _environment(dev)
    s = SAMPLERS[cell.sampler]
    n = unit.n_pass
    design = (design_for(s, unit.request, cell.sampler_d, cell.n_max) if s.grid
              else Design(0, n, n))
    f = resolve_integrand(cell.integrand_spec, cell.d, device=dev)
    piece = engine.run_blocks(dev, cell.sampler, cell.randomize, f, cell.sampler_d, n,
                              unit.trials, seed, block_first=unit.block_first,
                              log2_blocks=unit.log2_blocks, strata_k=design.k,
                              design_table=design.table, trial_first=unit.trial_first,
                              tail_powers=s.extensible, tail_ns=_reported(cell))
    return piece, _environment(dev)


def _reported(cell: Cell) -> set[int]:
    """The N a cell reports (its designs' sizes, capped at the ladder as the plan caps
    them)."""
    return {u.n for u in plan_passes(SAMPLERS[cell.sampler], cell.ns, cell.sampler_d,
                                   cell.n_max)[0].values()}


def assemble_cell(cell: Cell, pieces: Iterable) -> pd.DataFrame:
    """A cell's trials.csv rows from the BlockSlices of all its units, exactly as
    :func:`run_cell` computes them in one piece."""
    from .. import api, engine
    from ..catalog import scene
    from ..catalog.integrands import reference_job, resolve_integrand

    passes = cell_passes(cell)
    by_pass: dict[int, dict[int, list]] = {}
    for pass_index, piece in pieces:
        by_pass.setdefault(pass_index, {}).setdefault(piece.trial_first, []).append(piece)
    s = SAMPLERS[cell.sampler]
    # Its reference was planned work, run before (remember_references): nothing runs here.
    job = reference_job(cell.integrand_spec)
    if job is not None and not scene.known_reference(job.key):
        raise McqclError(f"cell {cell.cell_id}: its scene reference was not run before the "
                         "cell was assembled (internal: executor.plan_references)")
    f = resolve_integrand(cell.integrand_spec, cell.d)
    results: dict[int, tuple[np.ndarray, float]] = {}
    reported = _reported(cell)
    for pi, p in enumerate(passes):
        ranges = by_pass.get(pi, {})
        merged, tails, lows, seconds, covered = [], [], [], 0.0, 0
        for t0 in sorted(ranges):
            if t0 != covered:
                raise McqclError(f"cell {cell.cell_id}: pass {p.n} misses trials "
                                 f"{covered}..{t0 - 1}")
            lows.append({})
            merged.append(engine.merge_slices(ranges[t0], report_powers=s.extensible,
                                              residuals=lows[-1]))
            tails.append(engine.merge_tails(ranges[t0]))
            seconds += sum(x.seconds for x in ranges[t0])
            covered = t0 + ranges[t0][0].trials
        if covered != cell.trials:
            raise McqclError(f"cell {cell.cell_id}: pass {p.n} has {covered} of "
                             f"{cell.trials} trials")
        for n_got in merged[0]:
            # A pass reports every power of two below it (extensible samplers); the
            # cell's rows (and the weight tails the units kept) are its reported N only.
            if n_got not in results and n_got in reported:
                sums = np.concatenate([m[n_got] for m in merged])
                top = (None if tails[0] is None else
                       [w for tl in tails for w in tl[n_got]])
                low = np.concatenate([r[n_got] for r in lows])
                results[n_got] = (f.estimates(sums, n_got, top, low),
                                  seconds * n_got / p.n / cell.trials,
                                  f.extras(sums, n_got, top))
    # The rows of api.estimate, then run_cell's post-processing.
    used = {req: u.n for req, u in
            plan_passes(s, cell.ns, cell.sampler_d, cell.n_max)[0].items()}
    df = api.trial_rows(cell.sampler, cell.randomize, f, cell.d, cell.ns, used, results,
                        cell.trials)
    return cell_frame(cell, df)


# ---- executors -----------------------------------------------------------------------
Progress = Callable[[int], None]


class LocalExecutor:
    """Every cell in this process, one after the other (the default)."""

    kind = "local"

    def __init__(self, device=None):
        from ..device import get_device

        self.dev = get_device(device)

    def describe(self) -> dict:
        return {"type": "local"}

    def build_device(self):
        """The device the runner builds every program on before the run."""
        return self.dev

    def devices(self) -> list[dict]:
        return [self.dev.describe()]

    def references(self, jobs: list, progress=None) -> dict:
        """Run the planned scene references on this executor's device: {key: (mean, se)}."""
        out = {}
        for i, job in enumerate(jobs, 1):
            if progress is not None:
                progress(i, len(jobs))
            out[job.key] = run_reference(job, self.dev)
        return out

    def run(self, cells: list[Cell], seed: int, progress: Progress) -> Iterator[tuple]:
        for cell in cells:
            # The bar counts a cell's samples as planned (requested N): the launches
            # count theirs up to that total, the rest when the cell is done.
            counted = 0

            def launched(samples: int, cell=cell) -> None:
                nonlocal counted
                step = min(samples, cell.samples - counted)
                if step > 0:
                    counted += step
                    progress(step)

            df = run_cell(cell, seed, self.dev, progress=launched)
            progress(cell.samples - counted)
            yield cell, df

    def close(self) -> None:
        pass


def import_distributed():
    """The ``distributed`` module, or a clear error when Dask is not installed."""
    try:
        import distributed
    except ImportError as exc:
        raise McqclError(f"--scheduler / executor: dask needs Dask's 'distributed' package, "
                         f"which is not installed ({exc}); {DASK_HINT}") from None
    return distributed


class DaskExecutor:
    """Units on a Dask cluster: an existing scheduler (``tcp://host:8786``) or
    ``local:N``, a LocalCluster of N single-threaded worker processes on this machine."""

    kind = "dask"

    def __init__(self, address: str, device=None, unit_samples: int = DEFAULT_UNIT_SAMPLES):
        if device is not None and not isinstance(device, str):
            raise McqclError("device: a Dask run takes a selector string (each worker "
                             "opens the device itself); OpenCL objects cannot be sent")
        distributed = import_distributed()
        self.address = check_scheduler(address, "--scheduler")
        self.device = device
        self.unit_samples = int(unit_samples)
        self.cluster = None
        self._devices: dict[str, dict] = {}
        self._references: dict[str, tuple[float, float]] = {}
        try:
            if self.address.startswith("local:"):
                n = int(self.address.split(":", 1)[1])
                # Single-threaded worker processes, each with its own OpenCL context. A
                # PoCL CPU device runs a kernel on every core, so N of them share the
                # cores: cores / N PoCL threads each, unless the user chose a count.
                env = {}
                if "POCL_MAX_PTHREAD_COUNT" not in os.environ:
                    env["POCL_MAX_PTHREAD_COUNT"] = str(max(1, cpus() // n))
                self.cluster = distributed.LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address=None, worker_dashboard_address=None, env=env)
                self.client = distributed.Client(self.cluster)
            else:
                self.client = distributed.Client(self.address)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise McqclError(f"cannot reach the Dask scheduler at {self.address} ({exc}); "
                             "start one (dask scheduler; dask worker ADDRESS) or use "
                             "--scheduler local:N") from None
        except BaseException:
            self.close()
            raise

    def describe(self) -> dict:
        info = self.client.scheduler_info() if self.client is not None else {}
        return {"type": "dask", "address": self.address,
                "scheduler": info.get("address"), "workers": len(info.get("workers", {})),
                "unit_samples": self.unit_samples}

    def devices(self) -> list[dict]:
        return list(self._devices.values())

    def references(self, jobs: list, progress=None) -> dict:
        """Run the planned scene references on the workers (their devices):
        {key: (mean, se)}; they are sent with every unit, so no worker runs one twice."""
        from ..catalog import scene

        if not jobs:
            return {}
        run_id = uuid.uuid4().hex[:8]
        futs = [self.client.submit(run_reference, job, self.device, pure=False, retries=0,
                                   key=f"mcqcl-{run_id}-reference-{i}")
                for i, job in enumerate(jobs)]
        out = {}
        for i, (job, fut) in enumerate(zip(jobs, futs), 1):
            out[job.key] = tuple(fut.result())
            if progress is not None:
                progress(i, len(jobs))
        scene.remember_references(out)
        self._references = out
        return out

    def build_device(self):
        """The device the runner builds every program on before the run: this host's
        (the same selector the workers open), so a kernel that does not compile fails
        before any unit is sent; workers then find PoCL's cache warm where they share
        this disk."""
        from ..device import get_device

        return get_device(self.device)

    def run(self, cells: list[Cell], seed: int, progress: Progress) -> Iterator[tuple]:
        distributed = import_distributed()
        run_id = uuid.uuid4().hex[:8]
        plans = {c.cell_id: (c, plan_units(c, self.unit_samples)) for c in cells}
        pending = {cid: len(units) for cid, (_, units) in plans.items()}
        pieces: dict[str, list] = {cid: [] for cid in plans}
        counted = dict.fromkeys(plans, 0)
        futures = {}
        # Submitted in plan order (cells sharing a compiled variant are adjacent), each
        # unit under a readable, unique key; retries=0: a unit's exception (a compile
        # error) is deterministic. A lost worker's units are rescheduled by Dask itself.
        for cid, (cell, units) in plans.items():
            for i, unit in enumerate(units):
                key = f"mcqcl-{run_id}-{cid}-{i}"
                fut = self.client.submit(run_unit, unit, seed, self.device,
                                         self._references, key=key, pure=False,
                                         retries=0)
                futures[fut] = (cid, unit)
        ours = _kernels_version()
        # On this client's event loop (as_completed defaults to the process's default
        # client, another loop where several clients exist, as in the tests: a unit
        # whose worker died could then never complete, seen once in CI). Results are
        # fetched here, one by one: fut.result() waits for a unit a dead worker held
        # to be rerun, where a background fetch (with_results=True) may give up.
        done = distributed.as_completed(list(futures), loop=self.client.loop)
        try:
            for fut in done:
                result, env = fut.result()
                cid, unit = futures.pop(fut)
                del fut  # release the result on the cluster: it is held here now
                if env["kernels_version"] != ours:
                    raise McqclError(
                        f"a Dask worker runs kernels {env['kernels_version']} (mcqcl "
                        f"{env['mcqcl_version']}), this host {ours}: install the same "
                        "mcqcl on every worker, or the results would not be comparable")
                self._devices.setdefault(repr(sorted(env["device"].items())), env["device"])
                cell = plans[cid][0]
                pending[cid] -= 1
                if unit.pass_index is not None:
                    pieces[cid].append((unit.pass_index, result))
                if pending[cid]:
                    # The bar counts a cell's samples as planned (requested N); a split
                    # cell's units count theirs up to that total.
                    step = min(unit.samples, cell.samples - counted[cid])
                    progress(step)
                    counted[cid] += step
                    continue
                # The cell's last unit: merge (if it was split) and count the rest.
                df = result if unit.pass_index is None else assemble_cell(cell, pieces[cid])
                del pending[cid], pieces[cid]
                progress(cell.samples - counted.pop(cid))
                yield cell, df
        except distributed.KilledWorker as exc:
            raise McqclError(f"Dask gave up on a unit that kept killing its worker "
                             f"({exc}); completed cells are kept (use --resume)") from None
        finally:
            if futures and self.client is not None:
                self.client.cancel(list(futures))
                futures.clear()

    def close(self) -> None:
        client, cluster = getattr(self, "client", None), self.cluster
        self.client = self.cluster = None
        for thing in (client, cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception as exc:  # pragma: no cover - best effort at shutdown
                    print(f"mcqcl: warning: closing Dask: {exc}", file=sys.stderr)


def make_executor(spec: dict | None, device=None):
    """An executor from a validated spec ({type: local} or {type: dask, address, ...})."""
    spec = spec or {"type": "local"}
    if spec.get("type", "local") == "local":
        return LocalExecutor(device)
    return DaskExecutor(spec["address"], device,
                        spec.get("unit_samples", DEFAULT_UNIT_SAMPLES))
