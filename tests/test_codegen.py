"""Code generation (mcqcl/csource.py, codegen.py, estimators.py, scene.py): numbers reach
kernels through the parameter buffer, so cells that differ only in a number share one
program text and one build, and still compute with their own numbers."""
from __future__ import annotations

import math

import numpy as np
import pyopencl as cl
import pytest

import mcqcl
from mcqcl import codegen
from mcqcl.catalog import scene
from mcqcl.csource import CSource, Params
from mcqcl.device import get_device
from mcqcl.catalog.integrands import resolve_integrand

HALF = {"expr": "x[0] * exp(-x[0])", "domain": "half_line", "exact": 1.0}
REAL = {"expr": "exp(-x[0] * x[0] / 4.0)", "domain": "real_line",
        "exact": 2 * math.sqrt(math.pi)}
HEMI = {"expr": "x[2] * x[2]", "domain": "hemisphere", "exact": 2 * math.pi / 3}
CUBE = {"expr": "exp(x[0] + x[1])", "exact": (math.e - 1) ** 2}
G = {"expr": "1.0 + x[0] + x[1]", "exact": 2.0}
CONE = {"warp": "cone", "cos_theta_max": 0.5}

# (integrand, d, estimator A, estimator B): B differs from A in numbers only
PAIRS = [
    (HALF, 1, {"type": "is", "warp": "exponential", "rate": 0.5},
     {"type": "is", "warp": "exponential", "rate": 2.0}),
    (REAL, 1, {"type": "is", "warp": "normal"},
     {"type": "is", "warp": "normal", "std": 2.0, "mean": 0.5}),
    (CUBE, 2, {"type": "is", "warp": "power", "exponent": 0.8},
     {"type": "is", "warp": "power", "exponent": -0.5}),
    (CUBE, 2, {"type": "is", "warp": "tabulated", "weights": [1, 2, 3]},
     {"type": "is", "warp": "tabulated", "weights": [3, 0.5, 1]}),
    (CUBE, 2, {"type": "is", "warp": "rejection", "density": "6.0 * x * (1.0 - x)",
               "bound": 1.5, "candidates": 32},
     {"type": "is", "warp": "rejection", "density": "6.0 * x * (1.0 - x)", "bound": 1.8,
      "candidates": 32}),
    (HEMI, 2, {"type": "is", "warp": "cone", "cos_theta_max": 0.5},
     {"type": "is", "warp": "cone", "cos_theta_max": 0.9}),
    (HEMI, 2, {"type": "mis", "strategies": ["cosine_hemisphere", CONE],
               "heuristic": "power", "beta": 3.0},
     {"type": "mis", "strategies": ["cosine_hemisphere", dict(CONE, cos_theta_max=0.7)],
      "heuristic": "power", "beta": 0.5}),
    (HEMI, 2, {"type": "mis", "strategies": [dict(CONE, count=3), "uniform_hemisphere"],
               "mode": "one_sample"},
     {"type": "mis", "strategies": [CONE, {"warp": "uniform_hemisphere", "count": 2}],
      "mode": "one_sample"}),
    (CUBE, 2, {"type": "control_variate", "g": G, "coefficient": 1.5},
     {"type": "control_variate", "g": dict(G, exact=2.5), "coefficient": 0.25}),
]
IDS = [f"{a['warp'] if 'warp' in a else a['type']}-{i}" for i, (_, _, a, _) in enumerate(PAIRS)]


def composed(spec, d, estimator):
    return resolve_integrand(dict(spec, estimator=estimator), d)


@pytest.mark.parametrize("spec, d, a, b", PAIRS, ids=IDS)
def test_numbers_are_parameters_not_source(spec, d, a, b):
    fa, fb = composed(spec, d, a), composed(spec, d, b)
    va = codegen.estimate_variant("sobol", "owen", fa, fa.dim)
    vb = codegen.estimate_variant("sobol", "owen", fb, fb.dim)
    assert va.source() == vb.source()
    assert va.key() == vb.key()
    assert len(fa.params) == len(fb.params) and not np.array_equal(fa.params, fb.params)


def test_structure_still_makes_programs():
    # integers that shape the code (counts, candidates, bins) stay in the source
    two = composed(HEMI, 2, {"type": "mis", "strategies": [dict(CONE, count=2),
                                                          "uniform_hemisphere"]})
    one = composed(HEMI, 2, {"type": "mis", "strategies": [CONE, "uniform_hemisphere"]})
    assert two.structural_key != one.structural_key
    bins3 = composed(CUBE, 2, {"type": "is", "warp": "tabulated", "weights": [1, 2, 3]})
    bins2 = composed(CUBE, 2, {"type": "is", "warp": "tabulated", "weights": [1, 2]})
    assert bins3.structural_key != bins2.structural_key


def test_cells_differing_in_a_number_share_one_built_program(dev):
    # a fresh context: its program cache starts empty, so Device.builds counts from 0
    fresh = get_device(cl.Context([dev.device]))
    rates = (0.5, 2.0)
    got = [mcqcl.estimate(HALF, "sobol", d=1, n=[256, 1024], randomize="owen", seed=3,
                          trials=2, device=fresh,
                          estimator={"type": "is", "warp": "exponential", "rate": r})
           for r in rates]
    assert fresh.builds == 1
    # ... and each cell computed with its own rate: the NumPy estimate on the same points
    for r, df in zip(rates, got):
        for t in range(2):
            u = mcqcl.points("sobol", 1024, 1, randomize="owen", seed=3, trial=t)[:, 0]
            x = -np.log1p(-u) / r
            want = np.mean(x * np.exp(-x) / (r * np.exp(-r * x)))
            row = df[(df.trial == t) & (df.n == 1024)]
            assert row.estimate.iloc[0] == pytest.approx(want, rel=1e-12)


def test_scene_source_does_not_hold_its_numbers():
    base = {"bsdf": {"type": "lambert", "albedo": 0.8},
            "lights": [{"type": "sphere", "center": [0, 0, 2], "radius": 0.5,
                        "radiance": 1.0}],
            "medium": {"sigma_t": 0.3}, "point": {"position": [0, 0, 0]}}
    other = dict(base, medium={"sigma_t": 0.7},
                 lights=[dict(base["lights"][0], radiance=3.0, radius=0.25)])
    a, _ = scene.generate(scene.parse_scene(base), "mis_balance")
    b, _ = scene.generate(scene.parse_scene(other), "mis_balance")
    assert a == b


def test_csource_blocks_and_params():
    src = CSource().comment("a */ b").define("K", 2)
    with src.block("int f(void)"):
        src.line("return K;")
    assert src.text() == "/* a * / b */\n#define K 2\nint f(void)\n{\n    return K;\n}\n"
    p = Params([1.0])
    assert p.value(0.5) == "prm[1]" and p.table([1.0, 2.0]) == "(prm + 2)"
    assert p.data == [1.0, 0.5, 1.0, 2.0]
    with pytest.raises(ValueError, match="not finite"):
        p.value(math.inf)
