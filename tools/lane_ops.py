"""Count the lane operations per sample that a fused estimation kernel executes, by
running it under valgrind's callgrind (``apt-get install valgrind``): the instruction
mix of bench_core's cell (Genz Gaussian, a = 5, u = 0.5, N = 2^m, one trial) for one
sampler / randomization at dimension d.

    python tools/lane_ops.py halton owen [--d 8] [--m 20]

What it prints: for every instruction of PoCL's work-group function executed, its count
per sample; then lane operations per sample by the kinds of bench_core's floor (32-bit
multiplies, 32 x 32 -> 64-bit multiplies, 32-bit integer ALU operations, double
arithmetic), each vector instruction counted at its width (a ymm vpmulld: 8 lanes).

Valgrind runs the AVX2 build of the program (it offers no AVX-512; PoCL compiles for the
CPU it reports, in a kernel cache of its own here). The integer kinds count alike in both
builds: LLVM lowers the same per-lane operations to the same instructions at either
width. The doubles do not: AVX2 converts a 32-bit unsigned integer to a double with
four instructions (vpmovzxdq, vpor, vsubpd and a move) where AVX-512 has one
(vcvtudq2pd), so vpor and vpmovzxdq are left out of the integer count and the double
count here is an upper bound; benchmarks/bench_core.py takes the doubles from the source.
"""
from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_RUN = """
import sys
import mcqcl
sampler, randomize, d, m = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
mcqcl.estimate({"name": "genz_gaussian", "a": 5.0, "u": 0.5}, sampler, d=d, n=[1 << m],
               trials=1, randomize=randomize)
"""
KINDS = {
    "i32mul": ("vpmulld",),
    "mulwide": ("vpmuludq",),
    "i32": ("vpsrld", "vpslld", "vpxor", "vpxord", "vpaddd", "vpsubd", "vpminud",
            "vpmaxud", "vpand", "vpandd", "vpcmpeqd", "vpcmpgtd"),
    "f64": ("vaddpd", "vsubpd", "vmulpd", "vfmadd213pd", "vfmadd231pd", "vfmadd132pd",
            "vminpd", "vmaxpd", "vcvtdq2pd", "vcvtudq2pd", "vblendvpd", "vandpd", "vxorpd"),
}
_LANE_BITS = {"i32mul": 32, "mulwide": 64, "i32": 32, "f64": 64}


def _width(args: str) -> int:
    return 512 if "zmm" in args else 256 if "ymm" in args else 128 if "xmm" in args else 0


def parse(callgrind_out: str, disassembly: str) -> collections.Counter:
    """{(mnemonic, vector bits): executions} of the instructions in mcq_estimate.so."""
    mnemonic = {}
    for line in disassembly.splitlines():
        m = re.match(r"\s+([0-9a-f]+):\s+(\S+)\s*(.*)", line)
        if m:
            mnemonic[int(m.group(1), 16)] = (m.group(2), _width(m.group(3)))
    names, counts = {}, collections.Counter()
    target, addr, after_call = False, 0, False
    for line in callgrind_out.splitlines():
        m = re.match(r"c?ob=\((\d+)\)(?: (.*))?", line)
        if m:
            if m.group(2):
                names[m.group(1)] = m.group(2)
            if line.startswith("ob="):
                target = "mcq_estimate.so" in names.get(m.group(1), "")
            continue
        if line.startswith("calls="):
            after_call = True   # the next cost line is the call's inclusive cost
            continue
        if not line or line[0] not in "+-*0123456789":
            continue
        parts = line.split()
        pos = parts[0]
        if pos.startswith("0x"):
            addr = int(pos, 16)
        elif pos[0] in "+-":
            step = int(pos[1:], 0)
            addr += step if pos[0] == "+" else -step
        if after_call:
            after_call = False
            continue
        if target and len(parts) >= 3:
            counts[mnemonic.get(addr, ("?", 0))] += int(parts[2])
    return counts


def lane_ops(mix: collections.Counter, samples: int) -> dict:
    out = {}
    for kind, ops in KINDS.items():
        out[kind] = sum(c * bits // _LANE_BITS[kind] for (op, bits), c in mix.items()
                        if op in ops) / samples
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sampler")
    ap.add_argument("randomize")
    ap.add_argument("--d", type=int, default=8)
    ap.add_argument("--m", type=int, default=20)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        env = dict(os.environ, POCL_CACHE_DIR=str(Path(tmp) / "pocl"),
                   PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        subprocess.run(["valgrind", "--tool=callgrind", "--dump-instr=yes",
                        f"--callgrind-out-file={out}", sys.executable, "-c", _RUN,
                        args.sampler, args.randomize, str(args.d), str(args.m)],
                       env=env, check=True, capture_output=True)
        text = out.read_text()
        so = next(p for p in Path(tmp, "pocl").rglob("mcq_estimate.so"))
        asm = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(so)],
                             capture_output=True, text=True, check=True).stdout
    mix = parse(text, asm)
    samples = 1 << args.m
    print(f"{args.sampler}/{args.randomize}, d = {args.d}, N = 2^{args.m}: "
          f"{sum(mix.values()) / samples:.1f} instructions per sample (AVX2 build)")
    for (op, bits), c in mix.most_common(40):
        print(f"  {op:<14} {bits:>4} {c / samples:9.2f}")
    print("lane operations per sample by kind:",
          ", ".join(f"{k} {v:.1f}" for k, v in lane_ops(mix, samples).items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
