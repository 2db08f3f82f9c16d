"""An absent effect costs nothing: one scene without a medium, and the same scene with a
medium of zero strength (sigma_t = 0, transmittance exactly 1), estimated in the fused
kernel. Same estimate, bit for bit; the scene without the medium compiles no
transmittance code and is faster. Pairs are run interleaved; prints the median times and
the median of the per-repetition ratios.

    python benchmarks/bench_scene.py [--n-log2 23] [--repeats 15] [--strategy mis_power]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from mcqcl import engine
from mcqcl.catalog import scene
from mcqcl.device import get_device

BASE = {
    "point": {"position": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
    "bsdf": {"type": "lambert", "albedo": 0.8},
    "lights": [{"type": "disk", "center": [0.2, 0.0, 1.0], "normal": [0.0, 0.0, -1.0],
                "radius": 0.6, "radiance": 4.0}],
}
VARIANTS = {
    "medium absent": BASE,
    "sigma_t = 0, exact transmittance": dict(BASE, medium={"sigma_t": 0.0}),
    "sigma_t = 0, track-length transmittance": dict(
        BASE, medium={"sigma_t": 0.0, "transmittance": "track_length"}),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-log2", type=int, default=23)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--strategy", default="mis_power", choices=list(scene.STRATEGIES))
    ap.add_argument("--sampler", default="random")
    ap.add_argument("--device")
    args = ap.parse_args(argv)
    dev = get_device(args.device)
    n = 1 << args.n_log2
    fs = {k: scene.scene_integrand(v, args.strategy, reference=False)
          for k, v in VARIANTS.items()}
    for k, f in fs.items():
        present = "transmittance" in f.code
        print(f"{k:42s} dim {f.dim}, transmittance code compiled: {present}")
    randomize = "owen" if args.sampler == "sobol" else "none"

    def run(f):
        t0 = time.perf_counter()
        res = engine.run_pass(dev, args.sampler, randomize, f, f.dim, n, 1, 1,
                              report_powers=False)
        return time.perf_counter() - t0, float(np.asarray(res.sums[n]).ravel()[0]) / n

    for f in fs.values():   # compile and warm up
        run(f)
    times = {k: [] for k in fs}
    estimates = {}
    for _ in range(args.repeats):
        for k, f in fs.items():
            dt, est = run(f)
            times[k].append(dt)
            estimates[k] = est
    base = "medium absent"
    print(f"\n{args.strategy}, {args.sampler}, N = 2^{args.n_log2}, {args.repeats} interleaved "
          f"repetitions on {dev.name}")
    print(f"{'scene':42s} {'median s':>9s} {'ns/sample':>9s} {'ratio':>6s}  estimate")
    for k in fs:
        med = statistics.median(times[k])
        ratio = statistics.median(t / b for t, b in zip(times[k], times[base]))
        same = "identical" if estimates[k] == estimates[base] else (
            f"differs by {estimates[k] - estimates[base]:.3g}")
        print(f"{k:42s} {med:9.4f} {med / n * 1e9:9.2f} {ratio:6.3f}  {estimates[k]:.15g} "
              f"({same})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
