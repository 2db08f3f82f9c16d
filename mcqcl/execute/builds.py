"""Building a study's programs before it runs, on every core PoCL lets us use.

PoCL compiles one program at a time in a process (~0.5 s each on this machine kind; a
cold quickstart builds 24, the lecture 189), so threads do not help there
(:func:`build_workers`). Processes do: PoCL's kernel cache is a directory that every
process on the host reads, so a *build helper* (a child process with its own OpenCL
context on the same device) that builds and first-launches a program leaves it in the
cache, and this process then loads it as a cache hit (~30 ms) instead of compiling it.

:func:`build_programs` builds the programs in plan order; from the first program that
misses the cache (its build took more than :data:`MISS_SECONDS`), helpers take programs
from the other end of the list, so a warm run starts none. Every program is still built
here, by the same call, so the programs a study runs are the ones this process built;
a helper only fills the cache. A helper that fails, dies or stalls changes nothing but
the time: the program is compiled here, and its error (if any) is reported here, for
the first failing program in plan order. A program's ``build_seconds`` is the helper's
build plus this process's load of it.
"""
from __future__ import annotations

import os
import pickle
import subprocess
import sys
import threading
from pathlib import Path

from .. import engine
from ..catalog.integrands import resolve_integrand
from ..errors import McqclBuildError, McqclValueError, short
from ..device import selector_of
from ..host import cpus
from .progress import StudyProgress

MISS_SECONDS = 0.2
"""A build slower than this missed PoCL's cache (a hit takes ~30 ms): helpers start."""
MIN_HELPER_PROGRAMS = 3
"""Helpers start only when at least this many programs are left to build (a helper's
start-up, ~0.4 s, is close to one program's build)."""
STALL_SECONDS, STALL_FACTOR = 120.0, 30.0
"""A helper with no answer for STALL_SECONDS, or STALL_FACTOR times the slowest build
seen here when that is longer, is stopped, and its program built here."""
_ENV_THREADS, _ENV_PROCESSES = "MCQCL_BUILD_THREADS", "MCQCL_BUILD_PROCESSES"


def _env_count(name: str, what: str) -> int | None:
    env = os.environ.get(name, "").strip()
    if not env:
        return None
    try:
        value = int(env)
    except ValueError:
        value = 0
    if value < 1:
        raise McqclValueError(f"{name}: expected a whole number of {what} >= 1, got "
                              f"{short(env)}")
    return value


def _is_pocl(dev) -> bool:
    platform = getattr(getattr(getattr(dev, "device", None), "platform", None), "name", "")
    return "Portable Computing Language" in str(platform)


def build_workers(n_programs: int, dev=None) -> int:
    """Threads that build programs at once: ``MCQCL_BUILD_THREADS`` when set (1: one at
    a time); else one on PoCL, which serialises its builds (24 quickstart programs, cold:
    17.1-17.8 s with one thread, 18.1-19.4 s with two; warm 0.95 and 1.15 s: threads only
    add waiting, and make each program's build_seconds the time two took), and one per
    CPU up to 8 on other platforms."""
    value = _env_count(_ENV_THREADS, "threads")
    if value is not None:
        return min(value, max(1, n_programs))
    if _is_pocl(dev):
        return 1
    return max(1, min(8, os.cpu_count() or 1, n_programs))


def build_processes(dev=None) -> tuple[int, bool]:
    """(processes that build at once, whether they start at once): on PoCL, one per CPU
    up to 4, started at the first cache miss; ``MCQCL_BUILD_PROCESSES=N`` starts N - 1
    helpers at once (1: this process only). Threads chosen with ``MCQCL_BUILD_THREADS``,
    another platform, or ``POCL_KERNEL_CACHE=0`` (nothing to share): 1."""
    value = _env_count(_ENV_PROCESSES, "processes")
    if not _is_pocl(dev) or os.environ.get("POCL_KERNEL_CACHE", "").strip() == "0":
        return 1, False
    if value is not None:
        return value, True
    if os.environ.get(_ENV_THREADS, "").strip():
        return 1, False
    return max(1, min(4, cpus())), False


class _Claims:
    """Which process builds which program: this one takes the lowest index not taken,
    the helpers the highest, so that this one's builds stay in plan order."""

    def __init__(self, n: int):
        self.lock = threading.Lock()
        self.low, self.high = 0, n
        self.helper: dict[int, threading.Event] = {}
        self.seconds: dict[int, float | None] = {}   # a helper's build (None: failed)

    def take_low(self) -> int | None:
        with self.lock:
            if self.low >= self.high:
                return None
            self.low += 1
            return self.low - 1

    def take_high(self) -> int | None:
        with self.lock:
            if self.low >= self.high:
                return None
            self.high -= 1
            self.helper[self.high] = threading.Event()
            return self.high

    def left(self) -> int:
        with self.lock:
            return self.high - self.low

    def compiled(self) -> int:
        """Programs a helper has compiled (into PoCL's cache) so far."""
        with self.lock:
            return sum(1 for s in self.seconds.values() if s is not None)

    def settle(self, i: int, seconds: float | None) -> None:
        with self.lock:
            self.seconds.setdefault(i, seconds)
            self.helper[i].set()


_HELPER_CODE = ("import sys; sys.path.insert(0, sys.argv[1]); "
                "from mcqcl.execute.builds import serve_builds; serve_builds()")


class _Helper:
    """One build helper process and the thread here that hands it programs."""

    def __init__(self, selector: str, cells: list, claims: _Claims):
        self.claims = claims
        root = str(Path(__file__).resolve().parents[2])
        self.proc = subprocess.Popen([sys.executable, "-c", _HELPER_CODE, root],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL)
        self.thread = threading.Thread(target=self._serve, args=(selector, cells),
                                       name="mcqcl-build-helper", daemon=True)
        self.thread.start()

    def _send(self, obj) -> None:
        pickle.dump(obj, self.proc.stdin)
        self.proc.stdin.flush()

    def _serve(self, selector: str, cells: list) -> None:
        current = None
        try:
            self._send((selector, cells))
            while True:
                msg = pickle.load(self.proc.stdout)   # "ready", then each build's result
                if current is not None:
                    ok = msg[0] == "done" and msg[1] == current
                    self.claims.settle(current, float(msg[2]) if ok else None)
                    current = None
                i = self.claims.take_high()
                self._send(i)
                if i is None:
                    return   # it exits
                current = i
        except Exception:   # EOF, a broken pipe, bytes that are no answer: it died or
            self.stop()   # misbehaves
        finally:
            if current is not None:   # what it held is built here
                self.claims.settle(current, None)

    def stop(self) -> None:
        """Stop the helper. Called once every program it took is settled (or on an
        error), so it is idle, starting or misbehaving, and nothing is lost: a program
        it answered for is in PoCL's cache already."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        if threading.current_thread() is not self.thread:
            self.thread.join()   # it ends: the pipes are closed at the other end
            for f in (self.proc.stdin, self.proc.stdout):
                try:
                    f.close()
                except OSError:
                    pass


def serve_builds() -> None:
    """A build helper's main loop (run by :class:`_Helper` in a child process): read the
    device selector and the cells, then build and first-launch each program index
    handed to it, answering ("done", i, seconds) or ("failed", i)."""
    proto = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)   # anything printed by PoCL or a library stays off the protocol
    inp = sys.stdin.buffer

    def send(obj) -> None:
        pickle.dump(obj, proto)
        proto.flush()

    selector, cells = pickle.load(inp)
    from ..device import get_device

    dev = get_device(selector)   # the parent's device (device.selector_of)
    send(("ready",))
    while True:
        i = pickle.load(inp)
        if i is None:
            return
        cell = cells[i]
        try:
            f = resolve_integrand(cell.integrand_spec, cell.d, reference=False)
            send(("done", i, engine.prepare(dev, cell.sampler, cell.randomize, f,
                                            cell.sampler_d)))
        except Exception:   # reported here as a failure; the parent builds it itself
            send(("failed", i))


def build_programs(cells: list, dev, quiet: bool = False) -> tuple[dict, dict]:
    """Build and first-launch every distinct program the cells need, before anything
    runs (or is written): a kernel that does not compile fails here. Independent
    programs are built by :func:`build_workers` threads at once where the platform
    allows it, and on PoCL with the help of :func:`build_processes` helper processes
    (the module docstring); a build error is reported for the first failing program in
    plan order. Reports "building kernels i/n" on stderr unless ``quiet``. Returns
    (cell_id -> the build seconds of its program, {"programs": n, "seconds": total over
    distinct programs, "helped": programs a helper built first, "processes": this one
    and the helpers started}); with several threads
    or processes a program's seconds are the wall time of its own build while others ran
    beside it."""
    by_key: dict[tuple, list] = {}
    for cell in cells:
        f = resolve_integrand(cell.integrand_spec, cell.d, reference=False)  # structure only
        key = engine.program_key(cell.sampler, cell.randomize, f, cell.sampler_d)
        by_key.setdefault(key, []).append((cell, f))
    groups = list(by_key.values())
    n = len(groups)
    progress = StudyProgress(quiet)

    def build(users) -> float:
        cell, f = users[0]
        return engine.prepare(dev, cell.sampler, cell.randomize, f, cell.sampler_d)

    def failed(users, exc) -> McqclBuildError:
        cell = users[0][0]
        return McqclBuildError(f"cell {cell.sampler}/{cell.randomize}, integrand "
                               f"{cell.integrand!r}, d = {cell.d}, estimator "
                               f"{cell.estimator!r}: {exc}")

    seconds: list[float] = [0.0] * n
    helped, processes = 0, 1
    workers = build_workers(n, dev)
    try:
        if workers > 1 and n > 1:
            _threaded(groups, build, seconds, workers, progress, failed)
        else:
            helped, processes = _with_helpers(groups, build, seconds, dev, progress,
                                              failed)
    except BaseException:
        progress.abandon()
        raise
    progress.close()
    per_cell = {c.cell_id: seconds[i] for i, users in enumerate(groups) for c, _ in users}
    return per_cell, {"programs": n, "seconds": round(sum(seconds), 6), "helped": helped,
                      "processes": processes}


def _threaded(groups, build, seconds, workers, progress, failed) -> None:
    from concurrent.futures import ThreadPoolExecutor

    n = len(groups)
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="mcqcl-build") as pool:
        futures = [pool.submit(build, users) for users in groups]
        try:
            for i, users in enumerate(groups):
                progress.step("building kernels", i + 1, n)
                try:
                    seconds[i] = futures[i].result()
                except McqclBuildError as exc:
                    raise failed(users, exc) from None
        finally:
            for f in futures:
                f.cancel()


def _with_helpers(groups, build, seconds, dev, progress, failed) -> tuple[int, int]:
    """Build in plan order here, with helper processes from the first cache miss;
    returns (how many programs a helper built first, 1 + the helpers started)."""
    n = len(groups)
    processes, at_once = build_processes(dev) if n > MIN_HELPER_PROGRAMS else (1, False)
    claims = _Claims(n)
    helpers: list[_Helper] = []
    cells = [users[0][0] for users in groups]

    def start_helpers() -> None:
        selector = selector_of(dev)
        if selector is None:
            return
        for _ in range(min(processes - 1, claims.left() // MIN_HELPER_PROGRAMS)):
            try:
                helpers.append(_Helper(selector, cells, claims))
            except OSError:
                break

    own, again, slowest = 0, 0, 0.0   # built here first; built here after a helper failed
    shown = [-1]

    def step(extra: int = 1) -> None:
        """"i/n": the programs compiled here and by the helpers so far, and the one this
        process works on now (a build error follows its count)."""
        at = min(n, own + again + claims.compiled() + extra)
        if at != shown[0]:
            progress.step("building kernels", at, n)
            shown[0] = at

    try:
        if processes > 1 and at_once:
            start_helpers()
        while (i := claims.take_low()) is not None:
            step()
            try:
                seconds[i] = build(groups[i])
            except McqclBuildError as exc:
                raise failed(groups[i], exc) from None
            own += 1
            slowest = max(slowest, seconds[i])
            if (processes > 1 and not helpers and seconds[i] > MISS_SECONDS
                    and claims.left() >= MIN_HELPER_PROGRAMS):
                start_helpers()
        stall = max(STALL_SECONDS, STALL_FACTOR * slowest)
        for i in sorted(claims.helper):
            step(0)
            if not claims.helper[i].wait(stall):
                for h in helpers:
                    h.stop()
                claims.settle(i, None)
            first = claims.seconds.get(i)
            if first is None:
                step()
            try:
                seconds[i] = build(groups[i]) + (first or 0.0)
            except McqclBuildError as exc:
                raise failed(groups[i], exc) from None
            again += first is None
        step(0)
        return sum(1 for s in claims.seconds.values() if s is not None), 1 + len(helpers)
    finally:
        for h in helpers:
            h.stop()
