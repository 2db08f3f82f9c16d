"""Progress of a study on stderr: the bar of its samples and the named phases after it.

:class:`StudyProgress` is what :func:`mcqcl.execute.runner.run_study` reports through: one tqdm
bar for the whole study in samples (updated after every device launch, with samples/s
and ETA), then one line per phase ("fitting slopes", "plots 5/14", "point-set quality",
"report"), each closed with its duration. On a terminal a counted phase rewrites its
line in place; in a log (not a terminal) it prints at most every ``LOG_INTERVAL`` seconds
and at its end. ``quiet`` silences all of it. Results never go to this stream.
"""
from __future__ import annotations

import sys
import time
from contextlib import contextmanager

LOG_INTERVAL = 2.0
"""Seconds between the lines of a counted phase when stderr is not a terminal."""


class PhaseClock:
    """Wall seconds a run spends in each kind of work (``build``, ``device``,
    ``analysis``, ``plots``, ``report``, ``io``, ...), exclusive: a phase entered inside
    another pauses the outer one, so the times add up to the time spent under any phase.
    ``cpu`` holds the same for this process's CPU seconds (all its threads: the OpenCL
    runtime's too), which a loaded machine inflates less than wall time. Four clock
    reads per phase: cheap enough to be always on. ``benchmarks/bench_study.py`` reads
    :data:`CLOCK` after a run."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self._stack: list[list] = []   # [name, wall start, cpu start] of its stretch

    def reset(self) -> None:
        self.times.clear()
        self.cpu.clear()
        self._stack.clear()

    def add(self, name: str, seconds: float, cpu: float = 0.0) -> None:
        self.times[name] = self.times.get(name, 0.0) + seconds
        self.cpu[name] = self.cpu.get(name, 0.0) + cpu

    @contextmanager
    def timed(self, name: str):
        now, cpu = time.perf_counter(), time.process_time()
        if self._stack:                      # pause the enclosing phase
            outer = self._stack[-1]
            self.add(outer[0], now - outer[1], cpu - outer[2])
        self._stack.append([name, now, cpu])
        try:
            yield
        finally:
            now, cpu = time.perf_counter(), time.process_time()
            _, start, cpu_start = self._stack.pop()
            self.add(name, now - start, cpu - cpu_start)
            if self._stack:                  # the enclosing phase resumes
                self._stack[-1][1], self._stack[-1][2] = now, cpu


CLOCK = PhaseClock()
"""The process's phase clock (:class:`PhaseClock`), filled by :mod:`mcqcl.execute.runner`."""


class StudyProgress:
    """The progress of one study run (see the module docstring)."""

    def __init__(self, quiet: bool = False, stream=None):
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._phase: str | None = None
        self._t0 = 0.0
        self._last = 0.0
        self._open_line = False

    # ---- the samples bar ----------------------------------------------------------
    def samples_bar(self, total_samples: int, total_cells: int):
        """A tqdm bar over the study's samples (None when quiet)."""
        if self.quiet:
            return None
        from tqdm import tqdm

        return tqdm(total=total_samples, unit="sample", unit_scale=True, file=self.stream,
                    desc=f"cells 0/{total_cells}", dynamic_ncols=True, smoothing=0.1,
                    mininterval=0.5)

    # ---- named phases -------------------------------------------------------------
    def _write(self, text: str, end: str = "\n") -> None:
        self.stream.write(text + end)
        self.stream.flush()

    def _finish(self) -> None:
        if self._phase is None:
            return
        seconds = time.perf_counter() - self._t0
        line = f"mcqcl: {self._phase} done ({seconds:.1f} s)"
        if self.tty and self._open_line:
            self._write("\r" + line + "\x1b[K")
        else:
            self._write(line)
        self._phase, self._open_line = None, False

    def phase(self, name: str) -> None:
        """Start the phase ``name`` (closing the one before)."""
        if self.quiet:
            return
        self._finish()
        self._phase, self._t0 = name, time.perf_counter()
        self._last = self._t0
        if self.tty:
            self._write(f"mcqcl: {name} ...", end="")
            self._open_line = True
        else:
            self._write(f"mcqcl: {name} ...")

    def step(self, name: str, done: int, total: int) -> None:
        """Within a counted phase: ``"plots 5/14"``."""
        if self.quiet:
            return
        if self._phase != name:
            self.phase(name)
        now = time.perf_counter()
        text = f"mcqcl: {name} {done}/{total}"
        if self.tty:
            self._write("\r" + text + "\x1b[K", end="")
            self._open_line = True
        elif done == total or now - self._last >= LOG_INTERVAL:
            self._write(text)
            self._last = now

    def close(self) -> None:
        """Close the last phase."""
        if not self.quiet:
            self._finish()

    def abandon(self) -> None:
        """End the open phase without calling it done (an error follows)."""
        if not self.quiet and self._open_line:
            self._write("")
        self._phase, self._open_line = None, False


__all__ = ["StudyProgress", "LOG_INTERVAL", "PhaseClock", "CLOCK"]
