"""Where a whole study's wall time goes (issue 18): the device, or the Python around it?

Runs ``mcqcl run <config> --quiet`` for each config in a fresh subprocess, twice: first on
a cold kernel cache (an empty ``POCL_CACHE_DIR`` and ``MCQCL_CACHE_DIR``: mcqcl keeps
no program binaries of its own, only PoCL's kernel cache and the scene references in
``MCQCL_CACHE_DIR``), then warm (the same cache directories, now filled). It prints the
phase breakdown that :data:`mcqcl.execute.progress.CLOCK` recorded in the child:

- import: interpreter start-up and the imports before the study is planned (the parent's
  wall time less the child's time inside ``main``, plus the runner's imports);
- plan (load, validate and plan the study, limits), setup (the OpenCL context),
  build (every program built and first-launched), device (the cells' fused passes,
  the host work inside them included), io (cells, trials.csv, the tables, run.json),
  analysis (summary, slopes, bootstrap, accuracy, crossover, variance table; its CSV
  writes are io), plots, report (report.md, report.html, the checks), other (the rest);
and the goals' ratios, measured in the same run:

- warm: (wall - device) / wall <= 20% (everything that is not a device pass);
- cold: build / wall <= 25%.

    python benchmarks/bench_study.py [--configs quickstart lecture] [--modes cold warm]
                                     [--json results.json] [--keep DIR]

``--keep DIR`` keeps each run's results in DIR/<config>-<mode>/ (to compare trials.csv
with ``tools/compare_trials.py``). The machine is shared and its speed drifts: compare
runs made close together.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PHASES = ["import", "plan", "setup", "build", "device", "io", "analysis", "plots",
          "report", "other"]
GOAL_OVERHEAD = 0.20
GOAL_BUILD = 0.25

_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from mcqcl.cli import main
from mcqcl.execute.progress import CLOCK
t1 = time.perf_counter()
rc = main(["run", sys.argv[1], "--out", sys.argv[2], "--quiet"])
t2 = time.perf_counter()
import resource
ru = resource.getrusage(resource.RUSAGE_SELF)
rc_ = resource.getrusage(resource.RUSAGE_CHILDREN)   # child processes (the fork server's
from mcqcl.report.plots import worker_cpu_seconds   # workers are not: they report theirs)
json.dump({"rc": rc, "cli_import": t1 - t0, "main": t2 - t1, "times": CLOCK.times,
           "cpu": CLOCK.cpu, "cpu_total": ru.ru_utime + ru.ru_stime,
           "cpu_workers": rc_.ru_utime + rc_.ru_stime + worker_cpu_seconds()},
          open(sys.argv[3], "w"))
"""


def run_one(config: Path, out: Path, env: dict) -> dict:
    """One study in a fresh interpreter; its phase times and wall seconds."""
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as fh:
        dump = Path(fh.name)
    try:
        t = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", _CHILD, str(config), str(out),
                               str(dump)], env=env, cwd=ROOT, capture_output=True,
                              text=True)
        wall = time.perf_counter() - t
        if proc.returncode != 0:
            raise SystemExit(f"{config.name}: exit {proc.returncode}\n{proc.stderr[-3000:]}")
        child = json.loads(dump.read_text())
    finally:
        dump.unlink(missing_ok=True)
    times = dict(child["times"])
    phases = {p: times.pop(p, 0.0) for p in PHASES if p not in ("import", "other")}
    # the imports: interpreter start-up and everything before main() ran, plus the
    # runner's module imports inside main() (timed as "import")
    phases["import"] = wall - child["main"] + times.pop("import", 0.0)
    extra = times  # quality, tolerance, ... (none in the shipped benchmark configs)
    phases["other"] = max(0.0, child["main"] - sum(child["times"].values()))
    for k, v in extra.items():
        phases["other"] += v
    cpu = {p: child["cpu"].get(p, 0.0) for p in PHASES if p not in ("import", "other")}
    cpu["import"] = child["cpu"].get("import", 0.0)
    cpu["other"] = sum(v for k, v in child["cpu"].items() if k not in cpu)
    try:
        build = json.loads((out / "run.json").read_text())["build"]
        programs, compile_s = build["programs"], build["seconds"]
        helped, procs = build.get("helped", 0), build.get("processes", 1)
    except (OSError, KeyError, TypeError, ValueError):
        programs = compile_s = helped = procs = None
    return {"wall": wall, "phases": phases, "cpu": cpu, "cpu_total": child["cpu_total"],
            "cpu_workers": child["cpu_workers"], "programs": programs,
            "compile_seconds": compile_s, "helped": helped,
            "processes": procs}


def import_floor(env: dict, repeats: int = 3) -> float:
    """Median wall seconds of a fresh interpreter importing what any run needs (numpy,
    pandas, pyopencl): the part of the import phase no change to mcqcl removes."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import numpy, pandas, pyopencl"], env=env,
                       check=True)
        times.append(time.perf_counter() - t)
    return sorted(times)[len(times) // 2]


def _row(name: str, r: dict) -> str:
    ph = r["phases"]
    cells = " ".join(f"{ph[p]:7.2f}" for p in PHASES)
    over = (r["wall"] - ph["device"]) / r["wall"]
    build = ph["build"] / r["wall"]
    return f"{name:<17} {r['wall']:7.2f} {cells} {over:6.0%} {build:6.0%}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--configs", nargs="+", default=["quickstart", "lecture"])
    ap.add_argument("--modes", nargs="+", default=["cold", "warm"],
                    choices=["cold", "warm"])
    ap.add_argument("--json", help="write the measurements to this file")
    ap.add_argument("--keep", help="keep each run's results under this directory")
    ap.add_argument("--cache", help="for --modes warm alone: the kernel cache to use as it "
                    "is, 'default' for PoCL's own (no unmeasured run to fill a new one)")
    args = ap.parse_args(argv)
    results: dict[str, dict] = {}
    header = (f"{'config/mode':<17} {'wall':>7} " + " ".join(f"{p:>7}" for p in PHASES)
              + f" {'!dev':>6} {'build':>6}")
    print("seconds per phase (exclusive); !dev = (wall - device) / wall, "
          "build = build / wall")
    print(header)
    for name in args.configs:
        config = Path(name) if name.endswith((".yaml", ".yml")) else ROOT / "configs" / f"{name}.yaml"
        given = args.cache is not None and args.modes == ["warm"]
        cache = Path(tempfile.mkdtemp(prefix="bench_study_cache_"))
        try:
            env = dict(os.environ, POCL_CACHE_DIR=str(cache / "pocl"),
                       MCQCL_CACHE_DIR=str(cache / "mcqcl"),
                       PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
            (cache / "pocl").mkdir()
            if given and args.cache == "default":
                env.pop("POCL_CACHE_DIR")
                env.pop("MCQCL_CACHE_DIR")
            elif given:
                env.update(POCL_CACHE_DIR=str(Path(args.cache) / "pocl"),
                           MCQCL_CACHE_DIR=str(Path(args.cache) / "mcqcl"))
            modes = list(args.modes)
            if modes == ["warm"] and not given:   # fill the cache first, unmeasured
                with tempfile.TemporaryDirectory() as tmp:
                    run_one(config, Path(tmp) / "out", env)
            for mode in sorted(modes, key=["cold", "warm"].index):
                with tempfile.TemporaryDirectory() as tmp:
                    out = (Path(args.keep) / f"{config.stem}-{mode}" if args.keep
                           else Path(tmp) / "out")
                    if out.exists():
                        shutil.rmtree(out)
                    r = run_one(config, out, env)
                results[f"{config.stem}/{mode}"] = r
                print(_row(f"{config.stem}/{mode}", r), flush=True)
        finally:
            shutil.rmtree(cache, ignore_errors=True)
    print()
    print("CPU seconds of the child process per phase (all its threads; import: the "
          "runner's imports only; total: the whole process; workers: its plot worker "
          "and build helper processes)")
    print(f"{'config/mode':<17} {'total':>7} " + " ".join(f"{p:>7}" for p in PHASES)
          + f" {'workers':>7}")
    for key, r in results.items():
        print(f"{key:<17} {r['cpu_total']:7.2f} "
              + " ".join(f"{r['cpu'][p]:7.2f}" for p in PHASES)
              + f" {r['cpu_workers']:7.2f}")
    print()
    print("goals:")
    for key, r in results.items():
        ph = r["phases"]
        if key.endswith("/warm"):
            ratio = (r["wall"] - ph["device"]) / r["wall"]
            print(f"  {key:<17} not device pass {ratio:6.1%} of {r['wall']:6.2f} s "
                  f"(goal <= {GOAL_OVERHEAD:.0%}): {'met' if ratio <= GOAL_OVERHEAD else 'NOT met'}")
        else:
            ratio = ph["build"] / r["wall"]
            print(f"  {key:<17} builds          {ratio:6.1%} of {r['wall']:6.2f} s "
                  f"(goal <= {GOAL_BUILD:.0%}): {'met' if ratio <= GOAL_BUILD else 'NOT met'}")
    floor = import_floor(dict(os.environ))
    print()
    print("floors on this machine, measured in this run:")
    print(f"  import: a fresh python importing numpy, pandas, pyopencl: {floor:.2f} s "
          "(median of 3)")
    for key, r in results.items():
        if key.endswith("/warm") and r.get("programs"):
            ph = r["phases"]
            each = ph["build"] / r["programs"]
            rest = (r["wall"] - ph["device"] - floor - ph["build"]) / r["wall"]
            fixed = floor + ph["build"]
            least = fixed / (ph["device"] + fixed)
            print(f"  {key:<17} {r['programs']} programs at {1e3 * each:.0f} ms each (PoCL's "
                  f"cache hits, which PoCL serialises); without them and the import "
                  f"floor, not device pass {rest:.0%}; with only them: >= {least:.0%} "
                  f"(goal {GOAL_OVERHEAD:.0%}: "
                  f"{'below this floor' if least > GOAL_OVERHEAD else 'above it'})")
        elif key.endswith("/cold") and r.get("programs") and r.get("compile_seconds"):
            ph = r["phases"]
            each = r["compile_seconds"] / r["programs"]
            procs = r["processes"] or 1
            least = r["programs"] * each / procs
            share = least / (least + r["wall"] - ph["build"])
            print(f"  {key:<17} {r['programs']} programs at {each:.2f} s each to compile "
                  f"({r['helped']} by a build helper), {procs} build processes: builds "
                  f">= {least:.1f} s, >= {share:.0%} of this run's wall time beside the "
                  f"rest of it (goal {GOAL_BUILD:.0%}: "
                  f"{'below this floor' if share > GOAL_BUILD else 'above it'})")
    if args.json:
        for r in results.values():
            r["import_floor"] = floor
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
