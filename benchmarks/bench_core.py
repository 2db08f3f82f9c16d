"""Benchmark: mcqcl's fused kernels against scipy + NumPy, their floors, a peer, scaling.

Cell: Genz Gaussian, d = 8, a_j = 5, u_j = 0.5, N = 2^20, 32 trials, one row per
sampler / randomization. The baseline is what a user would write: scipy.stats.qmc.Sobol
(scrambled, one engine per trial), evaluate the integrand with NumPy, take the mean.
Contenders run interleaved in one process and medians are reported (the machines drift).

Sections printed:

1. **Samplers.** ns/sample, x scipy, the issue's target, the floor and measured / floor.
2. **Peer.** qmctoolscl (PyPI; ``pip install mcqcl[bench]``, skipped if absent) on the same
   PoCL device: point generation alone (``mcqcl.points`` vs qmctoolscl's digital-net and
   lattice generators), and generation + evaluation of the same integrand (mcqcl's fused
   estimate vs qmctoolscl's points then the integrand on the device, or in NumPy).
3. **Scaling.** ns/sample for d = 1, 8, 64, 512 at N = 2^10 .. 2^26, sobol/lms, 32
   trials; a cell whose estimated time passes ``--max-cell-seconds`` is skipped and said
   so; ``x2N`` is t(N) / t(N / 2) at d = 8, flagged ``!`` above 2.

The floor of a row
------------------
floor = sum over operation kinds k of (operations of kind k per sample) / (throughput of
kind k), with the throughputs measured in the same run on the same device (the best of
runs interleaved with the contenders) by five
microkernels (explicit 16-lane vectors, many independent chains, local size 1, as the
estimator launches): double ``a * b + c`` (one FMA a lane-op), 64-bit integer XOR/add,
32-bit integer XOR/add, 32-bit integer multiply, and 32 x 32 -> 64-bit multiply on
64-bit lanes. The per-sample counts (``OPS``
below) are counted from the kernel source at d = 8, lane operations only (loads of
tables the lanes share, loop control and the per-block setup are left out, so the floor
is a lower bound of the code as written, not of every possible algorithm):

- integrand + summation, every row: per dimension x - u, t t, s += a^2 t^2 (3 flops; a^2
  is hoisted): 24; mcq_exp: the negation, 2 clamps (compare + blend: 4), reduction 4,
  Estrin polynomial 11, reconstruction 4 flops + 6 integer (2^n from n): 24 + 6; the
  Neumaier add (add, 2 |.|, compare, 2 blends, 3 add/sub): 9. Total 57 flops, 6 int64.
- sobol none/shift/lms: per dimension one XOR step, one ulong -> double, one scaling:
  8 int64, 16 flops (LMS and the shift are applied once per block, not per sample).
- sobol/owen: per dimension 3 XOR steps, two Laine-Karras hashes (4 mul + 4 simple
  each, 2 more for the per-lane seed of the second), a 32-bit hash of the top digits and
  its seed XOR (2 mul + 7 simple), 2 bit reversals (2 each with GFNI), the 53-bit
  assembly (1 shift, 2 conversions, 2 flops): 27 int32 simple, 10 int32 mul, 4 flops.
- lattice/shift: per dimension one 64-bit add step, a shift, a conversion and a
  scaling: 16 int64, 16 flops.
- random (Philox4x32-10, 53-bit uniforms, one call per 2 dimensions): per call 10 rounds
  of 2 32x32->64 multiplies, 2 shifts and 2 three-way XORs on 64-bit lanes (the masks
  fold into vpmuludq, which reads the low halves), then 8 to assemble two uniforms:
  4 calls x 48 int64 + 4 x 20 multiplies (at the rate of a fifth microkernel, the same
  32 x 32 -> 64-bit multiply on 64-bit lanes), 16 flops.
- random32 (all four words per call): 2 calls x (40 + 4 masks) int64, 2 x 20
  multiplies, 16 flops (a conversion and an FMA per coordinate).
- latin_hypercube: per dimension a Kensler permutation round (6 mul, as compiled: two
  uniform factors fold; about 18 simple) and its final offset (4), the jitter's first
  word: 2 hash32 and the key (4 mul, 14 simple), the stratum point (3 simple, 2
  conversions, 2 flops): 39 int32 simple, 10 int32 mul, 4 flops per dimension; the
  design index 4 int64 per sample.
- halton/permute_digits (the stream of radical_inverse.h at d = 8, 16 lanes): the
  bases 3..19 tabulate L = 5, 3, 3, 2, 2, 2, 2 low digits, so a point adds 19 table
  terms to its inner sum, and each of the 7 dimensions clamps (a min): 26 flops; base 2
  is the bit-reversed index with its digits flipped (2 int64 for the reversal with
  GFNI, the XOR, the shift) and a conversion and a scaling (2 flops); the 19 digit
  counters step once per 16 samples (2 vectors of 16: add, compare, select): 6 int32.
  The table loads (19 vectors of the terms and 7 inner sums, ~210 bytes a sample from a
  512 KiB table per work-item) are not in the floor.
- halton/owen: counted by ``tools/lane_ops.py halton owen`` (the kernel under valgrind's
  callgrind, every instruction executed, per sample), since a point's digit chain
  depends on the base, the tables' digits and the index's digits (at N = 2^20: 31
  permuted digits and 30 zero digits above the index in the 7 odd bases, each with a
  hash32 and an affine digit permutation whose h / b and h mod (b - 1) are multiply-highs
  by constants, then 7 tails of 2 hash32; base 2 is the Laine-Karras scramble): 264
  int32 multiplies, 76 32 x 32 -> 64-bit multiplies (the multiply-highs, on 64-bit
  lanes), 1037 int32 ALU operations (xor, shift, add, sub, min, and, compare). Valgrind
  runs the AVX2 build, where these are the same per-lane operations as in the AVX-512
  build; the shuffles and blends around the multiply-highs and every move are left out,
  and the doubles are the source's: a conversion and an FMA per digit (122), per tail
  two conversions, a multiply, two FMAs and the clamp (42), base 2's 4: 168 flops.

These counts are the code as compiled (read from the disassembly of the PoCL kernels),
so the floor is that of each algorithm as written: a target below its row's floor needs
a cheaper algorithm (other bits), not a faster kernel.

Wall time and CPU time: the machines these ran on are shared (2 cores, often 5-10
runnable processes), so wall time carries the other load. ``cpu ns`` is the process's
CPU time per sample divided by the device's compute units (what the wall time is on a
quiet machine, where PoCL's threads keep every core busy), and the floor is computed
from the microkernels' operations per CPU-second likewise; ``cpu/floor`` compares the
two. ``x scipy`` is by wall time (both contenders in the same run).

    python benchmarks/bench_core.py [--quick] [--repeats 3] [--m 20] [--trials 32]
"""
from __future__ import annotations

import argparse
import math
import resource
import statistics
import sys
import time

import numpy as np
from scipy.stats import qmc

import mcqcl
from mcqcl.catalog import genz

D, A, U = 8, 5.0, 0.5
SPEC = {"name": "genz_gaussian", "a": A, "u": U}

# (label, sampler, randomize, target ns/sample or None)
ROWS = [
    ("sobol/lms", "sobol", "lms", 1.0),
    ("sobol/shift", "sobol", "shift", None),
    ("sobol/owen", "sobol", "owen", 2.5),
    ("lattice/shift", "lattice", "shift", 1.5),
    ("halton/permute_digits", "halton", "permute_digits", 2.5),
    ("halton/owen", "halton", "owen", 8.0),
    ("random", "random", "none", 3.0),
    ("random32", "random32", "none", 3.0),
    ("latin_hypercube", "latin_hypercube", "none", 5.0),
]

# operations per sample at d = 8 by kind (see the module docstring)
_COMMON = {"f64": 57, "i64": 6}
OPS = {
    "sobol/lms": {"f64": 16, "i64": 8},
    "sobol/shift": {"f64": 16, "i64": 8},
    "sobol/owen": {"f64": 32, "i32": 216, "i32mul": 80},
    "lattice/shift": {"f64": 16, "i64": 16},
    "random": {"f64": 16, "i64": 4 * 48, "mulwide": 4 * 20},
    "random32": {"f64": 16, "i64": 2 * 44, "mulwide": 2 * 20},
    "latin_hypercube": {"f64": 32, "i64": 4, "i32": 312, "i32mul": 80},
    "halton/permute_digits": {"f64": 28, "i64": 4, "i32": 6},
    "halton/owen": {"f64": 168, "i32": 1037, "i32mul": 264, "mulwide": 76},
}

MICRO_SRC = r"""
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#define CH 8
__kernel void f64(const uint iters, const double b, __global double *out) {
    double16 a[CH];
    for (int c = 0; c < CH; ++c) a[c] = (double16)(get_global_id(0) + c) * 1e-9;
    const double16 bb = (double16)b, cc = (double16)(1e-7);
    for (uint k = 0; k < iters; ++k) {
#pragma unroll
        for (int c = 0; c < CH; ++c) a[c] = a[c] * bb + cc;
    }
    double16 s = a[0];
    for (int c = 1; c < CH; ++c) s += a[c];
    out[get_global_id(0)] = s.s0 + s.sf;
}
__kernel void i64(const uint iters, const ulong b, __global ulong *out) {
    ulong16 a[CH];
    for (int c = 0; c < CH; ++c) a[c] = (ulong16)(get_global_id(0) * 977 + c);
    const ulong16 bb = (ulong16)b, cc = (ulong16)(b >> 3);
    for (uint k = 0; k < iters; ++k) {
#pragma unroll
        for (int c = 0; c < CH; ++c) a[c] = (a[c] ^ bb) + cc;
    }
    ulong16 s = a[0];
    for (int c = 1; c < CH; ++c) s ^= a[c];
    out[get_global_id(0)] = s.s0 ^ s.sf;
}
__kernel void i32(const uint iters, const uint b, __global uint *out) {
    uint16 a[CH];
    for (int c = 0; c < CH; ++c) a[c] = (uint16)(get_global_id(0) * 977 + c);
    const uint16 bb = (uint16)b, cc = (uint16)(b >> 3);
    for (uint k = 0; k < iters; ++k) {
#pragma unroll
        for (int c = 0; c < CH; ++c) a[c] = (a[c] ^ bb) + cc;
    }
    uint16 s = a[0];
    for (int c = 1; c < CH; ++c) s ^= a[c];
    out[get_global_id(0)] = s.s0 ^ s.sf;
}
__kernel void i32mul(const uint iters, const uint b, __global uint *out) {
    uint16 a[CH];
    for (int c = 0; c < CH; ++c) a[c] = (uint16)(get_global_id(0) * 977 + c);
    const uint16 bb = (uint16)(b | 1u);
    for (uint k = 0; k < iters; ++k) {
#pragma unroll
        for (int c = 0; c < CH; ++c) a[c] = a[c] * bb;
    }
    uint16 s = a[0];
    for (int c = 1; c < CH; ++c) s ^= a[c];
    out[get_global_id(0)] = s.s0 ^ s.sf;
}
__kernel void mulwide(const uint iters, const ulong b, __global ulong *out) {
    /* 32 x 32 -> 64-bit products on 64-bit lanes, as Philox's rounds (vpmuludq) */
    ulong16 a[CH];
    for (int c = 0; c < CH; ++c) a[c] = (ulong16)(get_global_id(0) * 977 + c);
    const ulong16 bb = (ulong16)(b & 0xffffffffUL), lo = (ulong16)0xffffffffUL;
    for (uint k = 0; k < iters; ++k) {
#pragma unroll
        for (int c = 0; c < CH; ++c) a[c] = (a[c] & lo) * bb;
    }
    ulong16 s = a[0];
    for (int c = 1; c < CH; ++c) s ^= a[c];
    out[get_global_id(0)] = s.s0 ^ s.sf;
}
"""
# lane operations per (work-item, iteration) of each microkernel
_MICRO_OPS = {"f64": 8 * 16, "i64": 8 * 16 * 2, "i32": 8 * 16 * 2, "i32mul": 8 * 16,
              "mulwide": 8 * 16}


class Throughput:
    """Lane operations per second of each kind on this device, by the microkernels;
    ``sample()`` measures once more (call it interleaved with the contenders), ``rates``
    are the best so far (a floor is what the machine does at its best; on a shared machine
    the contenders' medians also carry the other load, so measured / floor is then high)."""

    def __init__(self, dev, quick: bool):
        import pyopencl as cl

        self.dev = dev
        self.prg = cl.Program(dev.context, MICRO_SRC).build(options=["-cl-mad-enable"])
        self.kernels = {name: cl.Kernel(self.prg, name) for name in _MICRO_OPS}
        self.items = 4 * max(1, dev.device.max_compute_units)
        self.iters = np.uint32(10000 if quick else 40000)
        self.out = cl.Buffer(dev.context, cl.mem_flags.WRITE_ONLY, 8 * self.items)
        self.args = {"f64": np.float64(0.999999), "i64": np.uint64(0x9E3779B97F4A7C15),
                     "i32": np.uint32(0x9E3779B9), "i32mul": np.uint32(0x9E3779B9),
                     "mulwide": np.uint64(0xD2511F53)}
        self.seen = {name: [] for name in _MICRO_OPS}
        self.seen_cpu = {name: [] for name in _MICRO_OPS}
        self._launch(np.uint32(10))  # build and first-launch

    def _launch(self, iters) -> dict:
        out = {}
        for name, k in self.kernels.items():
            t0, c0 = time.perf_counter(), cpu_seconds()
            k(self.dev.queue, (self.items,), (1,), iters, self.args[name], self.out).wait()
            out[name] = (time.perf_counter() - t0, cpu_seconds() - c0)
        return out

    def sample(self) -> None:
        units = max(1, self.dev.device.max_compute_units)
        for name, (t, c) in self._launch(self.iters).items():
            ops = self.items * int(self.iters) * _MICRO_OPS[name]
            self.seen[name].append(ops / t)
            self.seen_cpu[name].append(ops / c * units)

    @property
    def rates(self) -> dict:
        """Lane-ops per wall second."""
        return {k: max(v) for k, v in self.seen.items()}

    @property
    def cpu_rates(self) -> dict:
        """Lane-ops per CPU-second times the compute units (the rate of a quiet machine)."""
        return {k: max(v) for k, v in self.seen_cpu.items()}


def cpu_seconds() -> float:
    """CPU time of this process so far, every thread (PoCL's included)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


FLOOR_TIE = 0.05
"""A target within this fraction of its row's floor reads "near floor": the floor comes
from the run's microkernel rates, which move by more than that with the machine's load."""


def _target_state(cpu_ns: float, target: float | None, floor: float | None) -> str:
    if target is None:
        return "-"
    if cpu_ns <= target:
        return "met"
    if floor is not None and floor > target * (1 + FLOOR_TIE):
        return "below floor"
    if floor is not None and floor >= target * (1 - FLOOR_TIE):
        return "near floor"
    return "open"


def floor_ns(label: str, rates: dict) -> float | None:
    """The floor of a row (label '' : the integrand and the sum alone)."""
    ops = OPS.get(label) if label else {}
    if ops is None:
        return None
    total = dict(_COMMON)
    for k, v in ops.items():
        total[k] = total.get(k, 0) + v
    return sum(v / rates[k] for k, v in total.items()) * 1e9


# ---- the cell ----------------------------------------------------------------------------
def scipy_pipeline(m: int, trials: int, seed: int, d: int = D) -> np.ndarray:
    a, u = genz.broadcast_params("genz_gaussian", d, A, U)
    rng = np.random.default_rng(seed)
    out = np.empty(trials)
    for t in range(trials):
        x = qmc.Sobol(d, scramble=True, rng=rng).random_base2(m)
        out[t] = np.mean(np.exp(-np.sum((a * (x - u)) ** 2, axis=1)))
    return out


def mcqcl_cell(sampler: str, randomize: str, m: int, trials: int, seed: int,
               d: int = D) -> np.ndarray:
    df = mcqcl.estimate(SPEC, sampler, d=d, n=2**m, trials=trials, randomize=randomize,
                        seed=seed)
    return df.estimate.to_numpy()


def timed(f, repeats: int, seed0: int = 1) -> tuple[float, object]:
    ts, out = [], None
    for r in range(repeats):
        t0 = time.perf_counter()
        out = f(seed0 + r)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def sampler_rows(args, tp: Throughput) -> None:
    m, trials, reps = args.m, args.trials, args.repeats
    samples = trials * 2**m
    exact = genz.exact("genz_gaussian", *genz.broadcast_params("genz_gaussian", D, A, U))
    contenders = {"scipy+numpy": lambda s: scipy_pipeline(m, trials, s)}
    from mcqcl.catalog.registry import SAMPLERS
    for label, sampler, randomize, _ in ROWS:
        if sampler not in SAMPLERS:  # an older mcqcl, measured for a before/after table
            print(f"(row {label}: no sampler {sampler!r} in this mcqcl; skipped)")
            continue
        contenders[label] = (lambda smp, rnd: lambda s: mcqcl_cell(smp, rnd, m, trials, s))(
            sampler, randomize)
    for f in contenders.values():  # warm-up: builds, caches, first-touch
        f(0)
    times = {k: [] for k in contenders}
    cpus = {k: [] for k in contenders}
    rmse = {}
    for r in range(reps):  # interleaved, the microkernels too
        tp.sample()
        for name, f in contenders.items():
            t0, c0 = time.perf_counter(), cpu_seconds()
            est = f(r + 1)
            times[name].append(time.perf_counter() - t0)
            cpus[name].append(cpu_seconds() - c0)
            rmse[name] = float(np.sqrt(np.mean((est - exact) ** 2)))
    tp.sample()
    units = max(1, tp.dev.device.max_compute_units)
    rates = tp.cpu_rates
    print("\nthroughput, best of the interleaved microkernel runs (G lane-ops/s): per CPU-"
          f"second x {units} units: " +
          ", ".join(f"{k} {v / 1e9:.1f}" for k, v in rates.items()) + "; per wall second: " +
          ", ".join(f"{k} {v / 1e9:.1f}" for k, v in tp.rates.items()))
    base = statistics.median(times["scipy+numpy"])
    print(f"\n## Samplers: genz_gaussian d={D} a={A} u={U}, N=2^{m}, {trials} trials, "
          f"median of {reps}")
    print(f"{'contender':<24}{'ns/sample':>10}{'x scipy':>9}{'cpu ns':>8}{'target':>8}"
          f"{'floor':>8}{'cpu/floor':>10}{'rmse':>10}  target")
    for name, ts in times.items():
        med = statistics.median(ts)
        ns = med / samples * 1e9
        cns = statistics.median(cpus[name]) / samples / units * 1e9
        target = next((t for lab, _, _, t in ROWS if lab == name), None)
        fl = floor_ns(name, rates) if name != "scipy+numpy" else None
        print(f"{name:<24}{ns:>10.2f}{base / med:>9.1f}{cns:>8.2f}"
              f"{(f'{target:.1f}' if target else '-'):>8}"
              f"{(f'{fl:.2f}' if fl else '-'):>8}"
              f"{(f'{cns / fl:.2f}' if fl else '-'):>10}{rmse[name]:>10.2e}  "
              f"{_target_state(cns, target, fl)}")
    print(f"floor of the integrand and the sum alone: {floor_ns('', rates) or 0:.2f} ns")
    print("target: met (cpu ns <= target), below floor (the target is more than 5% below "
          "this row's floor: it needs a cheaper algorithm), near floor (within 5% of it), or "
          "open (above the floor, not met)")


# ---- peer: qmctoolscl ------------------------------------------------------------------
_EVAL_SRC = r"""
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
/* Genz Gaussian of the rows of x (n, d), summed per work-item over rows g, g + G, ...
 * (neighbouring work-items read neighbouring rows, so PoCL vectorizes across a
 * work-group: launched with a local size of 16). */
__kernel void gauss_sum(const ulong n, const uint d, const double a, const double u,
                        __global const double *x, __global double *out) {
    const ulong g = get_global_id(0), G = get_global_size(0);
    double s = 0.0;
    for (ulong i = g; i < n; i += G) {
        double q = 0.0;
        for (uint j = 0; j < d; ++j) { const double t = x[i * d + j] - u; q += a * a * t * t; }
        s += exp(-q);
    }
    out[g] = s;
}
"""


def peer(args, dev) -> None:
    try:
        import qmctoolscl
        from qmctoolscl.util import get_qmctoolscl_program_from_context
    except ImportError:
        print("\n## Peer: qmctoolscl is not installed (pip install 'mcqcl[bench]'); skipped")
        return
    import warnings

    import pyopencl as cl

    # qmctoolscl's wrapper looks its kernel up on every call (PyOpenCL warns; it is theirs)
    warnings.filterwarnings("ignore", message=".*retrieved more than once")
    m, reps = args.m, args.repeats
    n, d = 2**m, D
    units = max(1, dev.device.max_compute_units)
    ctx, queue = dev.context, dev.queue
    kw = dict(backend="cl", context=ctx, queue=queue)
    rng = np.random.default_rng(7)
    # Joe & Kuo's Sobol as qmctoolscl wants it: (r, d, mmax) generating matrix columns of
    # tmax = 64 bits (the same direction numbers mcqcl uses)
    from mcqcl.catalog import tables
    mmax = 32
    C = np.ascontiguousarray(tables.sobol_direction_numbers(d).reshape(1, d, 64)[:, :, :mmax])
    gvec = np.ascontiguousarray(tables.lattice_generating_vector(d).reshape(1, d))
    progs = {name: get_qmctoolscl_program_from_context(ctx, name, None)
             for name in ("dnb2_gen_gray_float", "lat_gen_gray", "lat_shift_mod_1")}
    one, r_ = np.uint64(1), 1

    def q_sobol(x_host, seed, gs):
        shifts = rng.integers(0, 2**63, size=(1, d), dtype=np.uint64)
        qmctoolscl.dnb2_gen_gray_float(
            np.uint64(r_), np.uint64(n), np.uint64(d), np.uint64(0), np.uint64(mmax), one,
            np.uint8(1), np.zeros(1, np.uint64), shifts, np.array([64], np.uint64), C,
            x_host, global_size=gs, program=progs["dnb2_gen_gray_float"], **kw)
        return x_host

    def q_lattice(x_host, seed, gs):
        xl = np.empty((1, n, d))
        qmctoolscl.lat_gen_gray(np.uint64(1), np.uint64(n), np.uint64(d), np.uint64(0), gvec,
                                xl, global_size=gs, program=progs["lat_gen_gray"], **kw)
        shifts = rng.random((1, d))
        qmctoolscl.lat_shift_mod_1(np.uint64(1), np.uint64(n), np.uint64(d), one, xl, shifts,
                                   x_host, global_size=gs, program=progs["lat_shift_mod_1"],
                                   **kw)
        return x_host

    x_host = np.empty((1, n, d))
    # the peer's best launch geometry of a few, by CPU time (fair to it; wall time is
    # noisy on a shared machine)
    best_gs = {}
    for name, f in (("sobol", q_sobol), ("lattice", q_lattice)):
        cands = [(1, 2**k, d) for k in (8, 10, 12, 14, 16) if 2**k <= n]
        tbest = math.inf
        for gs in cands:
            f(x_host, 0, gs)
            _, c = timed_cpu(lambda s: f(x_host, s, gs), 2)
            if c < tbest:
                tbest, best_gs[name] = c, gs
    gen = {
        "mcqcl.points sobol/shift": lambda s: mcqcl.points("sobol", n, d, randomize="shift",
                                                           seed=s, device=dev),
        "qmctoolscl dnb2_gen_gray_float": lambda s: q_sobol(x_host, s, best_gs["sobol"]),
        "mcqcl.points lattice/shift": lambda s: mcqcl.points("lattice", n, d,
                                                             randomize="shift", seed=s,
                                                             device=dev),
        "qmctoolscl lat_gen_gray+shift": lambda s: q_lattice(x_host, s, best_gs["lattice"]),
    }
    for f in gen.values():
        f(0)
    gt = {k: [] for k in gen}
    gc = {k: [] for k in gen}
    for r in range(reps):
        for k, f in gen.items():
            t0, c0 = time.perf_counter(), cpu_seconds()
            f(r + 1)
            gt[k].append(time.perf_counter() - t0)
            gc[k].append(cpu_seconds() - c0)
    gt = {k: statistics.median(v) for k, v in gt.items()}
    gc = {k: statistics.median(v) / units for k, v in gc.items()}
    print(f"\n## Peer: qmctoolscl {getattr(qmctoolscl, '__version__', '')} on the same device"
          f" (geometry {best_gs}), N=2^{m}, d={d}, one randomization, median of {reps}")
    print("generation alone (points to host memory):")
    print(f"{'contender':<34}{'ns/point':>10}{'ns/coord':>10}{'cpu ns/point':>14}")
    for k, t in gt.items():
        print(f"{k:<34}{t / n * 1e9:>10.2f}{t / n / d * 1e9:>10.3f}{gc[k] / n * 1e9:>14.2f}")
    for what, q, mq in (("sobol", "qmctoolscl dnb2_gen_gray_float", "mcqcl.points sobol/shift"),
                        ("lattice", "qmctoolscl lat_gen_gray+shift",
                         "mcqcl.points lattice/shift")):
        print(f"ratio qmctoolscl / mcqcl, {what}: {gt[q] / gt[mq]:.2f}x by wall time, "
              f"{gc[q] / gc[mq]:.2f}x by CPU time")

    # generation + evaluation, `trials` randomizations of N points
    trials = args.trials
    eval_prg = cl.Program(ctx, _EVAL_SRC).build(options=["-cl-mad-enable"])
    gen_prg = progs["dnb2_gen_gray_float"]
    mf = cl.mem_flags
    C_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=C)
    ls_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.zeros(1, np.uint64))
    tm_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.array([64], np.uint64))
    x_buf = cl.Buffer(ctx, mf.READ_WRITE, 8 * n * d)
    eval_knl = cl.Kernel(eval_prg, "gauss_sum")
    gen_knl = cl.Kernel(gen_prg, "dnb2_gen_gray_float")
    items = 4096
    part = np.empty(items)
    part_buf = cl.Buffer(ctx, mf.WRITE_ONLY, 8 * items)
    gs = best_gs["sobol"]
    bs = [1, -(-n // gs[1]), -(-d // gs[2])]
    gsz = (1, -(-n // bs[1]), -(-d // bs[2]))
    a2 = genz.broadcast_params("genz_gaussian", d, A, U)

    def device_resident(seed):
        """qmctoolscl's generator kernel into a device buffer, the integrand on the device:
        no host copies of points (the fairest generate-then-evaluate pipeline)."""
        out = np.empty(trials)
        rs = np.random.default_rng(seed)
        for t in range(trials):
            sh = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                           hostbuf=rs.integers(0, 2**63, size=d, dtype=np.uint64))
            gen_knl(
                queue, gsz, None, np.uint64(1), np.uint64(n), np.uint64(d),
                np.uint64(bs[0]), np.uint64(bs[1]), np.uint64(bs[2]), np.uint64(0),
                np.uint64(mmax), one, np.uint8(1), ls_buf, sh, tm_buf, C_buf, x_buf)
            eval_knl(queue, (items,), (16,), np.uint64(n), np.uint32(d), np.float64(A),
                     np.float64(U), x_buf, part_buf)
            cl.enqueue_copy(queue, part, part_buf)
            out[t] = part.sum() / n
        return out

    def numpy_eval(seed):
        out = np.empty(trials)
        for t in range(trials):
            x = q_sobol(x_host, seed, gs)[0]
            out[t] = np.mean(np.exp(-np.sum((a2[0] * (x - a2[1])) ** 2, axis=1)))
        return out

    exact = genz.exact("genz_gaussian", *a2)
    ge = {
        "mcqcl fused sobol/shift": lambda s: mcqcl_cell("sobol", "shift", m, trials, s),
        "qmctoolscl gen + device eval": device_resident,
        "qmctoolscl gen + NumPy eval": numpy_eval,
    }
    for f in ge.values():
        f(0)
    et = {k: [] for k in ge}
    ec = {k: [] for k in ge}
    err = {}
    for r in range(reps):
        for k, f in ge.items():
            t0, c0 = time.perf_counter(), cpu_seconds()
            est = f(r + 1)
            et[k].append(time.perf_counter() - t0)
            ec[k].append(cpu_seconds() - c0)
            err[k] = float(np.sqrt(np.mean((np.asarray(est) - exact) ** 2)))
    et = {k: statistics.median(v) for k, v in et.items()}
    ec = {k: statistics.median(v) / units for k, v in ec.items()}
    samples = trials * n
    fk = "mcqcl fused sobol/shift"
    print(f"generation + evaluation (genz_gaussian, {trials} trials of N=2^{m}):")
    print(f"{'contender':<34}{'ns/sample':>10}{'fused gain':>11}{'cpu ns':>8}{'cpu gain':>9}"
          f"{'rmse':>10}")
    for k, t in et.items():
        print(f"{k:<34}{t / samples * 1e9:>10.2f}{t / et[fk]:>10.1f}x"
              f"{ec[k] / samples * 1e9:>8.2f}{ec[k] / ec[fk]:>8.1f}x{err[k]:>10.2e}")
    peers = ("qmctoolscl gen + device eval", "qmctoolscl gen + NumPy eval")
    print(f"goal: fused gain >= 3x over the best generate-then-evaluate: "
          f"{min(et[k] for k in peers) / et[fk]:.1f}x by wall time, "
          f"{min(ec[k] for k in peers) / ec[fk]:.1f}x by CPU time")


# ---- scaling -------------------------------------------------------------------------------
def timed_runs(f, repeats: int, seed0: int = 1) -> tuple[list, list]:
    """Wall seconds and CPU seconds of ``repeats`` calls."""
    ts, cs = [], []
    for r in range(repeats):
        t0, c0 = time.perf_counter(), cpu_seconds()
        f(seed0 + r)
        ts.append(time.perf_counter() - t0)
        cs.append(cpu_seconds() - c0)
    return ts, cs


def timed_cpu(f, repeats: int, seed0: int = 1) -> tuple[float, float]:
    """Median wall seconds and median CPU seconds of ``repeats`` calls."""
    ts, cs = timed_runs(f, repeats, seed0)
    return statistics.median(ts), statistics.median(cs)


def _spread(xs: list) -> float:
    """(max - min) / median of repeated times: their run-to-run noise."""
    return (max(xs) - min(xs)) / statistics.median(xs) if len(xs) > 1 else 0.0


def doubling_flag(ratio: float, noise: float) -> str:
    """'!' where t(N) / t(N/2) exceeds 2 by more than the two cells' run-to-run noise
    (the relative spread of their repeats, added): the time more than doubled."""
    return "!" if ratio > 2.0 * (1.0 + noise) else ""


def scaling(args, units: int) -> None:
    trials = args.trials
    ms = range(10, (21 if args.quick else 27))
    ds = (1, 8, 64) if args.quick else (1, 8, 64, 512)
    reps = 1 if args.quick else max(1, min(args.repeats, 3))
    print(f"\n## Scaling: sobol/lms, genz_gaussian, {trials} trials, wall ns/sample (median "
          f"of {reps}; one call where it takes over a second, except at d = 8); at d = 8 "
          f"also cpu ns (CPU time / {units} units) and t(N) / t(N/2) of the medians by wall "
          f"and by CPU time ('!' where doubling N more than doubles it beyond the noise: "
          f"above 2 (1 + the two cells' spreads of repeats, (max - min) / median), printed "
          f"in the last column, by CPU time)")
    print(f"{'N':>6}" + "".join(f"{f'd={d}':>10}" for d in ds)
          + f"{'cpu d=8':>9}{'x2N wall':>10}{'x2N cpu':>9}{'noise':>7}")
    rate = {}  # last measured ns/sample per d: estimates the next cell's time
    skipped = set()
    prev8 = None
    for m in ms:
        row = f"{f'2^{m}':>6}"
        tail = ""
        for d in ds:
            est = rate.get(d, 2.0 * max(d, 8) / 8) * 1e-9 * trials * 2**m
            if d in skipped or est > args.max_cell_seconds:
                skipped.add(d)
                row += f"{'skip':>10}"
                continue
            f = lambda s, d=d: mcqcl_cell("sobol", "lms", m, trials, s, d=d)
            if d not in rate:
                f(0)  # the build (the program is the same for every N)
            ts, cs = timed_runs(f, reps if est < 1.0 or d == 8 else 1)
            t, c = statistics.median(ts), statistics.median(cs)
            ns = t / (trials * 2**m) * 1e9
            rate[d] = ns
            row += f"{ns:>10.2f}"
            if d == 8:
                tail = f"{c / (trials * 2**m) / units * 1e9:>9.2f}"
                if prev8 is not None:
                    xw, xc = t / prev8[0], c / prev8[1]
                    nw, nc = _spread(ts) + _spread(prev8[2]), _spread(cs) + _spread(prev8[3])
                    tail += (f"{f'{xw:.2f}' + doubling_flag(xw, nw):>10}"
                             f"{f'{xc:.2f}' + doubling_flag(xc, nc):>9}{nc:>7.1%}")
                prev8 = (t, c, ts, cs)
        print(row + tail)
    if skipped:
        print(f"skip: the cell's estimated time passes --max-cell-seconds "
              f"{args.max_cell_seconds:g} (d = {', '.join(map(str, sorted(skipped)))}; "
              "raise it to measure them)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="a fast run: N = 2^16, 8 trials, 1 repeat, short scaling")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--m", type=int, default=20, help="log2 N of the cell")
    ap.add_argument("--trials", type=int, default=32)
    ap.add_argument("--max-cell-seconds", type=float, default=20.0,
                    help="scaling: skip cells estimated to take longer")
    ap.add_argument("--sections", default="samplers,peer,scaling")
    args = ap.parse_args()
    if args.quick:
        args.m, args.trials, args.repeats = min(args.m, 16), min(args.trials, 8), 1
        args.max_cell_seconds = min(args.max_cell_seconds, 1.0)
    dev = mcqcl.device.get_device()
    d = dev.device
    print(f"device: {dev.name}, {d.max_compute_units} compute units; python "
          f"{sys.version.split()[0]}, numpy {np.__version__}")
    tp = Throughput(dev, args.quick)
    sections = args.sections.split(",")
    if "samplers" in sections:
        sampler_rows(args, tp)
    if "peer" in sections:
        peer(args, dev)
    if "scaling" in sections:
        scaling(args, max(1, d.max_compute_units))


if __name__ == "__main__":
    main()
