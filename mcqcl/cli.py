"""The ``mcqcl`` command line: run, check, report, list, list-cells, devices, points,
quality, plot-points, plot-spectrum, gallery, source."""
from __future__ import annotations

import argparse
import os
import sys

from .errors import EXIT_FAIL, EXIT_INTERRUPTED, EXIT_PIPE, EXIT_USAGE, McqclError, short


def _positive(kind, what: str):
    """An argparse type: a positive number (``1e12`` allowed for counts)."""
    def parse(text: str):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not 0 < value < float("inf"):
            raise argparse.ArgumentTypeError(f"expected a positive {what}, got {text!r}")
        if kind is int:
            if value != int(value):
                raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
            return int(text) if text.strip().isdigit() else int(value)
        return value
    return parse


def _cmd_run(args) -> int:
    from .execute.progress import CLOCK, StudyProgress

    with CLOCK.timed("import"):
        from .study.config import load_study
        from .execute.runner import run_study

    from .execute.lecture import file_kind

    if file_kind(args.study) is not None:  # a study with a 'kind' (docs/lecture.md)
        return _run_kind(args)
    planning = StudyProgress(args.quiet)
    # validates before anything is written (designs of the rules, scene references)
    planning.phase("planning the study")
    try:
        with CLOCK.timed("plan"):
            study = load_study(args.study, trusted_code=args.trusted_code)
    except BaseException:
        planning.abandon()
        raise
    planning.close()
    if args.dry_run:
        from .study.dryrun import dry_run_table

        print(dry_run_table(study, probe=args.probe, device=args.device))
        return 0
    if not args.quiet:
        from .study.dryrun import remapped_cells

        moved = remapped_cells(study)
        if moved:
            print(f"mcqcl: note: {moved} cell(s) use an N other than the one requested "
                  f"(fixed-size designs); 'mcqcl run {args.study} --dry-run' lists them",
                  file=sys.stderr)
    memory = None if args.max_memory is None else int(args.max_memory * (1 << 30))
    out = run_study(study, args.out, device=args.device, resume=args.resume,
                    quiet=args.quiet, scheduler=args.scheduler, force=args.force,
                    max_samples=args.max_samples, max_memory=memory)
    with CLOCK.timed("report"):
        return _verdict(out, args)


def _verdict(out, args) -> int:
    """After a run: print where the results are and the expectations' table (unless
    --quiet); exit 1 with --check when one fails."""
    from .analysis.check import check_results, format_checks

    checks = check_results(out)
    if not args.quiet:
        print(f"results: {out}")
        if not checks.empty:
            print(format_checks(checks))
    if args.check and not checks.empty and not bool(checks.passed.all()):
        return EXIT_FAIL
    return 0


def _run_kind(args) -> int:
    """``mcqcl run`` of a study with a ``kind`` (mcqcl.execute.lecture): no cells to plan, resume
    or distribute."""
    from .execute.lecture import run

    for flag, given in (("--dry-run", args.dry_run), ("--resume", args.resume),
                        ("--scheduler", args.scheduler is not None)):
        if given:
            raise McqclError(f"{flag}: not available for a study with a 'kind' (it has no "
                             "cells); run it without")
    out = run(args.study, args.out, device=args.device, force=args.force, quiet=args.quiet)
    return _verdict(out, args)


def _write_output(target: str, text: str) -> None:
    """Write ``text`` to the file ``target``, or to stdout for ``-``."""
    if target == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    from pathlib import Path

    path = Path(target)
    try:
        if path.parent != Path(""):
            path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    except OSError as exc:
        raise McqclError(f"cannot write {target}: {exc.strerror or exc}") from None


def _cmd_check(args) -> int:
    import json

    from .analysis.check import check_results, format_checks, junit_xml, verdict_json

    checks = check_results(args.dir)
    doc = verdict_json(args.dir, checks)
    if args.junit:
        _write_output(args.junit, junit_xml(doc))
    if args.json:
        _write_output(args.json, json.dumps(doc, indent=2, allow_nan=False) + "\n")
    # With a machine-readable document on stdout, the table goes to stderr.
    to_stdout = "-" not in (args.json, args.junit)
    print(format_checks(checks), file=sys.stdout if to_stdout else sys.stderr)
    return 0 if checks.empty or bool(checks.passed.all()) else EXIT_FAIL


def _cmd_report(args) -> int:
    from .report.markdown import write_report

    print(write_report(args.dir))
    if args.html:
        from .report.html import write_html_report

        print(write_html_report(args.dir))
    return 0


def _list_samplers() -> None:
    from .catalog.registry import SAMPLERS

    print("samplers:")
    for s in SAMPLERS.values():
        kind = "extensible" if s.extensible else "per-N design"
        print(f"  {s.name:<16} {s.description} ({kind}); randomize: "
              f"{', '.join(s.randomizations)}")


def _list_randomizations() -> None:
    from .catalog.registry import RANDOMIZATIONS

    print("randomizations:")
    for r in RANDOMIZATIONS.values():
        print(f"  {r.name:<16} {r.description}")


def _list_integrands() -> None:
    from .catalog.registry import EXPR_PARAMS, INTEGRAND_FAMILIES

    print("integrands:")
    for f in INTEGRAND_FAMILIES.values():
        print(f"  {f.name:<20} {f.description}; " +
              "; ".join(f"{k}: {v}" for k, v in f.params.items()))
    print(f"  {'<expr>':<20} user expression; " +
          "; ".join(f"{k}: {v}" for k, v in EXPR_PARAMS.items()))


def _list_domains() -> None:
    from .catalog.estimators import DOMAINS

    print("domains (an expression's 'domain'):")
    for dom in DOMAINS.values():
        print(f"  {dom.name:<16} {dom.description} ({dom.measure})")


def _list_estimators() -> None:
    from .catalog.estimators import ESTIMATORS

    print("estimators:")
    for e in ESTIMATORS.values():
        print(f"  {e.name:<16} {e.description}")


def _list_warps() -> None:
    from .catalog.estimators import WARPS

    print("warps (proposals of is, mis, control_variate, antithetic):")
    for w in WARPS.values():
        params = "; ".join(f"{k}: {v}" for k, v in w.params.items())
        print(f"  {w.name:<20} [{', '.join(w.domains)}] {w.description}"
              + (f"; {params}" if params else ""))


def _list_scenes() -> None:
    from .catalog import scene

    print("scenes (an integrand {name, scene, strategy}; see docs/scenes.md):")
    print(f"  strategies: {', '.join(scene.STRATEGIES)}")
    print(f"  bsdf: {'; '.join(f'{k} ({chr(44).join(v)})' for k, v in scene.BSDF_PARAMS.items())}")
    print(f"  lights: {', '.join(scene.LIGHT_KEYS)}; occluders: {', '.join(scene.OCCLUDER_KEYS)}; "
          f"medium: {', '.join(scene.MEDIUM_KEYS)}")


LIST_SECTIONS = {"samplers": _list_samplers, "randomizations": _list_randomizations,
                 "integrands": _list_integrands, "domains": _list_domains,
                 "estimators": _list_estimators, "warps": _list_warps,
                 "scenes": _list_scenes}
"""What ``mcqcl list [WHAT]`` prints, in order."""


def _cmd_list(args) -> int:
    import difflib

    for name in args.what:
        if name not in LIST_SECTIONS:
            near = difflib.get_close_matches(name, LIST_SECTIONS, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise McqclError(f"list: no section {short(name)}; {hint}choose from "
                             f"{', '.join(LIST_SECTIONS)}")
    for name in args.what or list(LIST_SECTIONS):
        LIST_SECTIONS[name]()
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
        from .report.plots import point_set_plot

        point_set_plot(pts, path=args.plot, title=f"{args.sampler}/{args.randomize}, n={args.n}")
    if args.out and args.out.endswith(".npy"):
        np.save(args.out, pts)
    else:
        np.savetxt(args.out or sys.stdout, pts, fmt="%.17g", delimiter=",")
    return 0


def _sig(v) -> str:
    """4 significant digits (a table of discrepancies spans many decades)."""
    import math

    if isinstance(v, float) and math.isnan(v):
        return "nan"
    if isinstance(v, float) and v == int(v) and abs(v) < 1e6:
        return str(int(v))
    return f"{v:.4g}"


def _cmd_quality(args) -> int:
    from .quality import quality_table

    table = quality_table(args.sampler, args.n, args.d, randomize=args.randomize,
                          seed=args.seed, trials=args.trials, device=args.device)
    wide = table.pivot_table(index=["sampler", "randomize", "d", "n", "trial"],
                             columns="metric", values="value", dropna=False).reset_index()
    wide.columns.name = None
    if args.star:
        from .api import points
        from .quality import star_discrepancy

        values, kinds = [], []
        for trial in wide["trial"]:
            x = points(args.sampler, args.n, args.d, randomize=args.randomize,
                       seed=args.seed, trial=int(trial), device=args.device)
            value, kind = star_discrepancy(x)
            values.append(value)
            kinds.append(kind)
        wide["star"] = values
        wide["star_kind"] = kinds
    if args.out:
        wide.to_csv(args.out, index=False, float_format="%.17g")
    print(wide.to_string(index=False, float_format=_sig))
    return 0


def _cell_rows(study) -> list[list[str]]:
    rows = []
    for i, c in enumerate(study.cells_in_yaml_order()):
        ns = sorted(c.ns)
        rows.append([str(i), c.sampler, c.randomize, c.integrand, str(c.d), c.estimator,
                     str(c.trials), f"{ns[0]}..{ns[-1]} ({len(ns)})", f"{c.steps:.3g}",
                     c.cell_id])
    return rows


def _cmd_list_cells(args) -> int:
    from .study.config import load_study

    study = load_study(args.study, trusted_code=args.trusted_code)
    header = ["cell", "sampler", "randomize", "integrand", "d", "estimator", "trials",
              "N (count)", "samples", "cell_id"]
    rows = [header] + _cell_rows(study)
    widths = [max(len(r[j]) for r in rows) for j in range(len(header))]
    for r in rows:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip())
    return 0


def _cmd_source(args) -> int:
    from . import codegen
    from .study.config import load_study
    from .catalog.integrands import resolve_integrand

    study = load_study(args.study, trusted_code=args.trusted_code)
    cells = study.cells_in_yaml_order()
    if not 0 <= args.cell < len(cells):
        raise McqclError(f"--cell: expected 0 .. {len(cells) - 1} (see 'mcqcl list-cells "
                         f"{args.study}'), got {args.cell}")
    c = cells[args.cell]
    f = resolve_integrand(c.integrand_spec, c.d, reference=False)  # source only: no run
    from .engine import DEFAULT_LANES, lanes_for

    # exactly the program the engine builds: the points' dimension and lane count
    print(codegen.estimate_variant(c.sampler, c.randomize, f, c.sampler_d,
                                   lanes_for(c.sampler_d, DEFAULT_LANES)).source())
    return 0


class Parser(argparse.ArgumentParser):
    """argparse with a suggestion for a mistyped verb or choice ("did you mean 'run'?")."""

    def error(self, message):
        import difflib
        import re

        m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if m:
            options = re.findall(r"'([^']*)'", m.group(2))
            near = difflib.get_close_matches(m.group(1), options, n=1)
            if near:
                message += f"; did you mean {near[0]!r}?"
        super().error(message)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, unless it is None, False or already in the help."""

    def _get_help_string(self, action):
        text = action.help or ""
        if (action.default is None or action.default is argparse.SUPPRESS
                or action.nargs == 0 or "default" in text or not action.option_strings):
            return text
        return super()._get_help_string(action)


TRUSTED_HELP = ("allow raw OpenCL C ('opencl' keys) in the study: it runs inside this "
                "process, so only for a study you trust (docs/expressions.md)")


def build_parser() -> argparse.ArgumentParser:
    from .catalog.registry import RANDOMIZATIONS, SAMPLERS

    p = Parser(prog="mcqcl", description="OpenCL convergence studies of "
                                "Monte Carlo, quasi-Monte Carlo and quadrature.",
                                epilog="exit codes: 0 ok, 1 an expectation failed, 2 bad "
                                "input, 3 device or kernel build, 4 check on an "
                                "incomplete run, 130 interrupted, 141 closed pipe; "
                                "'mcqcl VERB --help' describes each verb",
                                formatter_class=HelpFormatter)
    from . import __version__

    p.add_argument("--version", action="version", version=f"mcqcl {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="VERB")
    samplers = list(SAMPLERS)
    randomizations = list(RANDOMIZATIONS)
    device_help = ("OpenCL device: P or P:D indices or a name substring such as pocl "
                   "(default: MCQCL_DEVICE, else PoCL's CPU device; see 'mcqcl devices')")

    r = sub.add_parser("run", help="run a study file",
                       description="Run a study: every cell's trials, then the tables, "
                       "plots, report.md and report.html in the output directory. Exits 0 "
                       "even when an expectation fails, unless --check is given.")
    r.add_argument("study", help="study YAML file")
    r.add_argument("--out", metavar="DIR", help="output directory (default results/<name>/)")
    r.add_argument("--device", metavar="SEL", help=device_help)
    r.add_argument("--resume", action="store_true",
                   help="continue a run of the same study in --out: keep its valid cells, "
                        "run the rest")
    r.add_argument("--force", action="store_true",
                   help="replace the mcqcl results in --out (of any study); the old "
                        "results stay until the new run is complete")
    from .limits import DEFAULT_MAX_MEMORY, DEFAULT_MAX_SAMPLES

    r.add_argument("--max-samples", type=_positive(int, "number of samples"),
                   metavar="N", help=f"refuse a study of more samples in total (default "
                                     f"{DEFAULT_MAX_SAMPLES:.0e})")
    r.add_argument("--max-memory", type=_positive(float, "size in GiB"), metavar="GIB",
                   help=f"refuse a pass needing more host memory (default "
                        f"{DEFAULT_MAX_MEMORY >> 30} GiB)")
    r.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    r.add_argument("--check", action="store_true",
                   help="exit 1 when an expectation fails (as 'mcqcl check' does); "
                        "without it a finished run exits 0")
    r.add_argument("--dry-run", action="store_true",
                   help="print the planned cells (YAML order, with the index 'mcqcl source "
                        "--cell' takes), the N each will really use, samples, an estimated "
                        "time and warnings; run nothing, write nothing")
    r.add_argument("--probe", action="store_true",
                   help="with --dry-run: build each program and time a short pass to "
                        "estimate the time (else a nominal rate)")
    r.add_argument("--scheduler", metavar="ADDR",
                   help="run on Dask (pip install 'mcqcl[dask]', from a clone "
                        "'.[dask]'): a scheduler address such as tcp://host:8786, or "
                        "local:N for a LocalCluster of N worker processes here; 'local' "
                        "runs in-process (the default, unless the study's executor says "
                        "otherwise)")
    r.add_argument("--trusted-code", action="store_true", help=TRUSTED_HELP)
    r.set_defaults(func=_cmd_run)

    c = sub.add_parser("check", help="check a finished study's expectations",
                       description="Re-evaluate the study's expect entries against "
                       "DIR/slopes.csv: a table per matched cell, a summary line, and "
                       "optionally JUnit XML and JSON for CI. Exit 0 when every "
                       "expectation holds, 1 when one fails. Expectations are numbered "
                       "from 1, as in report.md.")
    c.add_argument("dir", help="results directory of 'mcqcl run'")
    c.add_argument("--junit", metavar="FILE",
                   help="also write JUnit XML: one test case per expectation ('-': stdout)")
    c.add_argument("--json", metavar="FILE",
                   help="also write the verdicts as JSON ('-': stdout; the table then "
                        "goes to stderr)")
    c.set_defaults(func=_cmd_check)

    rp = sub.add_parser("report", help="(re)write DIR/report.md from a results directory",
                        description="Rewrite DIR/report.md (and with --html DIR/report.html) "
                        "from the results directory's files; no device needed.")
    rp.add_argument("dir", help="results directory of 'mcqcl run'")
    rp.add_argument("--html", action="store_true",
                    help="also write DIR/report.html, one self-contained page")
    rp.set_defaults(func=_cmd_report)

    ls = sub.add_parser("list", help="samplers, randomizations, integrands, estimators, scenes",
                        description="Everything a study file can name (all sections, or "
                        "the ones named).")
    ls.add_argument("what", nargs="*", metavar="WHAT",
                    help=f"sections to print: {', '.join(LIST_SECTIONS)} (default: all)")
    ls.set_defaults(func=_cmd_list)

    lc = sub.add_parser("list-cells", help="the cells of a study, with their index",
                        description="The cells a study runs, in the study file's order "
                        "(samplers, then integrands, dims, estimators), with the index "
                        "'mcqcl source --cell' takes. Runs nothing.")
    lc.add_argument("study", help="study YAML file")
    lc.add_argument("--trusted-code", action="store_true", help=TRUSTED_HELP)
    lc.set_defaults(func=_cmd_list_cells)

    d = sub.add_parser("devices", help="OpenCL platforms and devices",
                       description="OpenCL platforms and devices; the one mcqcl uses is "
                       "starred.")
    d.add_argument("--device", metavar="SEL", help="selector to resolve (" + device_help
                   + ")")
    d.set_defaults(func=_cmd_devices)

    pt = sub.add_parser("points", help="write points as CSV",
                        description="Points start .. start+n-1 of a sampler in [0,1)^d, "
                        "as CSV (one point per line) or .npy.")
    pt.add_argument("sampler", choices=samplers, metavar="SAMPLER",
                    help="one of " + ", ".join(samplers))
    pt.add_argument("--n", type=int, required=True, help="number of points (required)")
    pt.add_argument("--d", type=int, required=True, help="dimension (required)")
    pt.add_argument("--randomize", default="none", choices=randomizations, metavar="R",
                    help="randomization, one of " + ", ".join(randomizations) +
                         " (which a sampler allows: 'mcqcl list')")
    pt.add_argument("--seed", type=int, default=0, help="the study seed")
    pt.add_argument("--trial", type=int, default=0,
                    help="trial whose randomization is drawn")
    pt.add_argument("--start", type=int, default=0,
                    help="index of the first point (extensible samplers only)")
    pt.add_argument("--device", metavar="SEL", help=device_help)
    pt.add_argument("--out", metavar="FILE",
                    help="FILE.csv or FILE.npy (default: CSV on stdout)")
    pt.add_argument("--plot", metavar="FILE",
                    help="also write a scatter plot of dims 0,1 to this PNG")
    pt.set_defaults(func=_cmd_points)

    q = sub.add_parser("quality", help="discrepancies and t-value of a point set",
                       description="The L2-star, centered, wrap-around and mixture "
                       "discrepancies, the star discrepancy and the t-value (Sobol) of "
                       "one or more randomizations of a point set; 4 significant digits.")
    q.add_argument("sampler", choices=samplers, metavar="SAMPLER",
                   help="one of " + ", ".join(samplers))
    q.add_argument("--n", type=int, required=True, help="number of points (required)")
    q.add_argument("--d", type=int, required=True, help="dimension (required)")
    q.add_argument("--randomize", default="none", choices=randomizations, metavar="R",
                   help="randomization, one of " + ", ".join(randomizations))
    q.add_argument("--seed", type=int, default=0, help="the study seed")
    q.add_argument("--trials", type=int, default=1,
                   help="randomizations (trials 0 .. T-1), one row each")
    q.add_argument("--no-star", dest="star", action="store_false",
                   help="skip the star discrepancy (exact up to 2^24 grid cells, else a "
                        "lower bound from a local search; column star_kind)")
    q.add_argument("--device", metavar="SEL", help=device_help)
    q.add_argument("--out", metavar="FILE",
                   help="also write the table as CSV (full precision)")
    q.set_defaults(func=_cmd_quality)

    from .report.cli_plots import add_commands as add_plot_commands

    add_plot_commands(sub)  # plot-points, plot-spectrum, gallery

    s = sub.add_parser("source", help="print the generated kernel source of a cell",
                       description="The OpenCL C program the engine builds for one cell.")
    s.add_argument("study", help="study YAML file")
    s.add_argument("--cell", type=int, default=0,
                   help="cell index in the study file's order, as 'mcqcl list-cells' "
                        "prints it")
    s.add_argument("--trusted-code", action="store_true", help=TRUSTED_HELP)
    s.set_defaults(func=_cmd_source)
    for verb in sub.choices.values():
        verb.formatter_class = HelpFormatter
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
    except BrokenPipeError:
        # The reader went away (`mcqcl list | head -1`): no traceback; stdout goes to
        # /dev/null so the interpreter's final flush cannot fail again.
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        return EXIT_PIPE
    except OSError as exc:  # the file system refused (disk full, permissions)
        where = f" {exc.filename}" if exc.filename else ""
        print(f"mcqcl: error:{where} {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
