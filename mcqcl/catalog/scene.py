"""Scenes: rendering-style integrands that compile only the effects they call for.

A scene is a YAML mapping: a shading point (or an image, a plane of shading points seen
from above), one BSDF, lights, optional occluders and an optional absorbing medium. With
a strategy (``bsdf``, ``light``, ``mis_balance``, ``mis_power``) it becomes one integrand
over the unit cube whose value is the per-sample estimator of the reflected radiance

    L_o(p, wo) = int f_r(wi, wo) L_i(p, wi) cos(theta_i) dwi,

so the engine's samplers, studies and tables apply unchanged. The generated OpenCL text
(:func:`generate`) holds only the effects the scene names: no occluders, no occlusion
code; no medium, no transmittance code; only the light and BSDF types used. Numbers (the
geometry, radiances, sigma_t) are kernel parameters at fixed offsets, so a program is
compiled once per scene structure and strategy.

Estimators (uniforms in this order: the BSDF's 2, then 2 per light, then one per traced
segment when the medium's transmittance is estimated by track length):

* ``bsdf``: wi from the BSDF's sampling warp, f cos / pdf times the radiance of the
  nearest object along wi (a light, seen from its emitting side, or nothing).
* ``light``: one sample of every light (sphere: uniform in the subtended cone; disk and
  quad: uniform in area, converted to solid angle with the geometry term d^2 / cos;
  environment: uniform on the sphere), f cos L / pdf when no other object is in the way.
  The estimator sums over lights: the integrand is the sum of per-light terms f_k.
* ``mis_balance`` / ``mis_power``: both, each light k with the BSDF as a pair of
  strategies (one sample each, Veach's multi-sample model): the light sample of k is
  weighted w(p_k, p_bsdf), the BSDF sample that reaches light k w(p_bsdf, p_k), with the
  balance or power (beta = 2) heuristic of warps.h. A zero pdf weighs 0, never NaN.

References: analytic where known (a sphere light fully above the horizon of a Lambertian
point, a disk light on the axis, a rectangle light by Lambert's polygon formula, a disk
light half occluded by a rectangle through the axis, a constant environment on a
Lambertian or normal-view Phong point; the on-axis disk in a medium by 1-D quadrature),
otherwise an estimated reference from a long scrambled-Sobol run of the balance-heuristic
estimator, stored with its standard error and labelled ``estimated`` (cached on disk).
"""
from __future__ import annotations

import functools
import hashlib
import json
import math
import numbers
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from . import weights
from ..csource import CSource
from ..errors import McqclError
from .registry import Integrand, rougher

STRATEGIES = {
    "bsdf": "BSDF sampling: the direction from the BSDF's warp",
    "light": "light sampling: one sample of every light (solid angle, or area with the "
             "geometry term)",
    "mis_balance": "multiple importance sampling, one BSDF and one light sample per light, "
                   "balance heuristic",
    "mis_power": "multiple importance sampling as mis_balance, power heuristic (beta = 2)",
}
SCENE_KEYS = ("point", "image", "bsdf", "lights", "occluders", "medium")
POINT_KEYS = ("position", "normal", "wo", "plate")
IMAGE_KEYS = ("width", "height", "x", "y", "z")
BSDF_PARAMS = {"lambert": ("albedo",), "phong": ("albedo", "exponent"),
               "blinn_phong": ("albedo", "exponent"), "ggx": ("albedo", "roughness")}
LIGHT_KEYS = {"sphere": ("center", "radius", "radiance"),
              "disk": ("center", "normal", "radius", "radiance"),
              "quad": ("corner", "edge1", "edge2", "radiance"),
              "environment": ("radiance",)}
#: What light sampling's map does to the uniforms (theory): the disk's concentric map is
#: continuous with kinks along its diagonals; the cone of a sphere and the quad's
#: parallelogram are smooth maps.
LIGHT_SAMPLING_SMOOTHNESS = {"sphere": "smooth", "disk": "kink", "quad": "smooth",
                             "environment": "smooth"}
OCCLUDER_KEYS = {"sphere": ("center", "radius"), "disk": ("center", "normal", "radius"),
                 "quad": ("corner", "edge1", "edge2")}
MEDIUM_KEYS = ("sigma_t", "transmittance")
TRANSMITTANCE = {"exact": "exp(-sigma_t d), evaluated",
                 "track_length": "the indicator of a free-flight distance (sampled by "
                                 "inversion) beyond d, one uniform per segment"}
ENTRY_KEYS = ("name", "scene", "strategy", "reference", "trials", "n")
REFERENCE_KEYS = ("n", "trials", "seed")
DEFAULT_REFERENCE = {"n": 1 << 20, "trials": 16, "seed": 7}
REFERENCE_STRATEGY = "mis_balance"

# Parameter layout (doubles): p, the frame (21), tmin, sigma_t, the image plane (x0, dx,
# y1, dy, z), the point's BSDF parameters, the plates' (2 each), then lights, occluders.
FRAME_OFF, TMIN_OFF, SIGMA_OFF, IMAGE_OFF, POINT_BSDF_OFF, PLATE_OFF = 3, 24, 25, 26, 31, 33
LIGHT_SIZE = {"sphere": 5, "disk": 15, "quad": 16, "environment": 1}
OCCLUDER_SIZE = {"sphere": 4, "disk": 7, "quad": 14}


# ---- validation ---------------------------------------------------------------------
def _fail(path: str, msg: str) -> McqclError:
    return McqclError(f"{path}: {msg}")


def _mapping(v, path: str, what: str) -> dict:
    if not isinstance(v, Mapping):
        raise _fail(path, f"expected a mapping {what}, got {v!r}")
    return dict(v)


def _keys(d: dict, allowed, path: str) -> None:
    for k in d:
        if k not in allowed:
            raise _fail(f"{path}.{k}", f"unknown key; allowed keys are {', '.join(allowed)}")


def _need(d: dict, key: str, path: str, what: str):
    if key not in d:
        raise _fail(f"{path}.{key}", f"missing; {what}")
    return d[key]


def _num(v, path: str, *, lo: float | None = None, lo_open: bool = False,
         hi: float | None = None) -> float:
    if not isinstance(v, numbers.Real) or isinstance(v, bool) or not math.isfinite(v):
        raise _fail(path, f"expected a finite number, got {v!r}")
    v = float(v)
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise _fail(path, f"expected a number {'>' if lo_open else '>='} {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        raise _fail(path, f"expected a number <= {hi:g}, got {v:g}")
    return v


def _vec(v, path: str, *, unit: bool = False) -> tuple[float, float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise _fail(path, f"expected [x, y, z], got {v!r}")
    x = np.array([_num(c, f"{path}[{i}]") for i, c in enumerate(v)])
    if unit:
        n = float(np.linalg.norm(x))
        if n == 0.0:
            raise _fail(path, "expected a non-zero direction (it is normalized), got [0, 0, 0]")
        x = x / n
    return tuple(float(c) for c in x)


def _choice(v, allowed, path: str, what: str) -> str:
    if v not in allowed:
        raise _fail(path, f"unknown {what} {v!r}; choose one of {', '.join(allowed)}")
    return v


@dataclass(frozen=True)
class Point:
    position: tuple
    normal: tuple
    wo: tuple
    plate: int = 0


@dataclass(frozen=True)
class Image:
    width: int
    height: int
    x: tuple = (-1.0, 1.0)
    y: tuple = (-1.0, 1.0)
    z: float = 0.0


@dataclass(frozen=True)
class Bsdf:
    type: str
    albedo: tuple           # per plate
    param: tuple            # per plate: exponent (phong, blinn_phong), roughness (ggx)

    @property
    def plates(self) -> int:
        return len(self.albedo)


@dataclass(frozen=True)
class Shape:
    """A light (with radiance) or an occluder: its type and geometry."""

    type: str
    center: tuple = (0.0, 0.0, 0.0)     # sphere, disk; quad: the corner
    normal: tuple = (0.0, 0.0, 1.0)     # disk
    radius: float = 0.0                 # sphere, disk
    edge1: tuple = (0.0, 0.0, 0.0)      # quad
    edge2: tuple = (0.0, 0.0, 0.0)      # quad
    radiance: float = 0.0               # lights


@dataclass(frozen=True)
class Medium:
    sigma_t: float
    transmittance: str = "exact"


@dataclass(frozen=True)
class Scene:
    bsdf: Bsdf
    lights: tuple
    point: Point | None = None
    image: Image | None = None
    occluders: tuple = ()
    medium: Medium | None = None

    def describe(self) -> str:
        """The effects present (and only those: absent effects are not named)."""
        out = [f"bsdf {self.bsdf.type}", "lights: " + ", ".join(s.type for s in self.lights)]
        if self.occluders:
            out.append("occluders: " + ", ".join(s.type for s in self.occluders))
        if self.medium:
            out.append(f"medium: sigma_t = {self.medium.sigma_t:g} "
                       f"({self.medium.transmittance})")
        return "; ".join(out)

    def structure(self) -> str:
        """:meth:`describe` without numbers: what the generated code depends on."""
        return self.describe() if self.medium is None else self.describe().replace(
            f"sigma_t = {self.medium.sigma_t:g} ", "")


def _plate_values(b: dict, key: str, path: str, default, lo, lo_open, hi) -> list[float]:
    v = b.get(key, default)
    if isinstance(v, (list, tuple)):
        if not v:
            raise _fail(f"{path}.{key}", "expected a number or a non-empty list (one per plate)")
        return [_num(x, f"{path}.{key}[{i}]", lo=lo, lo_open=lo_open, hi=hi)
                for i, x in enumerate(v)]
    return [_num(v, f"{path}.{key}", lo=lo, lo_open=lo_open, hi=hi)]


def _parse_bsdf(raw, path: str) -> Bsdf:
    b = _mapping(raw, path, "{type, albedo, exponent | roughness}")
    t = _choice(_need(b, "type", path, f"one of {', '.join(BSDF_PARAMS)}"), BSDF_PARAMS,
                f"{path}.type", "BSDF")
    _keys(b, ("type",) + BSDF_PARAMS[t], path)
    albedo = _plate_values(b, "albedo", path, 1.0, 0.0, False, 1.0)
    if t == "lambert":
        param = [0.0]
    elif t == "ggx":
        param = _plate_values(b, "roughness", path, 0.3, 1e-3, False, 1.0)
    else:
        param = _plate_values(b, "exponent", path, 20.0, 0.0, False, 1e7)
    plates = max(len(albedo), len(param))
    for key, vals in (("albedo", albedo), ("exponent/roughness", param)):
        if len(vals) not in (1, plates):
            raise _fail(path, f"{key}: {len(vals)} values for {plates} plates; give one "
                        "number or one per plate")
    albedo = albedo * plates if len(albedo) == 1 else albedo
    param = param * plates if len(param) == 1 else param
    return Bsdf(t, tuple(albedo), tuple(param))


def _parse_shape(raw, path: str, table: Mapping[str, tuple], light: bool) -> Shape:
    what = "light" if light else "occluder"
    s = _mapping(raw, path, f"{{type, ...}} ({what})")
    t = _choice(_need(s, "type", path, f"one of {', '.join(table)}"), table, f"{path}.type",
                f"{what} type")
    _keys(s, ("type",) + table[t], path)
    kw: dict[str, Any] = {"type": t}
    for k in table[t]:
        v = _need(s, k, path, f"a {t} {what} needs {', '.join(table[t])}")
        if k in ("center", "corner"):
            kw["center"] = _vec(v, f"{path}.{k}")
        elif k == "normal":
            kw["normal"] = _vec(v, f"{path}.{k}", unit=True)
        elif k in ("edge1", "edge2"):
            kw[k] = _vec(v, f"{path}.{k}")
        elif k == "radius":
            kw["radius"] = _num(v, f"{path}.{k}", lo=0.0, lo_open=True)
        elif k == "radiance":
            kw["radiance"] = _num(v, f"{path}.{k}", lo=0.0)
    if t == "quad":
        e1, e2 = np.array(kw["edge1"]), np.array(kw["edge2"])
        l1, l2 = np.linalg.norm(e1), np.linalg.norm(e2)
        if l1 == 0.0 or l2 == 0.0:
            raise _fail(path, "edge1 and edge2 must be non-zero")
        if abs(float(e1 @ e2)) > 1e-9 * l1 * l2:
            raise _fail(path, "edge1 and edge2 must be perpendicular (a rectangle)")
    return Shape(**kw)


def _parse_point(raw, path: str) -> Point:
    p = _mapping(raw, path, "{position, normal, wo, plate}")
    _keys(p, POINT_KEYS, path)
    pos = _vec(_need(p, "position", path, "the shading point [x, y, z]"), f"{path}.position")
    n = _vec(p.get("normal", [0.0, 0.0, 1.0]), f"{path}.normal", unit=True)
    wo = _vec(p.get("wo", list(n)), f"{path}.wo", unit=True)
    if float(np.dot(n, wo)) <= 1e-9:
        raise _fail(f"{path}.wo", "the outgoing (view) direction must be above the surface "
                    "(wo . normal > 0)")
    plate = p.get("plate", 0)
    if not isinstance(plate, numbers.Integral) or isinstance(plate, bool) or plate < 0:
        raise _fail(f"{path}.plate", f"expected a plate index >= 0, got {plate!r}")
    return Point(pos, n, wo, int(plate))


def _range(v, path: str) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise _fail(path, f"expected [low, high], got {v!r}")
    lo, hi = (_num(x, f"{path}[{i}]") for i, x in enumerate(v))
    if not lo < hi:
        raise _fail(path, f"expected low < high, got {v!r}")
    return (lo, hi)


def _parse_image(raw, path: str) -> Image:
    im = _mapping(raw, path, "{width, height, x, y, z}")
    _keys(im, IMAGE_KEYS, path)
    size = []
    for k in ("width", "height"):
        v = _need(im, k, path, "pixels (an integer 1 .. 4096)")
        if not isinstance(v, numbers.Integral) or isinstance(v, bool) or not 1 <= v <= 4096:
            raise _fail(f"{path}.{k}", f"expected an integer 1 .. 4096, got {v!r}")
        size.append(int(v))
    return Image(size[0], size[1], _range(im.get("x", [-1.0, 1.0]), f"{path}.x"),
                 _range(im.get("y", [-1.0, 1.0]), f"{path}.y"),
                 _num(im.get("z", 0.0), f"{path}.z"))


def _sphere_clear(center, radius, point: Point | None, image: Image | None) -> bool:
    """No shading point lies in the closed ball (radius enlarged by 1e-9 relative)."""
    c = np.array(center)
    r = radius * (1.0 + 1e-9)
    if point is not None and np.linalg.norm(c - np.array(point.position)) <= r:
        return False
    if image is not None:
        q = np.array([np.clip(c[0], *image.x), np.clip(c[1], *image.y), image.z])
        if np.linalg.norm(c - q) <= r:
            return False
    return True


def parse_scene(raw, where: str = "scene") -> Scene:
    """Validate a scene mapping; errors name the key path and the allowed values."""
    if isinstance(raw, Scene):
        return raw
    s = _mapping(raw, where, "{point | image, bsdf, lights, occluders, medium}")
    _keys(s, SCENE_KEYS, where)
    if "point" not in s and "image" not in s:
        raise _fail(where, "give a shading point (point: {position, normal, wo}) or an "
                    "image (image: {width, height})")
    point = _parse_point(s["point"], f"{where}.point") if "point" in s else None
    image = _parse_image(s["image"], f"{where}.image") if "image" in s else None
    bsdf = _parse_bsdf(_need(s, "bsdf", where, f"one of {', '.join(BSDF_PARAMS)}"),
                       f"{where}.bsdf")
    if point is not None and point.plate >= bsdf.plates:
        raise _fail(f"{where}.point.plate", f"the BSDF has {bsdf.plates} plate(s), "
                    f"got plate {point.plate}")
    lights_raw = _need(s, "lights", where, "a list of lights")
    if not isinstance(lights_raw, list) or not lights_raw:
        raise _fail(f"{where}.lights", "expected a non-empty list of lights "
                    f"({', '.join(LIGHT_KEYS)})")
    lights = tuple(_parse_shape(x, f"{where}.lights[{i}]", LIGHT_KEYS, True)
                   for i, x in enumerate(lights_raw))
    if sum(l.type == "environment" for l in lights) > 1:
        raise _fail(f"{where}.lights", "at most one environment light")
    occ_raw = s.get("occluders", [])
    if not isinstance(occ_raw, list):
        raise _fail(f"{where}.occluders", "expected a list of occluders "
                    f"({', '.join(OCCLUDER_KEYS)})")
    occluders = tuple(_parse_shape(x, f"{where}.occluders[{i}]", OCCLUDER_KEYS, False)
                      for i, x in enumerate(occ_raw))
    medium = None
    if s.get("medium") is not None:
        m = _mapping(s["medium"], f"{where}.medium", "{sigma_t, transmittance}")
        _keys(m, MEDIUM_KEYS, f"{where}.medium")
        sigma = _num(_need(m, "sigma_t", f"{where}.medium", "the extinction coefficient "
                           ">= 0"), f"{where}.medium.sigma_t", lo=0.0)
        tr = _choice(m.get("transmittance", "exact"), TRANSMITTANCE,
                     f"{where}.medium.transmittance", "transmittance estimator")
        if any(l.type == "environment" for l in lights):
            raise _fail(f"{where}.medium", "an environment light is at infinity, where the "
                        "medium's transmittance is 0; drop one of them")
        medium = Medium(sigma, tr)
    for kind, shapes in (("lights", lights), ("occluders", occluders)):
        for i, sh in enumerate(shapes):
            if sh.type == "sphere" and not _sphere_clear(sh.center, sh.radius, point, image):
                raise _fail(f"{where}.{kind}[{i}]", "a shading point lies inside this sphere")
    return Scene(bsdf, lights, point, image, occluders, medium)


# ---- layout, parameters and code -----------------------------------------------------
@dataclass(frozen=True)
class Layout:
    lights: tuple          # offset of each light's block
    occluders: tuple
    size: int
    bsdf_u: int | None     # first of the BSDF sample's two uniforms
    light_u: tuple         # first uniform of each light's sample
    track_u: dict          # "light<k>" / "bsdf" -> the segment's track-length uniform
    dim: int


def layout(scene: Scene, strategy: str) -> Layout:
    off = PLATE_OFF + 2 * scene.bsdf.plates
    lights = []
    for l in scene.lights:
        lights.append(off)
        off += LIGHT_SIZE[l.type]
    occ = []
    for o in scene.occluders:
        occ.append(off)
        off += OCCLUDER_SIZE[o.type]
    u = 0
    bsdf_u = None
    light_u: list[int] = []
    if strategy != "light":
        bsdf_u, u = 0, 2
    if strategy != "bsdf":
        for _ in scene.lights:
            light_u.append(u)
            u += 2
    track: dict[str, int] = {}
    if scene.medium is not None and scene.medium.transmittance == "track_length":
        for k in range(len(light_u)):
            track[f"light{k}"] = u
            u += 1
        if bsdf_u is not None:
            track["bsdf"] = u
            u += 1
    return Layout(tuple(lights), tuple(occ), off, bsdf_u, tuple(light_u), track, u)


def _basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Duff et al.'s frame, as scene_common.h's mcq_v3_basis."""
    s = 1.0 if n[2] >= 0.0 else -1.0
    a = -1.0 / (s + n[2])
    c = n[0] * n[1] * a
    return (np.array([1.0 + s * n[0] * n[0] * a, s * c, -s * n[0]]),
            np.array([c, s + n[1] * n[1] * a, -n[1]]))


def _scale(scene: Scene) -> float:
    pts = [np.abs(s.center).max() + s.radius + np.linalg.norm(s.edge1) + np.linalg.norm(s.edge2)
           for s in scene.lights + scene.occluders]
    if scene.point is not None:
        pts.append(np.abs(scene.point.position).max())
    if scene.image is not None:
        pts.append(max(map(abs, scene.image.x + scene.image.y + (scene.image.z,))))
    return max([1.0] + [float(p) for p in pts])


def params(scene: Scene, lay: Layout, view: str = "point") -> np.ndarray:
    """The parameter buffer for the shading point (``view`` "point") or the image plane
    (``view`` "image": normal +z, seen from above, wo = +z)."""
    prm = np.zeros(lay.size)
    if view == "point":
        pt = scene.point
        p, n, wo, plate = np.array(pt.position), np.array(pt.normal), np.array(pt.wo), pt.plate
    else:
        im = scene.image
        p, n, wo, plate = np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]), 0
        prm[IMAGE_OFF:IMAGE_OFF + 5] = [im.x[0], (im.x[1] - im.x[0]) / im.width, im.y[1],
                                        (im.y[1] - im.y[0]) / im.height, im.z]
    t, b = _basis(n)
    if scene.bsdf.type == "phong":
        r = 2.0 * float(n @ wo) * n - wo
        r /= np.linalg.norm(r)
        lt, lb = _basis(r)
        lobe = (lt, lb, r)
    else:
        lobe = (t, b, n)
    prm[0:3] = p
    prm[FRAME_OFF:FRAME_OFF + 21] = np.concatenate([n, t, b, wo, *lobe])
    prm[TMIN_OFF] = 1e-9 * _scale(scene)
    prm[SIGMA_OFF] = scene.medium.sigma_t if scene.medium else 0.0
    prm[POINT_BSDF_OFF:POINT_BSDF_OFF + 2] = [scene.bsdf.albedo[plate], scene.bsdf.param[plate]]
    for i in range(scene.bsdf.plates):
        prm[PLATE_OFF + 2 * i:PLATE_OFF + 2 * i + 2] = [scene.bsdf.albedo[i], scene.bsdf.param[i]]
    for off, s in zip(lay.lights, scene.lights):
        prm[off:off + LIGHT_SIZE[s.type]] = _shape_block(s)
    for off, s in zip(lay.occluders, scene.occluders):
        prm[off:off + OCCLUDER_SIZE[s.type]] = _shape_block(s)[:OCCLUDER_SIZE[s.type]]
    return prm


def _shape_block(s: Shape) -> list[float]:
    """The parameter block of a light or occluder (an occluder's is the light's prefix)."""
    c = np.array(s.center)
    if s.type == "sphere":
        return [*c, s.radius, s.radiance]
    if s.type == "disk":
        n = np.array(s.normal)
        t, b = _basis(n)
        return [*c, *n, s.radius, *t, *b, s.radiance, math.pi * s.radius ** 2]
    if s.type == "quad":
        e1, e2 = np.array(s.edge1), np.array(s.edge2)
        cr = np.cross(e1, e2)
        area = float(np.linalg.norm(cr))
        return [*c, *e1, *e2, *(cr / area), 1.0 / float(e1 @ e1), 1.0 / float(e2 @ e2),
                s.radiance, area]
    return [s.radiance]                                 # environment


_GEOMETRY_HEADER = {"sphere": "scene_sphere.h", "disk": "scene_disk.h", "quad": "scene_quad.h"}


def _bound(s: Shape) -> tuple[np.ndarray, float]:
    """A ball holding the shape."""
    if s.type == "quad":
        e1, e2 = np.array(s.edge1), np.array(s.edge2)
        return np.array(s.center) + 0.5 * (e1 + e2), 0.5 * float(np.linalg.norm(e1 + e2))
    return np.array(s.center), s.radius


def _regions(scene: Scene) -> list[tuple[np.ndarray, np.ndarray]]:
    """The shading points as boxes (lo, hi): the point, the image plane's rectangle."""
    out = []
    if scene.point is not None:
        p = np.array(scene.point.position)
        out.append((p, p))
    if scene.image is not None:
        im = scene.image
        out.append((np.array([im.x[0], im.y[0], im.z]), np.array([im.x[1], im.y[1], im.z])))
    return out


def may_block(scene: Scene, target: Shape, blocker: Shape) -> bool:
    """Whether ``blocker`` can lie on a segment from a shading point to ``target`` (a
    light). Conservative: False only when the blocker's bounding ball misses the convex
    hull of the shading region and the target's bounding ball. The distance of a point c
    to that hull is min over lam in [0, 1] of its distance to (1 - lam) R + lam B, a box
    plus a ball, and a convex function of lam: a grid finds the bracket of the minimum,
    golden section refines it."""
    if target.type == "environment":
        return True
    ct, rt = _bound(target)
    cb, rb = _bound(blocker)
    margin = 1e-6 * _scale(scene)
    for lo, hi in _regions(scene):
        def dist(lam):
            lam = np.asarray(lam, dtype=float)[..., None]
            q = cb - lam * ct
            gap = np.maximum(np.maximum((1 - lam) * lo - q, q - (1 - lam) * hi), 0.0)
            return np.maximum(0.0, np.linalg.norm(gap, axis=-1) - lam[..., 0] * rt)

        # The same arithmetic on one lam in plain floats (NumPy per scalar is ~20x
        # slower; the sum of squares and sqrt round exactly as np.linalg.norm's do).
        cbl, ctl, lol, hil = (tuple(map(float, v)) for v in (cb, ct, lo, hi))

        def dist1(lam: float) -> float:
            sq = 0.0
            for c, t, a0, b0 in zip(cbl, ctl, lol, hil):
                q = c - lam * t
                gap = max(max((1 - lam) * a0 - q, q - (1 - lam) * b0), 0.0)
                sq += gap * gap
            return max(0.0, math.sqrt(sq) - lam * rt)

        grid = np.linspace(0.0, 1.0, 257)
        vals = dist(grid)
        i = int(np.argmin(vals))
        a, b = float(grid[max(i - 1, 0)]), float(grid[min(i + 1, len(grid) - 1)])
        g = (math.sqrt(5.0) - 1.0) / 2.0
        best = float(vals[i])
        for _ in range(40):
            x1, x2 = b - g * (b - a), a + g * (b - a)
            f1, f2 = dist1(x1), dist1(x2)
            best = min(best, f1, f2)
            if f1 <= f2:
                b = x2
            else:
                a = x1
        if best <= rb + margin:
            return True
    return False


@functools.lru_cache(maxsize=256)
def _blocking(scene: Scene) -> tuple:
    """may_block for every (light k, light or occluder j): ((light j may block light k,
    ...) per k, (occluder j may block light k, ...) per k)."""
    lights = tuple(tuple(j != k and o.type != "environment" and may_block(scene, l, o)
                         for j, o in enumerate(scene.lights))
                   for k, l in enumerate(scene.lights))
    occ = tuple(tuple(may_block(scene, l, o) for o in scene.occluders) for l in scene.lights)
    return lights, occ


def _blocker(s: Shape, off: int) -> str:
    """The distance along w to a light's or occluder's geometry (MCQ_NO_HIT if missed)."""
    if s.type == "sphere":
        return f"mcq_sphere_hit(p, w, prm + {off}, tmin)"
    return f"mcq_{s.type}_hit(p, w, prm + {off}, tmin, &cos_n)"


@functools.lru_cache(maxsize=256)
def generate(scene: Scene, strategy: str, moment: int = 1) -> tuple[str, Layout]:
    """The OpenCL text of ``scene`` under ``strategy``: only the effects the scene has.

    Defines ``mcq_scene_radiance(x, p, bp, prm)`` (one sample of the estimator at shading
    point p with plate parameters bp; render.cl calls it per pixel) and
    ``mcq_integrand(x, prm)`` (at the scene's point; its ``moment``-th power). Every
    number of the scene is read from ``prm`` (:func:`params`): the text depends on its
    structure only (which lights, occluders and medium, and which may block which)."""
    _choice(strategy, STRATEGIES, "strategy", "strategy")
    lay = layout(scene, strategy)
    bsdf = scene.bsdf.type
    mis = strategy.startswith("mis_")
    heuristic = "mcq_power_heuristic" if strategy == "mis_power" else "mcq_balance_heuristic"
    medium = scene.medium
    types = sorted({l.type for l in scene.lights})
    heads = ["scene_common.h", f"scene_bsdf_{bsdf}.h"]
    heads += [f"scene_light_{t}.h" for t in types]
    light_blocks, occluder_blocks = _blocking(scene)
    extra = {_GEOMETRY_HEADER[o.type] for o in scene.occluders}
    if strategy != "bsdf":
        extra |= {_GEOMETRY_HEADER[o.type] for row in light_blocks
                  for o, may in zip(scene.lights, row) if may}
    heads += sorted(extra)
    if medium is not None:
        heads.append("scene_medium.h")
    src = CSource().comment(f"mcqcl scene: {scene.structure()}; strategy {strategy}; "
                            f"{lay.dim} uniforms")
    for h in heads:
        src.include(h)
    src.define("MCQ_SCENE_IMAGE_OFF", IMAGE_OFF).define("MCQ_SCENE_PLATE_OFF", PLATE_OFF)
    src.define("MCQ_SCENE_PLATES", scene.bsdf.plates).line("")

    def attenuate(tvar: str, key: str) -> None:
        if medium is None:
            return
        if medium.transmittance == "track_length":
            src.line(f"c *= mcq_medium_transmittance_track({tvar}, sigma_t, "
                     f"x[{lay.track_u[key]}]);")
        else:
            src.line(f"c *= mcq_medium_transmittance({tvar}, sigma_t);")

    def nearest(t_k: str, le_k: str, pdf_k: str) -> None:
        src.line(f"const mcq_mask nearer = (mcq_mask)({t_k} < t_hit);",
                 f"t_hit = mcq_select_real(t_hit, {t_k}, nearer);",
                 f"le = mcq_select_real(le, {le_k}, nearer);",
                 f"pdf_hit = mcq_select_real(pdf_hit, {pdf_k}, nearer);")

    with src.block("MCQ_INLINE mcq_real mcq_scene_radiance(const mcq_real *x, const mcq_vec3 p,\n"
                   "                                       __global const double *bp,\n"
                   "                                       __global const double *prm)"):
        src.line(f"const mcq_scene_frame fr = mcq_scene_frame_load(prm + {FRAME_OFF});",
                 f"const double tmin = prm[{TMIN_OFF}];")
        if medium is not None:
            src.line(f"const double sigma_t = prm[{SIGMA_OFF}];")
        src.line("mcq_real total = (mcq_real)0.0;")
        if strategy != "bsdf":
            for k, (l, off) in enumerate(zip(scene.lights, lay.lights)):
                u = lay.light_u[k]
                src.comment(f"light {k} ({l.type}): one light sample from x[{u}], x[{u + 1}]")
                with src.block():
                    src.line("mcq_real pdf_l, t_l, pdf_b;")
                    if l.type == "environment":
                        src.line(f"const mcq_vec3 w = mcq_light_environment_sample(x[{u}], "
                                 f"x[{u + 1}], &pdf_l, &t_l);")
                        le = f"prm[{off}]"
                    else:
                        src.line(f"const mcq_vec3 w = mcq_light_{l.type}_sample(x[{u}], "
                                 f"x[{u + 1}], p, prm + {off}, &pdf_l, &t_l);")
                        le = f"prm[{off + LIGHT_SIZE[l.type] - (1 if l.type == 'sphere' else 2)}]"
                    src.line(f"const mcq_real fcos = mcq_bsdf_{bsdf}_eval(w, &fr, bp, &pdf_b);",
                             f"mcq_real c = mcq_safe_div(fcos * {le}, pdf_l);")
                    block = CSource()
                    uses_cos_n = False
                    for j, (o, ooff) in enumerate(zip(scene.lights, lay.lights)):
                        if light_blocks[k][j]:
                            block.comment(f"light {j} ({o.type}) in the way")
                            block.line(f"open &= (mcq_mask)({_blocker(o, ooff)} >= t_l);")
                            uses_cos_n |= o.type != "sphere"
                    for j, (o, ooff) in enumerate(zip(scene.occluders, lay.occluders)):
                        if not occluder_blocks[k][j]:
                            continue
                        block.comment(f"occluder {j} ({o.type}) in the way")
                        block.line(f"open &= (mcq_mask)({_blocker(o, ooff)} >= t_l);")
                        uses_cos_n |= o.type != "sphere"
                    if block.text():
                        if uses_cos_n:
                            src.line("mcq_real cos_n;")
                        src.line("mcq_mask open = (mcq_mask)(pdf_l > 0.0);")
                        src.extend(block)
                        src.line("c = mcq_select_real((mcq_real)0.0, c, open);")
                    attenuate("t_l", f"light{k}")
                    if mis:
                        src.line(f"c *= {heuristic}(1, pdf_l, 1, pdf_b);")
                    src.line("total += c;")
        if strategy != "light":
            u = lay.bsdf_u
            src.comment(f"one BSDF sample from x[{u}], x[{u + 1}]: the nearest object along it")
            with src.block():
                src.line("mcq_real wgt, pdf_b;")
                if any(o.type != "sphere" for o in scene.occluders):
                    src.line("mcq_real cos_n;")
                src.line(f"const mcq_vec3 w = mcq_bsdf_{bsdf}_sample(x[{u}], x[{u + 1}], "
                         "&fr, bp, &wgt, &pdf_b);",
                         "mcq_real t_hit = (mcq_real)MCQ_NO_HIT, le = (mcq_real)0.0, "
                         "pdf_hit = (mcq_real)0.0;")
                for k, (l, off) in enumerate(zip(scene.lights, lay.lights)):
                    if l.type == "environment":
                        continue
                    src.comment(f"light {k} ({l.type})")
                    with src.block():
                        src.line("mcq_real le_k, pdf_k;",
                                 f"const mcq_real t_k = mcq_light_{l.type}_hit(p, w, "
                                 f"prm + {off}, tmin, &le_k, &pdf_k);")
                        nearest("t_k", "le_k", "pdf_k")
                for j, (o, ooff) in enumerate(zip(scene.occluders, lay.occluders)):
                    src.comment(f"occluder {j} ({o.type})")
                    with src.block():
                        src.line(f"const mcq_real t_k = {_blocker(o, ooff)};")
                        nearest("t_k", "(mcq_real)0.0", "(mcq_real)0.0")
                for k, (l, off) in enumerate(zip(scene.lights, lay.lights)):
                    if l.type == "environment":
                        src.comment(f"light {k} (environment): where nothing else is hit")
                        with src.block():
                            src.line("const mcq_mask sky = (mcq_mask)(t_hit == MCQ_NO_HIT);",
                                     f"le = mcq_select_real(le, (mcq_real)prm[{off}], sky);",
                                     "pdf_hit = mcq_select_real(pdf_hit, "
                                     "(mcq_real)MCQ_INV_4PI, sky);")
                src.line("mcq_real c = wgt * le;")
                attenuate("t_hit", "bsdf")
                if mis:
                    src.line(f"c *= {heuristic}(1, pdf_b, 1, pdf_hit);")
                src.line("total += c;")
        src.line("return total;")
    src.line("")
    src.function("MCQ_INLINE mcq_real mcq_integrand(const mcq_real *x, __global const double *prm)",
                 "const mcq_real f = mcq_scene_radiance(x, mcq_v3_load(prm), "
                 f"prm + {POINT_BSDF_OFF}, prm);",
                 "return " + " * ".join(["f"] * moment) + ";")
    return src.text(), lay


# ---- analytic references ---------------------------------------------------------------
def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def sphere_light_lambert(p, n, center, radius, radiance, albedo=1.0) -> float:
    """L_o of a Lambertian point under a sphere light fully above its horizon:
    E = pi L (r/d)^2 cos(theta), L_o = albedo E / pi."""
    v = np.asarray(center, float) - np.asarray(p, float)
    d = float(np.linalg.norm(v))
    return albedo * radiance * (radius / d) ** 2 * float(_unit(n) @ v) / d


def disk_light_lambert_on_axis(h, radius, radiance, albedo=1.0, sigma_t=0.0) -> float:
    """L_o of a Lambertian point under a facing disk light on its normal at height h:
    albedo L r^2 / (h^2 + r^2); in an absorbing medium albedo / pi times
    int_0^r 2 pi L h^2 rho exp(-sigma_t sqrt(h^2 + rho^2)) / (h^2 + rho^2)^2 drho."""
    if sigma_t == 0.0:
        return albedo * radiance * radius ** 2 / (h * h + radius ** 2)
    from scipy import integrate

    val, _ = integrate.quad(
        lambda r: 2.0 * h * h * r * math.exp(-sigma_t * math.hypot(h, r)) / (h * h + r * r) ** 2,
        0.0, radius, epsabs=0.0, epsrel=1e-13, limit=200)
    return albedo * radiance * val


def polygon_irradiance(p, n, vertices, radiance) -> float:
    """Lambert's formula: the irradiance at p (normal n) from a polygon of constant
    radiance wholly above the horizon, E = L/2 |sum_i Theta_i (n . g_i)|, Theta_i the
    angle the edge (v_i, v_i+1) subtends and g_i the unit normal of the plane through p
    and that edge."""
    r = [_unit(np.asarray(v, float) - np.asarray(p, float)) for v in vertices]
    n = _unit(n)
    total = 0.0
    for a, b in zip(r, r[1:] + r[:1]):
        c = np.cross(a, b)
        s = float(np.linalg.norm(c))
        total += math.atan2(s, float(a @ b)) * float(c @ n) / s
    return 0.5 * radiance * abs(total)


def _quad_vertices(s: Shape) -> list[np.ndarray]:
    o, e1, e2 = np.array(s.center), np.array(s.edge1), np.array(s.edge2)
    return [o, o + e1, o + e1 + e2, o + e2]


def _disk_on_axis(pt: Point, s: Shape) -> float | None:
    """The disk's height on the point's normal if it is on the axis and faces the point."""
    n, p = np.array(pt.normal), np.array(pt.position)
    v = np.array(s.center) - p
    h = float(v @ n)
    if h <= 0 or np.linalg.norm(v - h * n) > 1e-12 * max(1.0, h):
        return None
    if float(np.array(s.normal) @ n) > -1.0 + 1e-12:
        return None
    return h


def _half_occluder(pt: Point, disk: Shape, h: float, occ: Shape) -> bool:
    """A rectangle parallel to the shading plane between it and the on-axis disk, with an
    edge through the axis and reaching past the light's cone: it hides exactly half of
    the disk (by the mirror symmetry about the plane through the axis and that edge)."""
    if occ.type != "quad":
        return False
    n, p = np.array(pt.normal), np.array(pt.position)
    e1, e2, o = np.array(occ.edge1), np.array(occ.edge2), np.array(occ.center)
    if abs(float(e1 @ n)) > 1e-12 * np.linalg.norm(e1) or abs(float(e2 @ n)) > 1e-12 * np.linalg.norm(e2):
        return False
    z = float((o - p) @ n)
    if not 0.0 < z < h:
        return False
    rf = disk.radius * z / h * (1.0 + 1e-9)      # the cone's footprint radius at height z
    a = p + z * n - o
    l1, l2 = float(np.linalg.norm(e1)), float(np.linalg.norm(e2))
    s1, s2 = float(a @ e1) / l1, float(a @ e2) / l2      # axis point, in lengths
    tol = 1e-12 * max(1.0, l1, l2)
    for edge_pos, along, along_len, across_len in ((s1, s2, l2, l1), (s2, s1, l1, l2)):
        if (abs(edge_pos) <= tol or abs(edge_pos - across_len) <= tol) and (
                along >= rf and along_len - along >= rf and across_len >= rf):
            return True
    return False


def analytic_reference(scene: Scene) -> tuple[float, str] | None:
    """(L_o, how) where a closed form (or 1-D quadrature) is known, else None."""
    pt = scene.point
    if pt is None or len(scene.lights) != 1:
        return None
    light = scene.lights[0]
    albedo = scene.bsdf.albedo[pt.plate]
    n, p = np.array(pt.normal), np.array(pt.position)
    sigma = scene.medium.sigma_t if scene.medium else 0.0
    lambert = scene.bsdf.type == "lambert"
    if light.type == "environment" and not scene.occluders:
        if lambert:
            return albedo * light.radiance, "constant environment, Lambertian: albedo L"
        if scene.bsdf.type == "phong" and float(n @ np.array(pt.wo)) >= 1.0 - 1e-15:
            return albedo * light.radiance, "constant environment, normalized Phong seen " \
                                            "along the normal: albedo L"
        return None
    if not lambert:
        return None
    if light.type == "disk":
        h = _disk_on_axis(pt, light)
        if h is None:
            return None
        if not scene.occluders:
            how = "disk light on axis: albedo L r^2 / (h^2 + r^2)" if sigma == 0.0 else \
                "disk light on axis in an absorbing medium: 1-D quadrature"
            return disk_light_lambert_on_axis(h, light.radius, light.radiance, albedo,
                                              sigma), how
        if sigma == 0.0 and len(scene.occluders) == 1 and _half_occluder(
                pt, light, h, scene.occluders[0]):
            return 0.5 * disk_light_lambert_on_axis(h, light.radius, light.radiance, albedo), \
                "disk light on axis, half occluded: half of albedo L r^2 / (h^2 + r^2)"
        return None
    if scene.occluders or sigma != 0.0:
        return None
    if light.type == "sphere":
        if float((np.array(light.center) - p) @ n) > light.radius:
            return sphere_light_lambert(p, n, light.center, light.radius, light.radiance,
                                        albedo), "sphere light above the horizon: " \
                                                 "albedo L (r/d)^2 cos(theta)"
        return None
    if light.type == "quad":
        verts = _quad_vertices(light)
        if min(float((v - p) @ n) for v in verts) <= 0.0:
            return None
        ln = np.cross(light.edge1, light.edge2)
        if float((p - np.array(light.center)) @ ln) <= 0.0:
            return 0.0, "quad light facing away"
        return albedo / math.pi * polygon_irradiance(p, n, verts, light.radiance), \
            "rectangle light, Lambert's polygon formula"
    return None


# ---- integrands ----------------------------------------------------------------------
@dataclass(frozen=True)
class SceneIntegrand(Integrand):
    """A scene's estimator as an integrand, with its reference's standard error (0 for
    an analytic reference) and how the reference was obtained."""

    exact_se: float = 0.0
    reference_note: str = ""
    scene: Scene | None = field(default=None, compare=False)
    strategy: str = ""


_REF_CACHE: dict[str, tuple[float, float]] = {}


def _cache_file() -> Path:
    root = os.environ.get("MCQCL_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "mcqcl")
    return Path(root) / "scene_references.json"


def _reference_settings(ref, where: str) -> dict:
    out = dict(DEFAULT_REFERENCE)
    if ref is None:
        return out
    r = _mapping(ref, where, "{n, trials, seed}")
    _keys(r, REFERENCE_KEYS, where)
    for k, v in r.items():
        if not isinstance(v, numbers.Integral) or isinstance(v, bool) or v < (0 if k == "seed" else 2):
            raise _fail(f"{where}.{k}", f"expected an integer >= {0 if k == 'seed' else 2}, got {v!r}")
        out[k] = int(v)
    return out


def reference_key(scene: Scene, n: int = DEFAULT_REFERENCE["n"],
                  trials: int = DEFAULT_REFERENCE["trials"],
                  seed: int = DEFAULT_REFERENCE["seed"]) -> str:
    """The content key of an estimated reference: the kernels' version, the generated
    code, the parameters and the settings."""
    from .. import codegen

    code, lay = generate(scene, REFERENCE_STRATEGY)
    prm = params(scene, lay, "point")
    return hashlib.sha256(json.dumps([codegen.kernels_version(), code, prm.tolist(), n,
                                      trials, seed]).encode()).hexdigest()


@dataclass(frozen=True)
class ReferenceJob:
    """Planned work: the estimated reference of one scene (``where``: its study entry),
    run by an executor on its device before the cells that need it."""

    key: str
    scene: Scene
    n: int
    trials: int
    seed: int
    where: str = "integrand"


def reference_job(spec, where: str = "integrand") -> ReferenceJob | None:
    """The reference a scene entry needs estimated (None: it has an analytic one)."""
    entry = check_entry(spec, where)
    scene = parse_scene(entry["scene"], f"{where}.scene")
    if scene.point is None or analytic_reference(scene) is not None:
        return None
    cfg = _reference_settings(entry.get("reference"), f"{where}.reference")
    return ReferenceJob(reference_key(scene, **cfg), scene, where=where, **cfg)


def run_reference(job: ReferenceJob, device=None) -> tuple[float, float]:
    """Run (or find cached) one planned reference on ``device``: (mean, standard error)."""
    return estimated_reference(job.scene, n=job.n, trials=job.trials, seed=job.seed,
                               device=device)


def remember_references(values: Mapping[str, tuple[float, float]]) -> None:
    """Make references computed elsewhere (a Dask worker) known in this process, keyed
    by :func:`reference_key`: resolving their scenes then runs nothing."""
    for key, (mean, se) in values.items():
        _REF_CACHE[key] = (float(mean), float(se))


def known_reference(key: str) -> bool:
    """Whether the reference of this key is known in this process (memory or disk)."""
    if key in _REF_CACHE:
        return True
    try:
        return key in json.loads(_cache_file().read_text())
    except (OSError, ValueError):
        return False


def estimated_reference(scene: Scene, *, n: int = DEFAULT_REFERENCE["n"],
                        trials: int = DEFAULT_REFERENCE["trials"],
                        seed: int = DEFAULT_REFERENCE["seed"], device=None) -> tuple[float, float]:
    """(mean, standard error) of the balance-heuristic estimator at the scene's point from
    ``trials`` Owen-scrambled Sobol runs of n points; cached in memory and on disk
    ($MCQCL_CACHE_DIR or ~/.cache/mcqcl/scene_references.json), keyed by
    :func:`reference_key`."""
    from .. import engine
    from ..device import get_device

    code, lay = generate(scene, REFERENCE_STRATEGY)
    prm = params(scene, lay, "point")
    key = reference_key(scene, n, trials, seed)
    if key in _REF_CACHE:
        return _REF_CACHE[key]
    path = _cache_file()
    try:
        disk = json.loads(path.read_text())
    except (OSError, ValueError):
        disk = {}
    if key in disk:
        _REF_CACHE[key] = tuple(disk[key])
        return _REF_CACHE[key]
    f = Integrand("scene-reference", "scene", None, prm, float("nan"), code=code, dim=lay.dim)
    res = engine.run_pass(get_device(device), "sobol", "owen", f, lay.dim, n, trials, seed,
                          report_powers=False)
    est = np.asarray(res.sums[n], dtype=float).reshape(trials, -1)[:, 0] / n
    val = (float(est.mean()), float(est.std(ddof=1) / math.sqrt(trials)))
    _REF_CACHE[key] = val
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            disk = json.loads(path.read_text())
        except (OSError, ValueError):
            disk = {}
        disk[key] = list(val)
        tmp = path.with_name(f".{path.name}.{os.getpid()}")
        tmp.write_text(json.dumps(disk))
        os.replace(tmp, path)
    except OSError:
        pass
    return val


def scene_integrand(spec, strategy: str, *, name: str | None = None, reference: bool = True,
                    reference_settings: Mapping | None = None, moment: int = 1,
                    device=None, where: str = "scene") -> SceneIntegrand:
    """The integrand of ``spec`` (a scene mapping or :class:`Scene`) under ``strategy``
    at the scene's point: its dimension is the uniforms one sample uses; ``exact`` is the
    analytic reference where one is known (exact_kind "exact", exact_se 0), else, with
    ``reference``, an estimated one (exact_kind "estimated", exact_se its standard error),
    else NaN. ``moment`` 2 integrates the estimator's square (second moments)."""
    scene = parse_scene(spec, where)
    _choice(strategy, STRATEGIES, "strategy" if where == "scene" else f"{where}.strategy",
            "strategy")
    if scene.point is None:
        raise _fail(f"{where}.point", "missing; an integrand is the estimator at one shading "
                    "point (an image is for mcqcl.catalog.scene.render)")
    if moment not in (1, 2):
        raise McqclError(f"moment: expected 1 or 2, got {moment!r}")
    code, lay = generate(scene, strategy, moment)
    prm = params(scene, lay, "point")
    exact, kind, se, note = float("nan"), "estimated", float("nan"), "no reference"
    ana = analytic_reference(scene) if moment == 1 else None
    if ana is not None:
        exact, kind, se, note = ana[0], "exact", 0.0, ana[1]
    elif reference and moment == 1:
        cfg = _reference_settings(reference_settings, f"{where}.reference")
        exact, se = estimated_reference(scene, device=device, **cfg)
        kind = "estimated"
        note = (f"estimated: {REFERENCE_STRATEGY}, sobol/owen, {cfg['trials']} x "
                f"{cfg['n']} samples, standard error {se:.3g}")
    # Every strategy weights its samples (f cos / p): the weight diagnostics are on for
    # the estimate (not for second moments).
    diag = moment == 1
    return SceneIntegrand(name or f"scene_{strategy}", f"scene:{strategy}", None, prm, exact,
                          code=(weights.DEFINE + code) if diag else code, dim=lay.dim,
                          exact_kind=kind, exact_se=se, reference_note=note, scene=scene,
                          strategy=strategy, smoothness=smoothness(scene, strategy),
                          weight_diag=diag)


def smoothness(scene: Scene, strategy: str) -> str:
    """The theory class of a scene's estimator as a function of its uniforms
    (:data:`mcqcl.catalog.registry.SMOOTHNESS`): a direction sampled from the BSDF (``bsdf``, and
    the BSDF half of MIS) hits or misses a light with an outline, a jump at the outline;
    an occluder's shadow edge and a track-length transmittance (an indicator) are jumps
    for any strategy. Light sampling of unoccluded lights is as smooth as its map
    (:data:`LIGHT_SAMPLING_SMOOTHNESS`). An environment light has no outline."""
    outlined = any(light.type != "environment" for light in scene.lights)
    if scene.occluders or (scene.medium and scene.medium.transmittance == "track_length"):
        return "discontinuous"
    if strategy != "light" and outlined:
        return "discontinuous"
    out = "smooth"
    for light in scene.lights:
        out = rougher(out, LIGHT_SAMPLING_SMOOTHNESS[light.type])
    return out


# ---- study entries (integrands.resolve_integrand, config) --------------------------------
def check_entry(spec, where: str = "integrand") -> dict:
    """Validate a study or API entry {name, scene, strategy, reference, trials, n}."""
    entry = _mapping(spec, where, "{name, scene, strategy}")
    if "dims" in entry:
        raise _fail(f"{where}.dims", "a scene integrand has a fixed dimension (the uniforms "
                    "one sample of its strategy uses); drop dims")
    _keys(entry, ENTRY_KEYS, where)
    _choice(_need(entry, "strategy", where, f"one of {', '.join(STRATEGIES)}"), STRATEGIES,
            f"{where}.strategy", "strategy")
    if "name" in entry and not isinstance(entry["name"], str):
        raise _fail(f"{where}.name", f"expected a string, got {entry['name']!r}")
    _reference_settings(entry.get("reference"), f"{where}.reference")
    return entry


def entry_dim(spec, where: str = "integrand") -> int:
    """The fixed dimension of a scene entry, validating it (no device, no reference)."""
    entry = check_entry(spec, where)
    scene = parse_scene(entry["scene"], f"{where}.scene")
    if scene.point is None:
        raise _fail(f"{where}.scene.point", "missing; a study integrates one shading point "
                    "(an image is for mcqcl.catalog.scene.render)")
    return layout(scene, entry["strategy"]).dim


def entry_integrand(spec, d: int | None = None, where: str = "integrand", *,
                    reference: bool = True, device=None) -> SceneIntegrand:
    """The integrand of a scene entry; ``d`` (when given) must be its fixed dimension.
    An estimated reference runs on ``device`` unless ``reference`` is False."""
    entry = check_entry(spec, where)
    f = scene_integrand(entry["scene"], entry["strategy"], name=entry.get("name"),
                        reference=reference, reference_settings=entry.get("reference"),
                        device=device, where=f"{where}.scene")
    if d is not None and d != f.dim:
        raise McqclError(f"{where}: the {entry['strategy']} estimator of this scene takes "
                         f"{f.dim} uniforms per sample, so d must be {f.dim}, got {d}")
    return f


# ---- images ------------------------------------------------------------------------------
RENDER_SAMPLERS = ("random", "sobol", "halton", "lattice")


def render_source(sampler: str, randomize: str, scene: Scene, strategy: str) -> str:
    """The full program text of the render kernel for a scene (as ``mcqcl source``)."""
    from .. import codegen

    code, lay = generate(scene, strategy)
    v = codegen.Variant("points", sampler, randomize, lay.dim, 1)
    src = CSource().comment(f"mcqcl render: {sampler}/{randomize}, {lay.dim} uniforms")
    for k, val in v.defines().items():
        src.define(k, val)
    seen: set[str] = set()
    src.snippet(codegen.sampler_text(sampler, randomize, seen))
    src.comment("---- generated: scene ----").snippet(codegen.expand_text(code, seen))
    return src.snippet(codegen.expand("render.cl", seen)).text()


def render(scene, strategy: str, spp: int, *, sampler: str = "random", randomize: str = "none",
           seed: int = 0, trial: int = 0, device=None) -> np.ndarray:
    """The image (height, width) of a scene's reflected radiance: each pixel the mean of
    ``spp`` samples of ``strategy`` at its shading point (pixel k an independent
    randomization of ``sampler``, trial ``trial * width * height + k``)."""
    import pyopencl as cl

    from .. import codegen, engine
    from ..device import get_device, require_fp64
    from .registry import SAMPLERS

    sc = parse_scene(scene)
    _choice(strategy, STRATEGIES, "strategy", "strategy")
    if sc.image is None:
        raise _fail("scene.image", "missing; render needs image: {width, height}")
    _choice(sampler, RENDER_SAMPLERS, "sampler", "render sampler")
    SAMPLERS[sampler].check_randomize(randomize)
    if not isinstance(spp, numbers.Integral) or spp < 1:
        raise McqclError(f"spp: expected an integer >= 1, got {spp!r}")
    dev = get_device(device)
    require_fp64(dev)
    code, lay = generate(sc, strategy)
    src = render_source(sampler, randomize, sc, strategy)
    prg = dev.program(("render", codegen.kernels_version(), sampler, randomize, code), src,
                      codegen.BUILD_OPTIONS)
    w, h = sc.image.width, sc.image.height
    prm = params(sc, lay, "image")
    mf = cl.mem_flags
    pbuf = cl.Buffer(dev.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=prm)
    table = engine.table_buffer(dev, sampler, lay.dim)
    out = np.empty(w * h)
    obuf = cl.Buffer(dev.context, mf.WRITE_ONLY, size=out.nbytes)
    cl.Kernel(prg, "mcq_render")(dev.queue, (w * h,), (1,), np.uint32(w), np.uint32(h),
                                 np.uint64(spp), np.uint32(0), np.uint32(trial * w * h),
                                 np.uint64(seed), table, pbuf, obuf)
    cl.enqueue_copy(dev.queue, out, obuf)
    return out.reshape(h, w)


def _tonemap(img: np.ndarray, white: float) -> np.ndarray:
    return np.clip(img / white, 0.0, 1.0) ** (1.0 / 2.2)


def comparison_figure(scene, path, *, title: str = "", spp: int = 4, ref_spp: int = 1024,
                      strategies=tuple(STRATEGIES), seed: int = 1, device=None) -> dict:
    """A PNG of the reference (``ref_spp`` samples of mis_balance on Owen-scrambled Sobol)
    beside each strategy at ``spp`` samples per pixel (independent uniforms), each panel
    with its RMSE against the reference; one tone map (x / white)^(1/2.2), white the
    reference's 99.5% quantile, for all. Returns {"reference": image, strategy: image,
    "rmse": {strategy: value}}."""
    # The object-oriented API on an Agg canvas: no pyplot, no global backend switch.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    sc = parse_scene(scene)
    ref = render(sc, "mis_balance", ref_spp, sampler="sobol", randomize="owen", seed=seed,
                 device=device)
    imgs = {s: render(sc, s, spp, sampler="random", seed=seed + 1, device=device)
            for s in strategies}
    rmse = {s: float(np.sqrt(np.mean((im - ref) ** 2))) for s, im in imgs.items()}
    white = float(np.quantile(ref, 0.995)) or 1.0
    aspect = sc.image.height / sc.image.width
    n = 1 + len(strategies)
    cols = n if aspect >= 0.75 else 3
    rows = -(-n // cols)
    fig = Figure(figsize=(2.7 * cols, (2.7 * aspect + 0.55) * rows))
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    panels = [(f"reference: mis_balance, {ref_spp} spp", ref)] + [
        (f"{s}, {spp} spp: RMSE {rmse[s]:.3g}", imgs[s]) for s in strategies]
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (label, im) in zip(axes.ravel(), panels):
        ax.imshow(_tonemap(im, white), cmap="gray", vmin=0.0, vmax=1.0, interpolation="nearest")
        ax.set_title(label, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return {"reference": ref, **imgs, "rmse": rmse}


def tile_rmse(scene, rows: int, cols: int, *, spp: int = 4, ref_spp: int = 256,
              repeats: int = 4, strategies=tuple(STRATEGIES), seed: int = 1,
              device=None) -> dict:
    """Per tile of a rows x cols split of the image, the RMSE of each strategy at ``spp``
    samples per pixel against the reference, over ``repeats`` independent images:
    {strategy: array (rows, cols)}."""
    sc = parse_scene(scene)
    ref = render(sc, "mis_balance", ref_spp, sampler="sobol", randomize="owen", seed=seed,
                 device=device)
    h, w = ref.shape
    out = {}
    for s in strategies:
        se = np.zeros_like(ref)
        for r in range(repeats):
            se += (render(sc, s, spp, seed=seed + 1, trial=r + 1, device=device) - ref) ** 2
        se /= repeats
        out[s] = np.sqrt(se[: h - h % rows, : w - w % cols].reshape(
            rows, h // rows, cols, w // cols).mean(axis=(1, 3)))
    return out


def study_scenes(study_path) -> list[tuple[str, dict]]:
    """The distinct scenes with an image among a study's integrands, the shading point
    aside (entries that differ only in it are one image): (name, scene)."""
    from ..safeyaml import load_yaml_file

    data = load_yaml_file(study_path)
    seen: list[tuple[str, dict]] = []
    for g in data.get("integrands", []):
        if isinstance(g, dict) and "scene" in g and "image" in g["scene"]:
            key = {k: v for k, v in g["scene"].items() if k != "point"}
            if all(s != key for _, s in seen):
                base = str(g.get("name", f"scene{len(seen)}")).split("/")[0]
                seen.append((base, key))
    return seen


def main(argv=None) -> int:
    """``python -m mcqcl.catalog.scene figures STUDY.yaml OUTDIR [--spp 4] [--ref-spp 1024]
    [--tiles RxC] [--name NAME]``: a comparison PNG for each scene with an image in the
    study (``scene_<name>.png``), and with --tiles a table of per-tile RMSE."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m mcqcl.catalog.scene")
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("figures", help="comparison images of a study's scenes")
    f.add_argument("study")
    f.add_argument("out")
    f.add_argument("--spp", type=int, default=4)
    f.add_argument("--ref-spp", type=int, default=1024)
    f.add_argument("--tiles", help="RxC: also a per-tile RMSE table (e.g. 4x4)")
    f.add_argument("--name", help="the file name's stem (default: the scene's name)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        for name, spec in study_scenes(args.study):
            name = args.name or name
            path = out / f"scene_{name}.png"
            res = comparison_figure(spec, path, title=name, spp=args.spp,
                                    ref_spp=args.ref_spp)
            print(f"{path}: " + ", ".join(f"{s} RMSE {v:.4g}" for s, v in res["rmse"].items()))
            if args.tiles:
                r, c = (int(x) for x in args.tiles.lower().split("x"))
                tab = tile_rmse(spec, r, c, spp=args.spp, ref_spp=args.ref_spp)
                print(f"per-tile RMSE at {args.spp} spp (rows x columns of the image):")
                for i in range(r):
                    print(" | ".join(" / ".join(f"{tab[s][i, j]:.2g}" for s in tab)
                                     for j in range(c)))
                print("(each cell: " + " / ".join(tab) + ")")
    except McqclError as exc:
        print(f"mcqcl: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
