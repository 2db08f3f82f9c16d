"""Rules on non-square domains (configs/domains.yaml): the exact values of the study
against scipy, the tensor Gauss rule through the warps on the device against a NumPy
tensor rule through the same maps, the rate a kinked map costs the rule and the one a
smooth map keeps, the warps' smoothness classes, and the geometric-convergence note of
a rule with several estimators (it mixed the estimators' rows and read -inf)."""
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import integrate

import mcqcl
from mcqcl.analysis import theory_rate
from mcqcl.catalog.integrands import resolve_integrand
from mcqcl.safeyaml import load_yaml

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "domains.yaml"


def _study():
    return load_yaml(CONFIG.read_text())


def _integrand(name):
    return next(g for g in _study()["integrands"] if g["name"] == name)


def test_exact_values_against_scipy():
    ex = {g["name"]: g["exact"] for g in _study()["integrands"]}
    disk = integrate.dblquad(lambda r, t: math.exp(r * math.cos(t)) * r, 0, 2 * math.pi,
                             0, 1, epsabs=1e-13)[0]
    assert ex["disk"] == pytest.approx(disk, rel=1e-12)
    hemi = integrate.dblquad(lambda t, p: math.cos(t) * math.exp(math.sin(t) * math.cos(p))
                             * math.sin(t), 0, 2 * math.pi, 0, math.pi / 2, epsabs=1e-13)[0]
    assert ex["hemisphere"] == pytest.approx(hemi, rel=1e-12)
    sphere = integrate.dblquad(lambda t, p: math.exp(math.cos(t)) * math.sin(t),
                               0, 2 * math.pi, 0, math.pi, epsabs=1e-13)[0]
    assert ex["sphere"] == pytest.approx(sphere, rel=1e-12)
    tri = integrate.dblquad(lambda x1, x0: math.exp(x0 + x1), 0, 1, 0, lambda x0: x0,
                            epsabs=1e-13)[0]
    assert ex["triangle"] == pytest.approx(tri, rel=1e-12)


def _concentric(u0, u1):
    """Shirley and Chiu's map as pbrt writes it (NumPy)."""
    a, b = 2 * u0 - 1, 2 * u1 - 1
    r = np.where(np.abs(a) > np.abs(b), a, b)
    phi = np.where(np.abs(a) > np.abs(b), np.pi / 4 * b / np.where(a == 0, 1, a),
                   np.pi / 2 - np.pi / 4 * a / np.where(b == 0, 1, b))
    return r * np.cos(phi), r * np.sin(phi)


def _gauss(m):
    t, w = np.polynomial.legendre.leggauss(m)
    u0, u1 = np.meshgrid((t + 1) / 2, (t + 1) / 2, indexing="ij")
    return u0.ravel(), u1.ravel(), np.outer(w / 2, w / 2).ravel()


def _estimate(name, estimator, ns):
    g = _integrand(name)
    est = next(e for e in g["estimators"] if e["name"] == estimator)
    spec = {k: v for k, v in g.items() if k not in ("estimators", "dims")}
    return mcqcl.estimate(spec, "gauss_legendre", d=2, n=ns, estimator=est)


def test_gauss_through_warps_equals_numpy(dev):
    df = _estimate("disk", "concentric", [64, 256])
    for row in df.itertuples():
        u0, u1, w = _gauss(int(round(math.sqrt(row.n))))
        x, _ = _concentric(u0, u1)
        assert row.estimate == pytest.approx(np.sum(w * np.exp(x)) * math.pi, rel=1e-12)
    df = _estimate("disk", "polar", [64])
    u0, u1, w = _gauss(8)
    x = u0 * np.cos(2 * np.pi * u1)
    assert df.estimate[0] == pytest.approx(np.sum(w * np.exp(x) * 2 * np.pi * u0), rel=1e-12)
    df = _estimate("triangle", "triangle_sqrt", [64])
    s = np.sqrt(u0)
    assert df.estimate[0] == pytest.approx(np.sum(w * np.exp(s + s * u1)) / 2, rel=1e-12)


def test_a_kink_costs_the_rule_its_rate_and_a_smooth_map_keeps_it(dev):
    exact = _integrand("disk")["exact"]
    kinked = _estimate("disk", "concentric", [256, 4096])
    err = np.abs(kinked.estimate - exact).to_numpy()
    slope = math.log(err[1] / err[0]) / math.log(16)
    assert -1.15 < slope < -0.85            # h^2 = N^-1 across the diagonals' kink
    assert err[1] > 1e-6
    smooth = _estimate("disk", "polar", [1024])
    assert abs(smooth.estimate[0] - exact) < 1e-13 * exact   # geometric: rounding
    cos = _estimate("hemisphere", "cosine", [1024])
    assert abs(cos.estimate[0] - exact) > 1e-6               # the lifted concentric map
    duffy = _estimate("triangle", "duffy", [64])
    tri = _integrand("triangle")["exact"]
    assert abs(duffy.estimate[0] - tri) < 1e-13
    sq = _estimate("triangle", "triangle_sqrt", [256, 4096])
    e = np.abs(sq.estimate - tri).to_numpy()
    assert -1.7 < math.log(e[1] / e[0]) / math.log(16) < -1.3   # sqrt(u0): ~N^-3/2


@pytest.mark.parametrize("warp,domain,smooth", [
    ("concentric_disk", "disk", "kink"), ("disk_polar", "disk", "smooth"),
    ("cosine_hemisphere", "hemisphere", "kink"),
    ("uniform_hemisphere", "hemisphere", "smooth"), ("uniform_sphere", "sphere", "smooth")])
def test_warp_smoothness(warp, domain, smooth):
    f = resolve_integrand({"expr": "1.0", "exact": 1.0, "domain": domain,
                           "estimator": {"type": "is", "warp": warp}}, 2)
    assert f.smoothness == smooth
    assert theory_rate("gauss_legendre", "none", "disk", 2,
                                      smoothness=f.smoothness)[0] == pytest.approx(
        -1.0 if smooth == "kink" else float("nan"), nan_ok=True)


def test_local_slopes_note_per_estimator(tmp_path, dev):
    g = _integrand("disk")
    study = {"name": "dom_small", "seed": 1, "trials": 2, "n": [16, 64, 256, 1024],
             "samplers": ["gauss_legendre"],
             "integrands": [{**g, "estimators": [e for e in g["estimators"]
                                                 if e["name"] in ("polar", "polar_sqrt")]}]}
    out = mcqcl.run_study(study, tmp_path / "o", quiet=True, make_plots=False)
    slopes = pd.read_csv(out / "slopes.csv")
    notes = slopes.note.astype(str).tolist()
    assert len(notes) == 2 and all("geometric convergence: local slope" in n for n in notes)
    assert not any("inf" in n for n in notes)
