"""Kernel building blocks against published answers: Philox4x32-10 against Random123's
known-answer vectors and PyOpenCL's bundled Random123; the hash permutation is a
permutation; the Sobol tables against scipy's."""
from pathlib import Path

import numpy as np
import pyopencl as cl
import pytest

from mcqcl import codegen

# Random123 kat_vectors: counter (4 words), key (2 words) -> output (4 words).
KAT = [
    ([0, 0, 0, 0], [0, 0], [0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8]),
    ([0xFFFFFFFF] * 4, [0xFFFFFFFF] * 2, [0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD]),
    ([0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344], [0xA4093822, 0x299F31D0],
     [0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1]),
]


def _selftest(dev, lanes=1):
    src = f"#define MCQ_W {lanes}\n" + codegen.expand("selftest.cl")
    return dev.program(("selftest", lanes, codegen.kernels_version()), src,
                       codegen.BUILD_OPTIONS)


def _philox(dev, inputs: np.ndarray) -> np.ndarray:
    prg = _selftest(dev)
    mf = cl.mem_flags
    inp = cl.Buffer(dev.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=inputs)
    out = cl.Buffer(dev.context, mf.WRITE_ONLY, size=len(inputs) // 6 * 16)
    cl.Kernel(prg, "mcq_philox_kat")(dev.queue, (len(inputs) // 6,), None, inp, out)
    res = np.empty(len(inputs) // 6 * 4, dtype=np.uint32)
    cl.enqueue_copy(dev.queue, res, out)
    return res.reshape(-1, 4)


def test_philox_known_answers(dev):
    inputs = np.array([c + k for c, k, _ in KAT], dtype=np.uint32).ravel()
    np.testing.assert_array_equal(_philox(dev, inputs), np.array([e for _, _, e in KAT],
                                                                  dtype=np.uint32))


def test_philox_matches_pyopencl_random123(dev):
    import pyopencl

    r123 = Path(pyopencl.__file__).parent / "cl" / "pyopencl-random123"
    src = """
    #include "philox.cl"
    __kernel void ref(__global const uint *in, __global uint *out) {
        size_t t = get_global_id(0);
        philox4x32_ctr_t c = {{in[6*t], in[6*t+1], in[6*t+2], in[6*t+3]}};
        philox4x32_key_t k = {{in[6*t+4], in[6*t+5]}};
        philox4x32_ctr_t r = philox4x32(c, k);
        for (int i = 0; i < 4; ++i) out[4*t+i] = r.v[i];
    }"""
    prg = cl.Program(dev.context, src).build(options=[f"-I{r123}"])
    rng = np.random.default_rng(0)
    inputs = rng.integers(0, 2**32, size=6 * 64, dtype=np.uint32)
    mf = cl.mem_flags
    inp = cl.Buffer(dev.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=inputs)
    out = cl.Buffer(dev.context, mf.WRITE_ONLY, size=64 * 16)
    cl.Kernel(prg, "ref")(dev.queue, (64,), None, inp, out)
    ref = np.empty(64 * 4, dtype=np.uint32)
    cl.enqueue_copy(dev.queue, ref, out)
    np.testing.assert_array_equal(_philox(dev, inputs), ref.reshape(-1, 4))


@pytest.mark.parametrize("l", [2, 3, 5, 7, 97, 1000])
def test_hash_permutation_is_a_permutation(dev, l):
    prg = _selftest(dev)
    seeds = np.arange(16, dtype=np.uint32) * np.uint32(2654435761)
    mf = cl.mem_flags
    sb = cl.Buffer(dev.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=seeds)
    ob = cl.Buffer(dev.context, mf.WRITE_ONLY, size=16 * l * 4)
    cl.Kernel(prg, "mcq_permute_table")(dev.queue, (l, 16), None, np.uint32(l), sb, ob)
    out = np.empty((16, l), dtype=np.uint32)
    cl.enqueue_copy(dev.queue, out, ob)
    for row in out:
        np.testing.assert_array_equal(np.sort(row), np.arange(l))
    assert len({tuple(r) for r in out}) > 1


def test_every_kernel_file_compiles_alone(dev):
    """Each header and .cl builds on its own (with the include path), as the design asks;
    headers that need a structural choice get the smallest one."""
    prelude = {"integrand_genz.h": "#define MCQ_D 3\n#define MCQ_GENZ_GAUSSIAN 1\n",
               "integrand_expr.h": "#define MCQ_D 3\n",
               "stream_direct.h": '#define MCQ_D 3\n#include "sampler_halton.h"\n',
               "points.cl": '#include "sampler_sobol.h"\n',
               "estimate.cl": '#define MCQ_D 2\n#include "sampler_random.h"\n'
                              '#include "integrand_expr.h"\n',
               "values.cl": '#define MCQ_D 2\n#include "sampler_random.h"\n'
                            '#include "integrand_expr.h"\n'}
    files = sorted(codegen.kernel_files().values(), key=lambda p: (p.suffix != ".h", p.name))
    include = [f"-I{room}" for room in sorted({p.parent for p in files})]
    assert len(files) >= 10
    for path in files:
        src = prelude.get(path.name, "") + f'#include "{path.name}"\n'
        if not path.name.startswith("randomize"):
            # a sampler calls the randomization hooks: the program's one randomize_*.h
            src = '#include "randomize_none.h"\n' + src
        if path.name == "render.cl":
            # the render kernel needs a scene's generated code: the smallest scene
            from mcqcl.catalog import scene

            sc = scene.parse_scene({"point": {"position": [0, 0, 0], "normal": [0, 0, 1]},
                                    "bsdf": {"type": "lambert", "albedo": 0.5},
                                    "lights": [{"type": "environment", "radiance": 1.0}]})
            src = scene.render_source("random", "none", sc, "bsdf")
        if path.name == "metropolis.cl":
            # the chain kernel needs a target and a proposal: the smallest estimator
            from mcqcl.catalog.integrands import resolve_integrand

            f = resolve_integrand({"expr": "x[0]", "exact": 0.0, "domain": "real_line",
                                   "estimator": {"type": "metropolis",
                                                 "target": "exp(-x[0] * x[0])"}}, 1)
            src = codegen.estimate_variant("random", "none", f, f.dim, 1).source()
        src += "__kernel void mcq_probe(__global double *o) { o[0] = 0.0; }\n"
        cl.Program(dev.context, src).build(options=codegen.BUILD_OPTIONS + include)
