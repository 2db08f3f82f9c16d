"""The ``mcqcl plot-points``, ``mcqcl plot-spectrum`` and ``mcqcl gallery`` subcommands (figures of
:mod:`mcqcl.report.qualityplots`). Kept apart from :mod:`mcqcl.cli` so that building the parser
imports no plotting code."""
from __future__ import annotations

import argparse

from ..errors import McqclError


def _pair(text: str) -> tuple[int, int]:
    parts = text.split(",")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise argparse.ArgumentTypeError(f"expected I,J (1-based dimensions), got {text!r}")
    return int(parts[0]), int(parts[1])


def _cmd_plot_points(args) -> int:
    from .qualityplots import projections, worst_projections_plot
    from ..api import points

    title = f"{args.sampler}, n = {args.n}, d = {args.d}: 2-D projections"
    if args.worst is not None:
        if args.pairs is not None:
            raise McqclError("--worst picks the pairs: give --pairs or --worst, not both")
        if args.worst < 1:
            raise McqclError(f"--worst: expected an integer >= 1, got {args.worst}")
        if args.d < 2:
            raise McqclError(f"--worst: a 2-D projection needs --d >= 2, got {args.d}")
        _, table = worst_projections_plot(
            [(args.sampler, args.d, args.randomize)], args.n, top=args.worst,
            metric=args.metric, seed=args.seed, trial=args.trial, path=args.out,
            title=title.replace("2-D projections", f"the {args.worst} worst 2-D projections "
                                f"of {args.randomize[0]} by {args.metric}"),
            device=args.device)
        for (i, j), rows in table.groupby(["i", "j"], sort=False):
            scores = ", ".join(f"{r}: {v:.4g}" for r, v in zip(rows["randomize"], rows["score"]))
            print(f"dims {i + 1},{j + 1}: {args.metric} {scores}")
        return 0
    pairs = args.pairs or [(1, 2)]
    for i, j in pairs:
        if not (1 <= i <= args.d and 1 <= j <= args.d):
            raise McqclError(f"--pairs: {i},{j} is outside the dimensions 1 .. {args.d} "
                             "(pairs are 1-based)")
    sets = {f"{args.sampler}/{r}": points(args.sampler, args.n, args.d, randomize=r,
                                          seed=args.seed, trial=args.trial,
                                          device=args.device)
            for r in args.randomize}
    projections(sets, [(i - 1, j - 1) for i, j in pairs], path=args.out, title=title)
    return 0


def _cmd_plot_spectrum(args) -> int:
    from ..device import get_device
    from .qualityplots import sampler_sets, spectrum_plot

    dev = get_device(args.device)
    sets = {}
    for name in args.sampler:
        sampler, _, randomize = name.partition("/")
        randomize = randomize or args.randomize
        sets[f"{sampler}/{randomize}"] = sampler_sets(sampler, args.n, 2, randomize=randomize,
                                                      seed=args.seed, trials=args.trials,
                                                      device=dev)
    spectrum_plot(sets, resolution=args.resolution, path=args.out,
                  title=f"Fourier power spectra, n = {args.n}")
    return 0


def _cmd_gallery(args) -> int:
    from .gallery import write_gallery

    for path in write_gallery(args.outdir, device=args.device, only=args.only):
        print(path)
    return 0


DEVICE_HELP = ("OpenCL device: P or P:D indices or a name substring such as pocl "
               "(default: MCQCL_DEVICE, else PoCL's CPU device; see 'mcqcl devices')")


def add_commands(sub) -> None:
    """Add ``plot-points``, ``plot-spectrum`` and ``gallery`` to the ``mcqcl`` subparsers."""
    pp = sub.add_parser("plot-points", help="PNG of 2-D projections of a point set",
                        description="Scatter plots of the projections of a point set on "
                        "pairs of dimensions; one row per randomization.")
    pp.add_argument("sampler", help="sampler name ('mcqcl list')")
    pp.add_argument("--n", type=int, required=True, help="number of points (required)")
    pp.add_argument("--d", type=int, required=True, help="dimension (required)")
    pp.add_argument("--pairs", type=_pair, nargs="+", default=None, metavar="I,J",
                    help="1-based dimension pairs, e.g. --pairs 9,10 19,20 29,30 "
                         "(default 1,2, or the --worst ones)")
    pp.add_argument("--worst", type=int, metavar="K",
                    help="instead of --pairs: the K pairs whose projections of the first "
                         "randomization have the largest --metric discrepancy (every pair "
                         "up to d = 1000 at n = 256, else (j, j+1..j+4) and pairs of 128 "
                         "random dimensions); titles give each row's score")
    pp.add_argument("--metric", default="centered",
                    choices=["centered", "l2_star", "wrap_around", "mixture"],
                    help="discrepancy that ranks the pairs with --worst (default centered)")
    pp.add_argument("--randomize", nargs="+", default=["none"], metavar="R",
                    help="one or more randomizations, one row each (default none)")
    pp.add_argument("--seed", type=int, default=0, help="the study seed (default 0)")
    pp.add_argument("--trial", type=int, default=0,
                    help="trial whose randomization is drawn (default 0)")
    pp.add_argument("--device", metavar="SEL", help=DEVICE_HELP)
    pp.add_argument("--out", required=True, metavar="FILE", help="FILE.png (required)")
    pp.set_defaults(func=_cmd_plot_points)

    ps = sub.add_parser("plot-spectrum", help="PNG of the Fourier power spectrum of 2-D "
                        "point sets", description="Per sampler: a scatter of trial 0, the "
                        "periodogram averaged over trials (log scale) and its radial "
                        "average.")
    ps.add_argument("sampler", nargs="+",
                    help="sampler names, one row each; NAME/RANDOMIZE picks a "
                         "randomization per row (e.g. sobol/owen)")
    ps.add_argument("--n", type=int, required=True, help="number of points (required)")
    ps.add_argument("--randomize", default="none",
                    help="randomization of the samplers named without one (default none)")
    ps.add_argument("--trials", type=int, default=16,
                    help="point sets averaged (default 16; 1 for a deterministic set)")
    ps.add_argument("--resolution", type=int, default=64,
                    help="R: frequencies in [-R/2, R/2)^2 (even, default 64)")
    ps.add_argument("--seed", type=int, default=0, help="the study seed (default 0)")
    ps.add_argument("--device", metavar="SEL", help=DEVICE_HELP)
    ps.add_argument("--out", required=True, metavar="FILE", help="FILE.png (required)")
    ps.set_defaults(func=_cmd_plot_spectrum)

    g = sub.add_parser("gallery", help="the lecture's pictures as PNGs in OUTDIR",
                       description="Writes the lecture's pictures (stratified point sets, "
                       "samples per pixel, Halton projections with Faure's permutation, the "
                       "radical inverse, an anchored box, power spectra, inversion of an "
                       "exponential, hemisphere and disk warps, BSDF vs light vs MIS) into "
                       "OUTDIR, created if missing; see docs/gallery.md.")
    g.add_argument("outdir", metavar="OUTDIR", help="directory for the PNGs")
    g.add_argument("--only", nargs="+", metavar="FILE",
                   help="only these figures (file names, e.g. disk.png)")
    g.add_argument("--device", metavar="SEL", help=DEVICE_HELP)
    g.set_defaults(func=_cmd_gallery)
