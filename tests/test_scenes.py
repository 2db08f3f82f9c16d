"""Scenes (mcqcl/catalog/scene.py, kernels/scene*.h, kernels/scene/render.cl): validation errors name
the key path; generated kernels hold only the effects a scene has; the analytic
references agree with NumPy Monte Carlo and quadrature oracles; every strategy is
unbiased on the analytic scenes; the balance heuristic obeys Veach's variance bound;
studies, the CLI's ``source`` and the API accept scene integrands; images match the
per-pixel closed form."""
import math

import numpy as np
import pytest
import yaml

from mcqcl import codegen, engine
from mcqcl.catalog import scene
from mcqcl.study.config import StudyError, parse_study
from mcqcl.errors import McqclError
from mcqcl.catalog.integrands import resolve_integrand

STRATEGIES = tuple(scene.STRATEGIES)
LAMBERT = {"type": "lambert", "albedo": 0.8}
ORIGIN = {"position": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}
DISK = {"type": "disk", "center": [0.0, 0.0, 1.0], "normal": [0.0, 0.0, -1.0], "radius": 0.6,
        "radiance": 4.0}
HALF_OCCLUDER = {"type": "quad", "corner": [0.0, -1.0, 0.5], "edge1": [1.0, 0.0, 0.0],
                 "edge2": [0.0, 2.0, 0.0]}
SCENES = {
    "sphere": {"point": ORIGIN, "bsdf": LAMBERT, "lights": [
        {"type": "sphere", "center": [0.4, 0.3, 1.2], "radius": 0.5, "radiance": 4.0}]},
    "disk": {"point": ORIGIN, "bsdf": LAMBERT, "lights": [DISK]},
    "quad": {"point": ORIGIN, "bsdf": LAMBERT, "lights": [
        {"type": "quad", "corner": [-0.2, -0.5, 1.0], "edge1": [0.0, 1.0, 0.0],
         "edge2": [1.2, 0.0, 0.0], "radiance": 4.0}]},
    "half_occluded": {"point": ORIGIN, "bsdf": LAMBERT, "lights": [DISK],
                      "occluders": [HALF_OCCLUDER]},
    "disk_medium": {"point": ORIGIN, "bsdf": LAMBERT, "lights": [DISK],
                    "medium": {"sigma_t": 0.7}},
    "environment_phong": {"point": ORIGIN, "bsdf": {"type": "phong", "exponent": 30.0,
                                                    "albedo": 0.9},
                          "lights": [{"type": "environment", "radiance": 1.5}]},
}
SEED = 20260701


def _estimates(dev, f, n=1 << 13, trials=16, sampler="random", randomize="none", lanes=16):
    res = engine.run_pass(dev, sampler, randomize, f, f.dim, n, trials, SEED,
                          report_powers=False, lanes=lanes)
    return np.asarray(res.sums[n], dtype=float).reshape(trials, -1)[:, 0] / n


def _full_source(f):
    return codegen.estimate_variant("random", "none", f, f.dim).source()


# ---- validation ----------------------------------------------------------------------
@pytest.mark.parametrize("bad, message", [
    ({"bsdf": LAMBERT, "lights": [DISK]}, "scene: give a shading point"),
    ({"point": ORIGIN, "bsdf": LAMBERT}, "scene.lights: missing"),
    ({"point": ORIGIN, "bsdf": LAMBERT, "lights": [{"type": "spot"}]},
     "scene.lights[0].type: unknown light type 'spot'; choose one of sphere, disk, quad, "
     "environment"),
    ({"point": ORIGIN, "bsdf": LAMBERT, "lights": [dict(DISK, radius=-1)]},
     "scene.lights[0].radius: expected a number > 0, got -1"),
    ({"point": ORIGIN, "bsdf": {"type": "oren_nayar"}, "lights": [DISK]},
     "scene.bsdf.type: unknown BSDF 'oren_nayar'; choose one of lambert, phong, "
     "blinn_phong, ggx"),
    ({"point": ORIGIN, "bsdf": {"type": "phong", "roughness": 0.1}, "lights": [DISK]},
     "scene.bsdf.roughness: unknown key; allowed keys are type, albedo, exponent"),
    ({"point": ORIGIN, "bsdf": LAMBERT, "lights": [
        {"type": "quad", "corner": [0, 0, 1], "edge1": [1, 0, 0], "edge2": [1, 1, 0],
         "radiance": 1}]}, "scene.lights[0]: edge1 and edge2 must be perpendicular"),
    ({"point": ORIGIN, "bsdf": LAMBERT, "lights": [
        {"type": "sphere", "center": [0, 0, 0.5], "radius": 1.0, "radiance": 1}]},
     "scene.lights[0]: a shading point lies inside this sphere"),
    ({"point": ORIGIN, "bsdf": LAMBERT, "lights": [{"type": "environment", "radiance": 1}],
      "medium": {"sigma_t": 0.1}}, "scene.medium: an environment light is at infinity"),
    ({"point": ORIGIN, "bsdf": LAMBERT, "lights": [DISK],
      "medium": {"sigma_t": 0.1, "transmittance": "delta"}},
     "scene.medium.transmittance: unknown transmittance estimator 'delta'; choose one of "
     "exact, track_length"),
    ({"point": dict(ORIGIN, wo=[1, 0, -1]), "bsdf": LAMBERT, "lights": [DISK]},
     "scene.point.wo: the outgoing (view) direction must be above the surface"),
    ({"point": ORIGIN, "bsdf": LAMBERT, "lights": [DISK], "fog": 1},
     "scene.fog: unknown key; allowed keys are point, image, bsdf, lights, occluders, medium"),
])
def test_scene_errors_name_the_key_path(bad, message):
    with pytest.raises(McqclError) as exc:
        scene.parse_scene(bad)
    assert message in str(exc.value)


def test_study_entry_errors():
    base = {"name": "t", "n": [16], "samplers": ["random"]}
    with pytest.raises(StudyError, match=r"integrands\[0\].dims: a scene integrand has a "
                                         r"fixed dimension"):
        parse_study(dict(base, integrands=[{"scene": SCENES["disk"], "strategy": "light",
                                            "dims": [2]}]))
    with pytest.raises(StudyError, match=r"integrands\[0\].strategy: unknown strategy "
                                         r"'path'; choose one of bsdf, light, mis_balance"):
        parse_study(dict(base, integrands=[{"scene": SCENES["disk"], "strategy": "path"}]))
    with pytest.raises(StudyError, match=r"integrands\[0\].scene.lights\[0\].radiance"):
        parse_study(dict(base, integrands=[{"scene": dict(SCENES["disk"], lights=[
            dict(DISK, radiance="bright")]), "strategy": "light"}]))
    with pytest.raises(StudyError, match=r"integrands\[0\].scene.point: missing"):
        parse_study(dict(base, integrands=[{"scene": {
            "image": {"width": 4, "height": 4}, "bsdf": LAMBERT, "lights": [DISK]},
            "strategy": "light"}]))


# ---- compile only what is called for --------------------------------------------------
EFFECT_WORDS = {
    "occluders": ("occluder",),
    "medium": ("transmittance", "sigma_t", "scene_medium.h"),
    "sphere": ("mcq_light_sphere",), "disk": ("mcq_light_disk",), "quad": ("mcq_light_quad",),
    "environment": ("mcq_light_environment",),
}


@pytest.mark.parametrize("name", ["sphere", "disk", "quad", "half_occluded", "disk_medium",
                                  "environment_phong"])
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_source_holds_only_its_effects(name, strategy):
    spec = SCENES[name]
    f = scene.scene_integrand(spec, strategy, reference=False)
    src = _full_source(f)
    have = {"occluders": bool(spec.get("occluders")), "medium": "medium" in spec}
    for light_type in ("sphere", "disk", "quad", "environment"):
        have[light_type] = any(l["type"] == light_type for l in spec["lights"])
    for effect, words in EFFECT_WORDS.items():
        for w in words:
            assert (w in src) == have[effect], (effect, w)
    for bsdf in scene.BSDF_PARAMS:
        assert (f"mcq_bsdf_{bsdf}_" in src) == (spec["bsdf"]["type"] == bsdf), bsdf
    assert ("heuristic(1," in src) == strategy.startswith("mis_")
    assert ("mcq_power_heuristic(1," in src) == (strategy == "mis_power")
    # One light, no occluder: no visibility test in the light sample at all.
    if not have["occluders"] and strategy != "bsdf":
        assert "in the way" not in src and "mcq_mask open" not in src


def test_track_length_and_blockers_only_where_needed():
    track = dict(SCENES["disk_medium"], medium={"sigma_t": 0.7, "transmittance": "track_length"})
    code, lay = scene.generate(scene.parse_scene(track), "mis_balance")
    assert code.count("mcq_medium_transmittance_track(") == 2 and lay.dim == 6
    code, _ = scene.generate(scene.parse_scene(SCENES["disk_medium"]), "light")
    assert "_track" not in code and "mcq_medium_transmittance(" in code
    # Two lights far apart: neither can block the other from the point; close: they can.
    far = {"point": ORIGIN, "bsdf": LAMBERT, "lights": [
        {"type": "sphere", "center": [-3.0, 0.0, 1.0], "radius": 0.2, "radiance": 1.0},
        {"type": "sphere", "center": [3.0, 0.0, 1.0], "radius": 0.2, "radiance": 1.0}]}
    code, _ = scene.generate(scene.parse_scene(far), "light")
    assert "in the way" not in code
    near = dict(far, lights=[far["lights"][0], dict(far["lights"][1], center=[-1.5, 0, 0.5])])
    code, _ = scene.generate(scene.parse_scene(near), "light")
    assert "light 1 (sphere) in the way" in code and "light 0 (sphere) in the way" not in code


def test_culled_blockers_never_block(dev, monkeypatch):
    """A grid of lights where most pairs are culled: the same numbers as with every
    blocker compiled."""
    lights = [{"type": "sphere", "center": [x, y, 1.0], "radius": r, "radiance": 1.0}
              for x, y, r in [(-1, -1, 0.05), (1, -1, 0.3), (-1, 1, 0.3), (1, 1, 0.05)]]
    spec = {"point": {"position": [0.2, 0.1, 0.0]}, "image": {"width": 8, "height": 8},
            "bsdf": LAMBERT, "lights": lights}
    culled = scene.scene_integrand(spec, "light", reference=False)
    n_culled = culled.code.count("in the way")
    monkeypatch.setattr(scene, "may_block", lambda *a: True)
    scene._blocking.cache_clear()
    scene.generate.cache_clear()
    try:
        full = scene.scene_integrand(spec, "light", reference=False)
    finally:
        scene._blocking.cache_clear()
        scene.generate.cache_clear()
    assert full.code.count("in the way") == 12 > n_culled
    np.testing.assert_array_equal(_estimates(dev, culled, n=4096, trials=2),
                                  _estimates(dev, full, n=4096, trials=2))


# ---- analytic references against NumPy oracles -----------------------------------------
def _area_mc(rng, n, sample, p, normal, radiance, blocked=None, sigma=0.0):
    """Irradiance E = int L cos cos_l / d^2 exp(-sigma d) dA by uniform area sampling:
    ``sample(n)`` gives points, their unit normals and the area."""
    y, ny, area = sample(n)
    v = y - p
    d = np.linalg.norm(v, axis=1)
    w = v / d[:, None]
    cos = np.clip(w @ normal, 0.0, None)
    cos_l = np.clip(-(w * ny).sum(axis=1), 0.0, None)
    g = radiance * cos * cos_l / d ** 2 * area * np.exp(-sigma * d)
    if blocked is not None:
        g = np.where(blocked(w, d), 0.0, g)
    return g.mean(), g.std(ddof=1) / math.sqrt(n)


def _disk_sampler(rng, c, n_l, r):
    t, b = scene._basis(np.asarray(n_l, float))

    def sample(n):
        rho, phi = r * np.sqrt(rng.random(n)), 2 * np.pi * rng.random(n)
        y = np.asarray(c) + (rho * np.cos(phi))[:, None] * t + (rho * np.sin(phi))[:, None] * b
        return y, np.broadcast_to(n_l, y.shape), np.pi * r * r
    return sample


def test_analytic_references_against_numpy_monte_carlo():
    rng = np.random.default_rng(SEED)
    p, nrm = np.zeros(3), np.array([0.0, 0.0, 1.0])
    n = 1 << 21
    rho = LAMBERT["albedo"]

    def check(name, sample, blocked=None, sigma=0.0):
        ref = scene.analytic_reference(scene.parse_scene(SCENES[name]))
        assert ref is not None, name
        m, se = _area_mc(rng, n, sample, p, nrm, 4.0, blocked, sigma)
        assert abs(rho / np.pi * m - ref[0]) < 4.5 * rho / np.pi * se, (name, ref, m, se)

    c = np.array([0.4, 0.3, 1.2])

    def sphere(n):
        z = 2 * rng.random(n) - 1
        phi = 2 * np.pi * rng.random(n)
        s = np.sqrt(1 - z * z)
        ny = np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)
        return c + 0.5 * ny, ny, 4 * np.pi * 0.25

    check("sphere", sphere)
    check("disk", _disk_sampler(rng, DISK["center"], DISK["normal"], 0.6))
    o, e1, e2 = np.array([-0.2, -0.5, 1.0]), np.array([0.0, 1.0, 0.0]), np.array([1.2, 0, 0])

    def quad(n):
        u = rng.random((n, 2))
        y = o + u[:, :1] * e1 + u[:, 1:] * e2
        return y, np.broadcast_to(np.cross(e1, e2) / 1.2, y.shape), 1.2

    check("quad", quad)
    # Half occlusion: the rectangle x in [0, 1] at z = 0.5 hides the rays that cross it.
    check("half_occluded", _disk_sampler(rng, DISK["center"], DISK["normal"], 0.6),
          blocked=lambda w, d: (w[:, 0] * (0.5 / w[:, 2]) >= 0.0)
          & (w[:, 0] * (0.5 / w[:, 2]) <= 1.0) & (np.abs(w[:, 1] * (0.5 / w[:, 2])) <= 1.0))
    check("disk_medium", _disk_sampler(rng, DISK["center"], DISK["normal"], 0.6), sigma=0.7)


def test_polygon_formula_and_phong_normalization_against_quadrature():
    from scipy import integrate

    # A rectangle light straight above: Lambert's formula against the area integral.
    h, a, b = 0.8, 0.9, 0.5
    verts = [np.array(v) for v in ([-a, -b, h], [a, -b, h], [a, b, h], [-a, b, h])]
    quad_val, _ = integrate.dblquad(lambda y, x: h * h / (x * x + y * y + h * h) ** 2,
                                    -a, a, -b, b, epsabs=1e-13, epsrel=1e-12)
    assert scene.polygon_irradiance(np.zeros(3), [0, 0, 1], verts, 1.0) == pytest.approx(
        quad_val, rel=1e-10)
    # The normalized Phong lobe seen along the normal reflects exactly the albedo.
    e = 30.0
    val, _ = integrate.quad(lambda t: (e + 2) / (2 * np.pi) * np.cos(t) ** e * np.cos(t)
                            * np.sin(t) * 2 * np.pi, 0, np.pi / 2, epsabs=1e-14)
    assert val == pytest.approx(1.0, rel=1e-12)
    ref = scene.analytic_reference(scene.parse_scene(SCENES["environment_phong"]))
    assert ref[0] == pytest.approx(0.9 * 1.5)


# ---- unbiasedness ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["sphere", "disk", "quad", "half_occluded", "disk_medium",
                                  "environment_phong"])
def test_every_strategy_is_unbiased_on_analytic_scenes(dev, name):
    for strategy in STRATEGIES:
        f = scene.scene_integrand(SCENES[name], strategy)
        assert f.exact_kind == "exact" and f.exact_se == 0.0
        est = _estimates(dev, f)
        assert np.isfinite(est).all()
        m, se = est.mean(), est.std(ddof=1) / math.sqrt(len(est))
        assert abs(m - f.exact) <= 4 * se + 1e-14 * abs(f.exact), (name, strategy, m, f.exact, se)


def test_track_length_transmittance_is_unbiased(dev):
    spec = dict(SCENES["disk_medium"], medium={"sigma_t": 0.7, "transmittance": "track_length"})
    f = scene.scene_integrand(spec, "mis_power")
    est = _estimates(dev, f)
    assert abs(est.mean() - f.exact) <= 4 * est.std(ddof=1) / 4


@pytest.mark.parametrize("bsdf", [{"type": "phong", "exponent": 25.0, "albedo": 0.9},
                                  {"type": "blinn_phong", "exponent": 40.0, "albedo": 0.9},
                                  {"type": "ggx", "roughness": 0.25, "albedo": 0.9}])
def test_glossy_strategies_agree(dev, bsdf):
    """No closed form: BSDF sampling (the sampling weight), light sampling (the BSDF's
    value) and MIS (both pdfs) must estimate one number; the view is oblique."""
    spec = {"point": dict(ORIGIN, wo=[0.5, 0.0, 0.8]), "bsdf": bsdf, "lights": [
        {"type": "sphere", "center": [-0.6, 0.1, 1.0], "radius": 0.4, "radiance": 3.0}]}
    means = {}
    for strategy in ("bsdf", "light", "mis_balance"):
        est = _estimates(dev, scene.scene_integrand(spec, strategy, reference=False),
                         n=1 << 14)
        means[strategy] = (est.mean(), est.std(ddof=1) / 4)
    for a in means:
        for b in means:
            (ma, sa), (mb, sb) = means[a], means[b]
            assert abs(ma - mb) <= 4 * math.hypot(sa, sb), means


def test_environment_with_lights_and_occluders_agree(dev):
    """The environment behind a sphere light and an occluder: every strategy estimates
    one number (the sky only where nothing else is hit, blockers in both directions)."""
    spec = {"point": ORIGIN, "bsdf": LAMBERT,
            "lights": [{"type": "environment", "radiance": 0.5},
                       {"type": "sphere", "center": [0.5, 0.0, 1.0], "radius": 0.4,
                        "radiance": 3.0}],
            "occluders": [{"type": "disk", "center": [-0.4, 0.2, 0.8], "normal": [0, 0, 1],
                           "radius": 0.5}]}
    means = {}
    for strategy in ("bsdf", "light", "mis_power"):
        est = _estimates(dev, scene.scene_integrand(spec, strategy, reference=False),
                         n=1 << 14)
        means[strategy] = (est.mean(), est.std(ddof=1) / 4)
    (mb, sb), (ml, sl), (mm, sm) = means.values()
    assert abs(mb - ml) <= 4 * math.hypot(sb, sl) and abs(mm - ml) <= 4 * math.hypot(sm, sl)


def test_zero_densities_give_zero_not_nan(dev):
    """A rectangle light facing away (every pdf and value 0) and a sphere light half below
    the horizon: finite estimates, exactly 0 for the first, in agreement for the second."""
    away = dict(SCENES["quad"], lights=[dict(SCENES["quad"]["lights"][0],
                                             edge1=[1.2, 0.0, 0.0], edge2=[0.0, 1.0, 0.0])])
    assert scene.analytic_reference(scene.parse_scene(away))[0] == 0.0
    for strategy in STRATEGIES:
        est = _estimates(dev, scene.scene_integrand(away, strategy), n=4096, trials=2)
        assert (est == 0.0).all(), strategy
    low = dict(SCENES["sphere"], lights=[{"type": "sphere", "center": [1.0, 0.0, 0.1],
                                          "radius": 0.5, "radiance": 2.0}])
    assert scene.analytic_reference(scene.parse_scene(low)) is None
    est = {s: _estimates(dev, scene.scene_integrand(low, s, reference=False), n=1 << 14)
           for s in ("light", "mis_balance")}
    assert all(np.isfinite(e).all() for e in est.values())
    assert abs(est["light"].mean() - est["mis_balance"].mean()) <= 4 * math.hypot(
        est["light"].std(ddof=1) / 4, est["mis_balance"].std(ddof=1) / 4)


def test_estimated_reference_is_labelled_and_cached(dev, tmp_path, monkeypatch):
    monkeypatch.setenv("MCQCL_CACHE_DIR", str(tmp_path))
    spec = {"point": ORIGIN, "bsdf": {"type": "ggx", "roughness": 0.3}, "lights": [DISK]}
    settings = {"n": 1 << 12, "trials": 4, "seed": 3}
    f = scene.scene_integrand(spec, "light", reference_settings=settings)
    assert f.exact_kind == "estimated" and f.exact_se > 0 and "estimated" in f.reference_note
    assert (tmp_path / "scene_references.json").is_file()
    scene._REF_CACHE.clear()
    g = scene.scene_integrand(spec, "bsdf", reference_settings=settings)   # from disk
    assert (g.exact, g.exact_se) == (f.exact, f.exact_se)


# ---- Veach's bound ------------------------------------------------------------------------
@pytest.mark.parametrize("spec", [
    SCENES["sphere"],                                          # light sampling is best
    {"point": ORIGIN, "bsdf": {"type": "phong", "exponent": 400.0},  # BSDF sampling is best
     "lights": [{"type": "sphere", "center": [0.1, 0.0, 1.0], "radius": 0.6,
                 "radiance": 2.0}]},
], ids=["light_wins", "bsdf_wins"])
def test_balance_heuristic_obeys_veachs_bound(dev, spec):
    """Veach (1997), Theorem 9.2: with n_i samples from each strategy i, the balance
    heuristic's estimator F^ and any other unbiased combination F of the same samples
    (any weights w_i summing to one where f != 0) satisfy

        V[F^] - V[F] <= (1 / min_i n_i - 1 / sum_i n_i) mu^2,   mu = int f.

    Here n_bsdf = n_light = 1, and F the best single strategy (weights 1 and 0):
    V[balance] <= min(V[bsdf], V[light]) + mu^2 / 2. Variances per sample, from the
    second moments of the estimators integrated on scrambled Sobol points."""
    mean = _estimates(dev, scene.scene_integrand(spec, "mis_balance", reference=False),
                      n=1 << 16, trials=4, sampler="sobol", randomize="owen").mean()
    var = {}
    for strategy in ("bsdf", "light", "mis_balance"):
        f2 = scene.scene_integrand(spec, strategy, moment=2, reference=False)
        m2 = _estimates(dev, f2, n=1 << 16, trials=4, sampler="sobol", randomize="owen").mean()
        var[strategy] = m2 - mean ** 2
    best = min(var["bsdf"], var["light"])
    assert var["mis_balance"] <= best + 0.5 * mean ** 2, (var, mean)
    # MIS is close to the better strategy, far from the worse one.
    assert var["mis_balance"] < 0.25 * max(var["bsdf"], var["light"]), var


# ---- studies, CLI, API ---------------------------------------------------------------------
def test_scene_integrands_in_a_study(tmp_path, capsys):
    study = {"name": "scenes", "n": [64, 256], "dims": [3], "samplers": ["random"],
             "estimators": ["antithetic"],
             "integrands": [{"name": "disk/light", "scene": SCENES["disk"], "strategy": "light"},
                            {"name": "disk/mis", "scene": SCENES["disk"],
                             "strategy": "mis_power", "trials": 4}]}
    s = parse_study(study)
    assert [(c.integrand, c.d, c.estimator) for c in s.cells] == [
        ("disk/light", 2, "mc"), ("disk/mis", 4, "mc")]
    f = resolve_integrand(s.cells[1].integrand_spec, s.cells[1].d)
    assert isinstance(f, scene.SceneIntegrand) and f.dim == 4 and f.exact_kind == "exact"
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(study))
    from mcqcl.cli import main

    assert main(["source", str(path), "--cell", "1"]) == 0
    out = capsys.readouterr().out
    assert "mcq_scene_radiance" in out and "mcq_power_heuristic(1, pdf_l" in out
    assert "occluder" not in out and "transmittance" not in out


def test_api_estimate_takes_a_scene(dev):
    import mcqcl

    spec = {"scene": SCENES["quad"], "strategy": "light", "name": "quad"}
    df = mcqcl.estimate(spec, "sobol", d=2, n=[1024], trials=4, randomize="owen")
    assert (df.error.abs() < 1e-3).all() and (df.integrand == "quad").all()
    with pytest.raises(McqclError, match="takes 2 uniforms per sample, so d must be 2, got 3"):
        mcqcl.estimate(spec, "sobol", d=3, n=[1024])


def test_lanes_give_the_scalar_results(dev):
    """Every value is lane-safe: scalar work-items and 16 lanes give the same numbers on
    a scene with two light types, occluders and a track-length medium."""
    spec = {"point": {"position": [0.1, -0.2, 0.0], "normal": [0.1, 0.0, 1.0]},
            "bsdf": {"type": "phong", "exponent": 12.0},
            "lights": [dict(DISK, center=[0.3, 0.0, 1.2]),
                       {"type": "quad", "corner": [-1.0, -0.5, 0.9], "edge1": [0.0, 1.0, 0.0],
                        "edge2": [0.6, 0.0, 0.0], "radiance": 2.0}],
            "occluders": [{"type": "sphere", "center": [0.2, 0.1, 0.6], "radius": 0.15},
                          {"type": "disk", "center": [-0.5, 0.0, 0.5], "normal": [0, 0, 1],
                           "radius": 0.2}],
            "medium": {"sigma_t": 0.4, "transmittance": "track_length"}}
    f = scene.scene_integrand(spec, "mis_power", reference=False)
    a = _estimates(dev, f, n=4096, trials=2, lanes=1)
    b = _estimates(dev, f, n=4096, trials=2, lanes=16)
    assert np.isfinite(a).all()
    np.testing.assert_array_equal(a, b)


# ---- images ----------------------------------------------------------------------------------
def test_render_matches_the_closed_form_per_pixel(dev):
    spec = dict(SCENES["sphere"], image={"width": 12, "height": 8, "x": [-1.5, 1.5],
                                         "y": [-1.0, 1.0]})
    img = scene.render(spec, "light", 256, sampler="sobol", randomize="owen")
    assert img.shape == (8, 12)
    ys = 1.0 - (np.arange(8) + 0.5) * 0.25
    xs = -1.5 + (np.arange(12) + 0.5) * 0.25
    want = np.array([[scene.sphere_light_lambert([x, y, 0.0], [0, 0, 1], [0.4, 0.3, 1.2], 0.5,
                                                 4.0, 0.8) for x in xs] for y in ys])
    np.testing.assert_allclose(img, want, rtol=2e-3)
    noisy = scene.render(spec, "bsdf", 4)
    assert np.isfinite(noisy).all() and not np.allclose(noisy, want, rtol=0.1)
    shadow = dict(SCENES["half_occluded"], image={"width": 16, "height": 16})
    for strategy in STRATEGIES:
        assert np.isfinite(scene.render(shadow, strategy, 4)).all()


def test_estimated_reference_is_labelled_in_every_table(dev, tmp_path, monkeypatch):
    monkeypatch.setenv("MCQCL_CACHE_DIR", str(tmp_path))
    import pandas as pd

    import mcqcl

    study = {"name": "est", "seed": 1, "trials": 4, "n": [64, 256, 1024],
             "samplers": ["random"],
             "integrands": [{"name": "ggx", "strategy": "light",
                             "reference": {"n": 1 << 12, "trials": 4, "seed": 3},
                             "scene": {"point": ORIGIN,
                                       "bsdf": {"type": "ggx", "roughness": 0.3},
                                       "lights": [DISK]}}]}
    out = mcqcl.run_study(study, tmp_path / "out", quiet=True, make_plots=False)
    for table in ("trials.csv", "summary.csv", "slopes.csv"):
        df = pd.read_csv(out / table)
        assert set(df.exact_kind) == {"estimated"}, table
        assert (df.exact_se > 0).all(), table
