"""The ``mcqcl`` command line: run, check, report, list, devices, points, quality,
plot-points, plot-spectrum, source."""
from __future__ import annotations

import argparse
import sys

from .errors import EXIT_FAIL, EXIT_INTERRUPTED, McqclError


def _cmd_run(args) -> int:
    from .config import load_study
    from .runner import run_study

    study = load_study(args.study)  # validates before anything is written
    out = run_study(study, args.out, device=args.device, resume=args.resume,
                    quiet=args.quiet, scheduler=args.scheduler)
    from .check import check_results, format_checks

    checks = check_results(out)
    if not args.quiet:
        print(f"results: {out}")
        if not checks.empty:
            print(format_checks(checks))
    return 0


def _cmd_check(args) -> int:
    from .check import check_results, format_checks

    checks = check_results(args.dir)
    print(format_checks(checks))
    return 0 if checks.empty or bool(checks.passed.all()) else EXIT_FAIL


def _cmd_report(args) -> int:
    from .report import write_report

    print(write_report(args.dir))
    return 0


def _cmd_list(args) -> int:
    from .registry import EXPR_PARAMS, INTEGRAND_FAMILIES, RANDOMIZATIONS, SAMPLERS

    print("samplers:")
    for s in SAMPLERS.values():
        kind = "extensible" if s.extensible else "per-N design"
        print(f"  {s.name:<16} {s.description} ({kind}); randomize: "
              f"{', '.join(s.randomizations)}")
    print("randomizations:")
    for r in RANDOMIZATIONS.values():
        print(f"  {r.name:<16} {r.description}")
    print("integrands:")
    for f in INTEGRAND_FAMILIES.values():
        print(f"  {f.name:<20} {f.description}; " +
              "; ".join(f"{k}: {v}" for k, v in f.params.items()))
    print(f"  {'<expr>':<20} user expression; " +
          "; ".join(f"{k}: {v}" for k, v in EXPR_PARAMS.items()))
    from .estimators import DOMAINS, ESTIMATORS, WARPS

    print("domains (an expression's 'domain'):")
    for dom in DOMAINS.values():
        print(f"  {dom.name:<16} {dom.description} ({dom.measure})")
    print("estimators:")
    for e in ESTIMATORS.values():
        print(f"  {e.name:<16} {e.description}")
    print("warps (proposals of is, mis, control_variate, antithetic):")
    for w in WARPS.values():
        params = "; ".join(f"{k}: {v}" for k, v in w.params.items())
        print(f"  {w.name:<20} [{', '.join(w.domains)}] {w.description}"
              + (f"; {params}" if params else ""))
    from . import scene

    print("scenes (an integrand {name, scene, strategy}; see the README's Scenes):")
    print(f"  strategies: {', '.join(scene.STRATEGIES)}")
    print(f"  bsdf: {'; '.join(f'{k} ({chr(44).join(v)})' for k, v in scene.BSDF_PARAMS.items())}")
    print(f"  lights: {', '.join(scene.LIGHT_KEYS)}; occluders: {', '.join(scene.OCCLUDER_KEYS)}; "
          f"medium: {', '.join(scene.MEDIUM_KEYS)}")
    return 0


def _cmd_devices(args) -> int:
    import pyopencl as cl

    from .device import has_fp64, select_device

    try:
        platforms = cl.get_platforms()
    except cl.Error:
        platforms = []
    if not platforms:
        select_device()  # raises the explanatory error
    default = select_device(args.device)
    for pi, p in enumerate(platforms):
        print(f"{pi}: {p.name} ({p.version})")
        for di, d in enumerate(p.get_devices()):
            mark = "*" if d.int_ptr == default.int_ptr else " "
            print(f"  {mark} {pi}:{di}: {d.name} [{cl.device_type.to_string(d.type)}], "
                  f"{d.max_compute_units} compute units, fp64: {'yes' if has_fp64(d) else 'no'}")
    print("(* = the device mcqcl uses; choose with --device or MCQCL_DEVICE)")
    return 0


def _cmd_points(args) -> int:
    import numpy as np

    from .api import points

    pts = points(args.sampler, args.n, args.d, randomize=args.randomize, seed=args.seed,
                 trial=args.trial, start=args.start, device=args.device)
    if args.plot:
        from .plots import point_set_plot

        point_set_plot(pts, path=args.plot, title=f"{args.sampler}/{args.randomize}, n={args.n}")
    if args.out and args.out.endswith(".npy"):
        np.save(args.out, pts)
    else:
        np.savetxt(args.out or sys.stdout, pts, fmt="%.17g", delimiter=",")
    return 0


def _cmd_quality(args) -> int:
    from .quality import quality_table

    table = quality_table(args.sampler, args.n, args.d, randomize=args.randomize,
                          seed=args.seed, trials=args.trials, device=args.device)
    wide = table.pivot_table(index=["sampler", "randomize", "d", "n", "trial"],
                             columns="metric", values="value").reset_index()
    wide.columns.name = None
    if args.out:
        wide.to_csv(args.out, index=False, float_format="%.17g")
    print(wide.to_string(index=False))
    return 0


def _cmd_source(args) -> int:
    from . import codegen
    from .config import load_study
    from .registry import resolve_integrand

    study = load_study(args.study)
    if not 0 <= args.cell < len(study.cells):
        raise McqclError(f"--cell: expected 0 .. {len(study.cells) - 1}, got {args.cell}")
    c = study.cells[args.cell]
    f = resolve_integrand(c.integrand_spec, c.d, reference=False)  # source only: no run
    from .engine import DEFAULT_LANES, lanes_for

    # exactly the program the engine builds: the points' dimension and lane count
    print(codegen.estimate_variant(c.sampler, c.randomize, f, c.sampler_d,
                                   lanes_for(c.sampler_d, DEFAULT_LANES)).source())
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mcqcl", description="OpenCL convergence studies of "
                                "Monte Carlo, quasi-Monte Carlo and quadrature.")
    from . import __version__

    p.add_argument("--version", action="version", version=f"mcqcl {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a study file")
    r.add_argument("study", help="study YAML file")
    r.add_argument("--out", help="output directory (default results/<name>/)")
    r.add_argument("--device", help="OpenCL device selector, e.g. 0:0 or pocl")
    r.add_argument("--resume", action="store_true", help="skip cells already complete")
    r.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    r.add_argument("--scheduler", metavar="ADDR",
                   help="run on Dask (pip install 'mcqcl[dask]'): a scheduler address such "
                        "as tcp://host:8786, or local:N for a LocalCluster of N worker "
                        "processes here; 'local' runs in-process (the default, unless the "
                        "study's executor says otherwise)")
    r.set_defaults(func=_cmd_run)

    c = sub.add_parser("check", help="check a finished study's expectations")
    c.add_argument("dir", help="results directory of 'mcqcl run'")
    c.set_defaults(func=_cmd_check)

    rp = sub.add_parser("report", help="(re)write DIR/report.md from a results directory")
    rp.add_argument("dir", help="results directory of 'mcqcl run'")
    rp.set_defaults(func=_cmd_report)

    sub.add_parser("list", help="samplers, randomizations, integrands").set_defaults(func=_cmd_list)

    d = sub.add_parser("devices", help="OpenCL platforms and devices")
    d.add_argument("--device", help="selector to resolve")
    d.set_defaults(func=_cmd_devices)

    pt = sub.add_parser("points", help="write points as CSV")
    pt.add_argument("sampler")
    pt.add_argument("--n", type=int, required=True)
    pt.add_argument("--d", type=int, required=True)
    pt.add_argument("--randomize", default="none")
    pt.add_argument("--seed", type=int, default=0)
    pt.add_argument("--trial", type=int, default=0)
    pt.add_argument("--start", type=int, default=0)
    pt.add_argument("--device")
    pt.add_argument("--out", help="FILE.csv or FILE.npy (default: CSV on stdout)")
    pt.add_argument("--plot", help="also write a scatter plot of dims 0,1 to this PNG")
    pt.set_defaults(func=_cmd_points)

    q = sub.add_parser("quality", help="discrepancies and t-value of a point set")
    q.add_argument("sampler")
    q.add_argument("--n", type=int, required=True)
    q.add_argument("--d", type=int, required=True)
    q.add_argument("--randomize", default="none")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--trials", type=int, default=1)
    q.add_argument("--device")
    q.add_argument("--out", help="also write the table as CSV")
    q.set_defaults(func=_cmd_quality)

    from .cli_plots import add_commands as add_plot_commands

    add_plot_commands(sub)  # plot-points, plot-spectrum

    s = sub.add_parser("source", help="print the generated kernel source of a cell")
    s.add_argument("study")
    s.add_argument("--cell", type=int, default=0, help="cell index in plan order")
    s.set_defaults(func=_cmd_source)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except McqclError as exc:
        print(f"mcqcl: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("mcqcl: interrupted; completed cells are kept (use --resume)", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
