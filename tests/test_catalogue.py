"""The catalogue declares what theory needs, and every entry is documented.

Walks the catalogue (samplers, randomizations, integrand families, warps, estimator
types): a new entry without a theory class, or missing from the README and docs/, fails
here. See docs/ARCHITECTURE.md for the checklists these enforce.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from mcqcl.analysis.theory import FAMILIES, KINDS, theory_rate
from mcqcl.catalog.estimators import ESTIMATORS, WARPS
from mcqcl.catalog.integrands import resolve_integrand
from mcqcl.catalog.registry import INTEGRAND_FAMILIES, RANDOMIZATIONS, SAMPLERS, SMOOTHNESS

ROOT = Path(__file__).resolve().parents[1]


def _docs() -> str:
    return "\n".join(p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])


@pytest.mark.parametrize("name", sorted(SAMPLERS))
def test_sampler_declares_its_theory_class(name):
    s = SAMPLERS[name]
    assert s.family in FAMILIES
    assert s.digital_net in (True, False)
    if s.digital_net:
        assert "owen" in s.randomizations or "lms" in s.randomizations


@pytest.mark.parametrize("name", sorted(RANDOMIZATIONS))
def test_randomization_declares_its_kind(name):
    assert RANDOMIZATIONS[name].kind in KINDS
    # a random randomization is never of kind none, a deterministic one always is
    assert (RANDOMIZATIONS[name].kind == "none") == (not RANDOMIZATIONS[name].random)


def test_every_randomization_has_its_hooks_header_and_no_header_is_orphaned():
    """One kernels/randomize/randomize_<name>.h per catalogue entry (codegen includes
    exactly that one), each implementing randomize.h's contract; no header without an
    entry."""
    kdir = ROOT / "kernels" / "randomize"
    headers = {p.name for p in (ROOT / "kernels").rglob("randomize_*.h")}
    assert headers == {r.header for r in RANDOMIZATIONS.values()}
    for r in RANDOMIZATIONS.values():
        text = (kdir / r.header).read_text()
        assert '#include "randomize.h"' in text, r.header
        assert f"#define MCQ_RAND_RANDOM {int(r.random)}" in text, r.header


@pytest.mark.parametrize("name", sorted(INTEGRAND_FAMILIES))
def test_integrand_family_declares_its_smoothness(name):
    assert INTEGRAND_FAMILIES[name].smoothness in SMOOTHNESS[:3]


@pytest.mark.parametrize("name", sorted(WARPS))
def test_warp_declares_what_it_does_to_smoothness(name):
    assert WARPS[name].smoothness in SMOOTHNESS


@pytest.mark.parametrize("pair", [(s, r) for s in sorted(SAMPLERS)
                                  for r in SAMPLERS[s].randomizations])
@pytest.mark.parametrize("smooth", SMOOTHNESS)
def test_every_pair_has_a_theory(pair, smooth):
    """Every (sampler, randomize) pair, at every smoothness class and a few d: a rate, or
    NaN with a statement of why theory gives no power law; never 'unknown'."""
    for d in (1, 2, 5):
        rate, desc = theory_rate(*pair, "f", d, smoothness=smooth)
        assert "unknown" not in desc, (pair, smooth, d, desc)
        assert math.isfinite(rate) or "no power law" in desc or "no rate is proven" in desc, \
            (pair, smooth, d, rate, desc)


@pytest.mark.parametrize("name", sorted(SAMPLERS) + sorted(RANDOMIZATIONS)
                         + sorted(INTEGRAND_FAMILIES) + sorted(WARPS) + sorted(ESTIMATORS))
def test_every_entry_is_documented(name):
    assert f"`{name}`" in _docs() or f"{name}" in _docs().split(), \
        f"{name} is in the catalogue but neither README.md nor docs/*.md names it"


def test_theory_follows_the_estimator_not_its_label():
    """A user-chosen name for a rejection estimator keeps the rejection theory (it was
    -1.5 under a name, -0.5 under the generated label, when theory read labels)."""
    spec = {"expr": "x[0] * x[1]", "exact": 0.25,
            "estimator": {"type": "is", "warp": "rejection", "density": "2.0 * x",
                          "bound": 2.0, "candidates": 24}}
    generated = resolve_integrand(spec, 2)
    named = resolve_integrand(dict(spec, estimator=dict(spec["estimator"], name="mine")), 2)
    assert named.estimator == "mine" and generated.estimator != "mine"
    assert generated.smoothness == named.smoothness == "rejection"
    for f in (generated, named):
        assert theory_rate("sobol", "owen", f.name, 2, estimator=f.estimator,
                           smoothness=f.smoothness)[0] == -0.5
    # the generated label alone still reads through the warp catalogue
    assert theory_rate("sobol", "owen", "f", 2, estimator=generated.estimator)[0] == -0.5
    # and a family's declared smoothness composes with the estimator's
    kinked = resolve_integrand({"name": "genz_continuous",
                                "estimator": {"type": "is", "warp": "power", "exponent": 1.0}}, 3)
    assert kinked.smoothness == "kink"


def test_scene_integrands_declare_their_smoothness():
    """BSDF sampling (and MIS's BSDF half) sees a light's outline as a jump in the
    uniforms; light sampling of an unoccluded light is as smooth as its map; an
    occluder's shadow edge
    is a jump for every strategy (configs/rendering.yaml's cells)."""
    from mcqcl.study.config import load_study

    study = load_study(ROOT / "configs" / "rendering.yaml")
    by_name = {c.integrand: c.smoothness for c in study.cells}
    assert by_name["sphere/light"] == by_name["quad/light"] == "smooth"
    assert by_name["disk/light"] == "kink"        # the concentric map's diagonals
    for light in ("sphere", "disk", "quad"):
        for strategy in ("bsdf", "mis_balance", "mis_power"):
            assert by_name[f"{light}/{strategy}"] == "discontinuous"
    assert by_name["half_occluded/light"] == "discontinuous"
    c = next(c for c in study.cells if c.integrand == "quad/bsdf" and c.sampler == "sobol")
    assert theory_rate(c.sampler, c.randomize, c.integrand, c.sampler_d,
                       smoothness=c.smoothness)[0] == pytest.approx(-0.75)
