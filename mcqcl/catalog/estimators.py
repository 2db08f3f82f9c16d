"""Estimators: how a sampler's uniforms become one sample of an integral.

An integrand lives on a *domain* (the unit cube, the unit disk, the hemisphere or sphere
of directions, the half line [0, inf)) and is integrated with respect to that domain's
measure (volume, area, solid angle, length). An *estimator* turns the sampler's points
u in [0, 1)^D into samples whose mean is that integral:

- ``mc``: the domain's uniform warp, f(T(u)) / p (plain Monte Carlo);
- ``is``: importance sampling with a proposal warp, f(T(u)) / p(T(u));
- ``mis``: multiple importance sampling over strategies with sample counts, balance or
  power heuristic, multi-sample (every strategy draws its count per point) or one-sample
  (one uniform picks the strategy);
- ``control_variate``: f/p - beta (g/p - G) for a g with known integral G, beta fixed or
  estimated (``optimal``: from the trial's own samples; ``cross``: from the other trials);
- ``antithetic``: the mean of the samples at u and 1 - u.

Each estimator compiles into the integrand the fused kernel sums (generated OpenCL text in
:attr:`Integrand.code`, calling the warps of ``kernels/integrands/warps.h``), so only the estimator a
cell uses is in its program, and the engine stays one loop. A new warp is one entry in
:data:`WARPS` plus its functions in ``warps.h``; a new estimator one entry in
:data:`ESTIMATORS`.

Numerics: a sample whose pdf is 0 (or underflows to 0) contributes 0, not inf or NaN,
and so does one whose pdf is infinite; MIS weights are formed from densities scaled by
their maximum, so no power overflows; the all-zero case gives weight 0. A subnormal pdf
is a positive pdf: f/p is computed as it is (a huge weight there is the proposal's fault,
its tails too light), and the weight diagnostics of ``is`` and ``mis`` (mcqcl/catalog/weights.py,
docs/estimators.md; key ``diagnostics``, default true) flag it.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import re
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from . import expr as expr_lang
from . import metropolis
from . import weights
from ..csource import CSource, Params
from ..errors import McqclError
from .registry import Integrand, rougher


# ---- domains ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Domain:
    name: str
    uniforms: int | None      # uniforms per point (the domain's dimension); None: d
    coords: int | None        # coordinates x[0 ..] the integrand sees; None: d
    measure: str
    uniform: str | None       # the warp of plain MC (None: the domain has no uniform pdf)
    description: str


DOMAINS: Mapping[str, Domain] = {d.name: d for d in [
    Domain("cube", None, None, "volume", "uniform", "[0, 1]^d; x[0] .. x[d-1]"),
    Domain("disk", 2, 2, "area", "concentric_disk", "the unit disk; x[0], x[1]"),
    Domain("hemisphere", 2, 3, "solid angle", "uniform_hemisphere",
           "unit directions with z >= 0; x[0..2] = (x, y, z), cos(theta) = x[2]"),
    Domain("sphere", 2, 3, "solid angle", "uniform_sphere",
           "unit directions; x[0..2] = (x, y, z)"),
    Domain("half_line", 1, 1, "length", None, "[0, inf); x[0] = t"),
    Domain("real_line", 1, 1, "length", None, "(-inf, inf); x[0] = t"),
]}


def domain_of(name, path: str = "domain") -> Domain:
    if not isinstance(name, str) or name not in DOMAINS:
        raise McqclError(f"{path}: unknown domain {name!r}; choose one of "
                         f"{', '.join(DOMAINS)}")
    return DOMAINS[name]


def _num(spec: Mapping, key: str, path: str, default=None, *, low=None, low_open=True,
         high=None):
    v = spec.get(key, default)
    if v is None:
        raise McqclError(f"{path}.{key}: required")
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
        raise McqclError(f"{path}.{key}: expected a finite number, got {v!r}")
    if low is not None and (v <= low if low_open else v < low):
        raise McqclError(f"{path}.{key}: expected a number {'>' if low_open else '>='} "
                         f"{low}, got {v!r}")
    if high is not None and v > high:
        raise McqclError(f"{path}.{key}: expected a number <= {high}, got {v!r}")
    return float(v)


def _user_code(value, path: str, scope: expr_lang.Scope, prefix: str,
               what: str) -> expr_lang.CExpr:
    """The C of a user expression (mcqcl.catalog.expr) at YAML key ``path``, or of trusted raw
    OpenCL C given as ``{opencl: "..."}`` (refused in untrusted studies by mcqcl.study.config)."""
    if isinstance(value, Mapping):
        if set(value) != {"opencl"} or not isinstance(value["opencl"], str) or not value[
                "opencl"].strip():
            raise McqclError(f"{path}: expected {what}, or {{opencl: <trusted OpenCL C>}}")
        return expr_lang.CExpr(value["opencl"])
    if not isinstance(value, str) or not value.strip():
        raise McqclError(f"{path}: expected {what} (docs/expressions.md), got "
                         f"{type(value).__name__}")
    return expr_lang.compile_expr(value, path, scope, prefix)


# ---- warps -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Strategy:
    """What a warp's builder writes its code with: the strategy's index ``j``, the C that
    reads its numbers (:meth:`param`, :meth:`table`: the kernel's parameter buffer, so
    strategies that differ only in a number share one program) and names for the
    definitions it adds (:meth:`name`, unique per strategy in the program)."""

    j: int
    params: Params

    def param(self, x: float) -> str:
        return self.params.value(x)

    def table(self, values) -> str:
        return self.params.table(values)

    def name(self, base: str) -> str:
        return f"mcq_s{self.j}_{base}"


@dataclass(frozen=True)
class WarpCode:
    """C statements of one strategy. ``sample``: from ``u`` (uniforms) write ``y`` and set
    ``p`` (the density of y); ``pdf``: from ``y`` set ``p``. Numbers are read from the
    parameter buffer (:meth:`Strategy.param`); integers that shape the code (coordinates,
    candidates, bins) are written in it."""

    sample: str
    pdf: str
    uniforms: int
    prelude: str = ""     # top-level definitions (named with Strategy.name)
    draws: str = ""       # rejection warps: statements adding the candidates used to `nd`
    accepts: int = 0      # ... and the accepted draws per point (coordinates sampled)


@dataclass(frozen=True)
class Warp:
    name: str
    domains: tuple[str, ...]
    params: Mapping[str, str]
    build: Callable[[dict, int, str, Strategy], WarpCode]  # (spec, coords, path, s)
    description: str
    smoothness: str = "smooth"
    """What the warp does to the function of the uniforms (theory, see
    :data:`mcqcl.catalog.registry.SMOOTHNESS`): ``rejection`` for a rejection warp (the point
    set's structure is lost), ``discontinuous`` where the density has an edge (a cone)."""


def _cube_uniform(spec, xd, path, s):
    return WarpCode(f"for (int j = 0; j < {xd}; ++j) y[j] = u[j]; p = (mcq_real)1.0;",
                    "p = (mcq_real)1.0;", xd)


def _cube_power(spec, xd, path, s):
    a = s.param(_num(spec, "exponent", path, low=-1.0))
    return WarpCode(
        f"p = (mcq_real)1.0; for (int j = 0; j < {xd}; ++j) {{ "
        f"y[j] = mcq_sample_power(u[j], {a}); p *= mcq_power_pdf(y[j], {a}); }}",
        f"p = (mcq_real)1.0; for (int j = 0; j < {xd}; ++j) p *= mcq_power_pdf(y[j], {a});",
        xd)


def _cube_tabulated(spec, xd, path, s):
    w = spec.get("weights")
    if not isinstance(w, list) or not w or not all(
            isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)
            and x >= 0 for x in w):
        raise McqclError(f"{path}.weights: expected a list of bin weights >= 0 (k bins of "
                         f"width 1/k on [0, 1), the same in every dimension), got {w!r}")
    wa = np.asarray(w, dtype=np.float64)
    if not wa.max() > 0:
        raise McqclError(f"{path}.weights: the weights sum to zero")
    wa = wa / wa.max()      # before summing: huge weights must not overflow the total
    cdf = np.concatenate([[0.0], np.cumsum(wa) / wa.sum()])
    cdf[-1] = 1.0
    k = len(w)
    t = s.table(cdf)
    return WarpCode(
        f"p = (mcq_real)1.0; for (int j = 0; j < {xd}; ++j) {{ mcq_real pj; "
        f"y[j] = mcq_sample_tabulated(u[j], {t}, {k}u, &pj); p *= pj; }}",
        f"p = (mcq_real)1.0; for (int j = 0; j < {xd}; ++j) "
        f"p *= mcq_tabulated_pdf(y[j], {t}, {k}u);", xd)


def _disk(name):
    def build(spec, xd, path, s):
        return WarpCode(
            f"const mcq_vec2 v = mcq_sample_{name}(u[0], u[1]); y[0] = v.x; y[1] = v.y; "
            f"p = mcq_{name}_pdf(v);",
            f"mcq_vec2 v; v.x = y[0]; v.y = y[1]; p = mcq_{name}_pdf(v);", 2)
    return build


def _direction(sample: str, pdf: str):
    def build(spec, xd, path, s):
        return WarpCode(
            f"const mcq_vec3 w = {sample}; y[0] = w.x; y[1] = w.y; y[2] = w.z; "
            f"p = {pdf.format(c='w.z')};", f"p = {pdf.format(c='y[2]')};", 2)
    return build


def _cone(spec, xd, path, s):
    c = _num(spec, "cos_theta_max", path, low=-1.0, low_open=False, high=1.0)
    if c >= 1.0:
        raise McqclError(f"{path}.cos_theta_max: expected a number < 1 (a cone of "
                         f"positive solid angle)")
    c = s.param(c)
    return _direction(f"mcq_sample_uniform_cone(u[0], u[1], {c})",
                      f"mcq_uniform_cone_pdf({{c}}, {c})")(spec, xd, path, s)


def _disk_rejection(spec, xd, path, s):
    # When every candidate is rejected, warps.h maps the last pair by the concentric map;
    # that pair is conditioned on lying outside the disk, so those points are not uniform:
    # a bias on a fraction (1 - pi/4)^k of the points, 2e-11 at the default k = 16. Fewer
    # than 8 candidates (bias 5e-6) are refused.
    k = spec.get("candidates", 16)
    if isinstance(k, bool) or not isinstance(k, numbers.Integral) or not 8 <= k <= 32:
        raise McqclError(f"{path}.candidates: expected an integer in 8 .. 32 (at least 8: "
                         f"all k rejected, a fraction (1 - pi/4)^k of the points, falls back "
                         f"to a biased map; at most MCQ_REJECT_MAX), got {k!r}")
    return WarpCode(
        f"mcq_long draws; const mcq_vec2 v = mcq_sample_disk_rejection(u, {int(k)}u, &draws); "
        "y[0] = v.x; y[1] = v.y; p = mcq_disk_rejection_pdf(v);",
        "mcq_vec2 v; v.x = y[0]; v.y = y[1]; p = mcq_disk_rejection_pdf(v);", 2 * int(k),
        draws=f"{{ mcq_long dr; (void)mcq_sample_disk_rejection(u, {int(k)}u, &dr); "
              "nd += mcq_convert_real_long(dr); }", accepts=1)


def _exponential(spec, xd, path, s):
    a = s.param(_num(spec, "rate", path, 1.0, low=0.0))
    return WarpCode(f"y[0] = mcq_sample_exponential(u[0], {a}); "
                    f"p = mcq_exponential_pdf(y[0], {a});",
                    f"p = mcq_exponential_pdf(y[0], {a});", 1)


def _rejection(spec, xd, path, s):
    dens = _user_code(spec.get("density"), f"{path}.density",
                      expr_lang.Scope(scalars=("x",), d=xd), s.name("uexpr_"),
                      "an expression in x (a scalar in [0, 1]): a pdf on [0, 1], "
                      "normalized, e.g. \"6.0 * x * (1.0 - x)\"")
    m = _num(spec, "bound", path, low=1.0, low_open=False)   # a pdf on [0, 1] reaches 1
    k = spec.get("candidates", 16)
    if isinstance(k, bool) or not isinstance(k, numbers.Integral) or not 1 <= k <= 32:
        raise McqclError(f"{path}.candidates: expected an integer in 1 .. 32 "
                         f"(MCQ_REJECT_MAX), got {k!r}")
    q = (1.0 - 1.0 / m) ** int(k)
    if q > 1e-6:
        raise McqclError(f"{path}: with bound {m:g} and {k} candidates a fraction "
                         f"(1 - 1/bound)^candidates = {q:.1e} of the points falls back to "
                         f"an unaccepted candidate (a bias); raise candidates or lower the "
                         f"bound so that it is at most 1e-6")
    pdf, sample, bound = s.name("rej_pdf"), s.name("reject"), s.param(m)
    prelude = CSource().comment(f"rejection pdf of strategy {s.j} (the user's density "
                                f"on [0, 1], at most the bound)")
    prelude.snippet(dens.helpers)
    prelude.function(f"MCQ_INLINE mcq_real {pdf}(const mcq_real x)",
                     f"return (mcq_real)({dens.expr});")
    prelude.line(f"MCQ_DEFINE_REJECT_SAMPLER({sample}, {pdf})")
    per = 2 * int(k)
    return WarpCode(
        f"p = (mcq_real)1.0; for (int j = 0; j < {xd}; ++j) {{ mcq_long draws; "
        f"y[j] = {sample}(u + {per} * j, {int(k)}u, {bound}, &draws); "
        f"p *= {pdf}(y[j]); }}",
        f"p = (mcq_real)1.0; for (int j = 0; j < {xd}; ++j) p *= {pdf}(y[j]);",
        per * xd, prelude=prelude.text(),
        draws=f"for (int j = 0; j < {xd}; ++j) {{ mcq_long dr; "
              f"(void){sample}(u + {per} * j, {int(k)}u, {bound}, &dr); "
              "nd += mcq_convert_real_long(dr); }", accepts=xd)


def _change_of_variables(spec, xd, path, s):
    uni = spec.get("uniforms", xd)
    if isinstance(uni, bool) or not isinstance(uni, numbers.Integral) or uni < 1:
        raise McqclError(f"{path}.uniforms: expected an integer >= 1, got {uni!r}")
    m = spec.get("map")
    if isinstance(m, (str, Mapping)):
        m = [m]
    if not isinstance(m, list) or len(m) != xd:
        raise McqclError(f"{path}.map: expected {xd} expression(s) in u[0] .. "
                         f"u[{uni - 1}], one per coordinate x[0] .. x[{xd - 1}], got "
                         f"{type(m).__name__}" + (f" of {len(m)}" if isinstance(m, list) else ""))
    maps = [_user_code(e, f"{path}.map[{j}]", expr_lang.point_scope(uni, "u"),
                       s.name(f"uexpr_m{j}_"), f"an expression in u[0] .. u[{uni - 1}]")
            for j, e in enumerate(m)]
    pdf = _user_code(spec.get("density"), f"{path}.density", expr_lang.point_scope(xd),
                     s.name("uexpr_p_"), f"an expression in x[0] .. x[{xd - 1}]: the "
                     f"density of the mapped point (1 / |Jacobian|)")
    assign = " ".join(f"y[{j}] = (mcq_real)({c.expr});" for j, c in enumerate(maps))
    dens = f"{{ const mcq_real *x = y; p = (mcq_real)({pdf.expr}); }}"
    helpers = "\n".join(c.helpers for c in [*maps, pdf] if c.helpers)
    return WarpCode(f"{assign} {dens}", dens, int(uni),
                    prelude=f"{helpers}\n" if helpers else "")


def _normal(spec, xd, path, s):
    mu = _num(spec, "mean", path, 0.0)
    sd = _num(spec, "std", path, 1.0, low=0.0)
    mu, inv, sd = s.param(mu), s.param(1.0 / sd), s.param(sd)
    return WarpCode(f"y[0] = {mu} + {sd} * mcq_sample_normal(u[0]); "
                    f"p = {inv} * mcq_normal_pdf((y[0] - {mu}) * {inv});",
                    f"p = {inv} * mcq_normal_pdf((y[0] - {mu}) * {inv});", 1)


WARPS: Mapping[str, Warp] = {w.name: w for w in [
    Warp("uniform", ("cube",), {}, _cube_uniform, "the identity (uniform on the cube)"),
    Warp("power", ("cube",), {"exponent": "a > -1: density (a + 1) x^a in every dimension"},
         _cube_power, "x = u^(1/(a+1)) per dimension (inversion)"),
    Warp("tabulated", ("cube",), {"weights": "bin weights of a piecewise-constant pdf on "
                                             "[0, 1), the same in every dimension"},
         _cube_tabulated, "piecewise-constant pdf, CDF inverted by binary search"),
    # The concentric map folds the square along its diagonals: continuous, with a kink
    # there (as mcqcl.catalog.scene says of light sampling through it), and so is every map
    # built on it (cosine_hemisphere).
    Warp("concentric_disk", ("disk",), {}, _disk("concentric_disk"),
         "Shirley-Chiu concentric map (uniform)", smoothness="kink"),
    Warp("disk_polar", ("disk",), {}, _disk("disk_polar"), "r = sqrt(u0), phi = 2 pi u1"),
    Warp("disk_rejection", ("disk",), {"candidates": "candidate pairs from the square per "
                                                     "point, 8 .. 32 (default 16)"},
         _disk_rejection, "rejection from [-1, 1]^2: the first candidate inside the disk, "
         "2 uniforms per candidate; QMC structure is lost (see warps.h)",
         smoothness="rejection"),
    Warp("uniform_hemisphere", ("hemisphere",), {},
         _direction("mcq_sample_uniform_hemisphere(u[0], u[1])",
                    "mcq_uniform_hemisphere_pdf({c})"), "uniform in solid angle, 1/(2 pi)"),
    Warp("cosine_hemisphere", ("hemisphere",), {},
         _direction("mcq_sample_cosine_hemisphere(u[0], u[1])",
                    "mcq_cosine_hemisphere_pdf({c})"), "cos(theta)/pi (Malley)",
         smoothness="kink"),
    Warp("uniform_sphere", ("sphere",), {},
         _direction("mcq_sample_uniform_sphere(u[0], u[1])", "mcq_uniform_sphere_pdf()"),
         "uniform in solid angle, 1/(4 pi)"),
    Warp("cone", ("hemisphere", "sphere"),
         {"cos_theta_max": "the cone's half-angle cosine, about +z"}, _cone,
         "uniform in a cone about +z (zero density outside it)", smoothness="discontinuous"),
    Warp("exponential", ("half_line",), {"rate": "a > 0: density a exp(-a t)"},
         _exponential, "t = -log(1 - u)/a (inversion)"),
    Warp("normal", ("real_line",), {"mean": "the mean (default 0)",
                                    "std": "the standard deviation > 0 (default 1)"},
         _normal, "inverse normal CDF (Wichura's AS241), finite at u = 0"),
    Warp("rejection", ("cube",),
         {"density": "expression in x: a normalized pdf on [0, 1]",
          "bound": "m >= the density's maximum (acceptance rate 1/m)",
          "candidates": "candidate pairs per coordinate (default 16)"},
         _rejection, "rejection sampling of a bounded 1-D pdf per dimension (warps.h)",
         smoothness="rejection"),
    Warp("change_of_variables", tuple(DOMAINS),
         {"map": "expressions in u[0 ..], one per coordinate",
          "density": "expression in x[0 ..]: the mapped point's density "
                     "(1 / |Jacobian|)",
          "uniforms": "uniforms the map reads (default: the coordinates)"},
         _change_of_variables, "a general change of variables x = T(u) with its density"),
]}


def warp_of_label(label: str) -> Warp | None:
    """The catalogue entry of a warp as a label shows it: ``name``, ``name(params)`` or
    ``name*count``; None for a label that is no warp's."""
    return WARPS.get(re.match(r"[a-z_]*", label).group())


def _warp(spec, domain: Domain, xd: int, path: str, s: Strategy) -> tuple[str, WarpCode]:
    if isinstance(spec, str):
        spec = {"warp": spec}
    if not isinstance(spec, Mapping):
        raise McqclError(f"{path}: expected a warp name or a mapping with 'warp'")
    name = spec.get("warp", domain.uniform)
    allowed = [w.name for w in WARPS.values() if domain.name in w.domains]
    if name is None:
        raise McqclError(f"{path}.warp: the {domain.name} domain has no uniform density; "
                         f"choose a proposal: one of {', '.join(allowed)}")
    if not isinstance(name, str) or name not in WARPS or domain.name not in WARPS[name].domains:
        raise McqclError(f"{path}.warp: {name!r} is not a warp of the {domain.name} domain; "
                         f"choose one of {', '.join(allowed)}")
    w = WARPS[name]
    if (name == "cone" and domain.name == "hemisphere" and isinstance(
            spec.get("cos_theta_max"), numbers.Real) and spec["cos_theta_max"] < 0):
        raise McqclError(f"{path}.cos_theta_max: a cone wider than the hemisphere "
                         f"(cos_theta_max < 0) samples directions below the horizon, "
                         f"outside the domain; expected 0 <= cos_theta_max < 1 here")
    unknown = set(spec) - {"warp", "count", *w.params}
    if unknown:
        raise McqclError(f"{path}: unknown key(s) {sorted(unknown)} for warp {name}; its "
                         f"parameters are {', '.join(w.params) or 'none'}")
    code = w.build(dict(spec), xd, path, s)
    shown = [f"{k}={spec[k]:g}" if isinstance(spec[k], (int, float)) else
             f"k={len(spec[k])}" if k == "weights" else "..."
             for k in w.params if k in spec and k not in ("density", "uniforms")]
    return (f"{name}({','.join(shown)})" if shown else name), code


# ---- code generation --------------------------------------------------------------------
REAL_ARGS = "const mcq_real *u, __global const double *prm"
"""The arguments of a function of the uniforms (and the parameter buffer)."""


class _Gen:
    """A composed integrand's code: its strategies' functions, in one :class:`CSource`,
    and its numbers, in one :class:`~mcqcl.csource.Params` (after the base integrand's)."""

    def __init__(self, base: Integrand, xd: int):
        self.base, self.xd = base, xd
        self.params = Params(np.asarray(base.params, dtype=np.float64))
        self.funcs = CSource()
        self.strategies = 0

    @property
    def data(self) -> list[float]:
        return self.params.data

    def param(self, x: float) -> str:
        """C reading the number ``x`` from the parameter buffer: a kernel argument, not
        source text."""
        try:
            return self.params.value(x)
        except ValueError as exc:
            raise McqclError(str(exc)) from None

    def warp(self, spec, domain: Domain, path: str) -> tuple[str, int, WarpCode]:
        """Strategy j from a warp spec: emits ``mcq_est_sample_j``, ``mcq_est_pdf_j`` (and,
        for a rejection warp, ``mcq_est_draws_j``); returns (label, j, code)."""
        j = self.strategies
        self.strategies += 1
        wname, code = _warp(spec, domain, self.xd, path, Strategy(j, self.params))
        f = self.funcs
        f.snippet(code.prelude)
        f.comment(f"strategy {j}: y and its density from {code.uniforms} uniforms")
        f.function(f"MCQ_INLINE mcq_real mcq_est_sample_{j}(const mcq_real *u, mcq_real *y, "
                   "__global const double *prm)",
                   "mcq_real p;", f"{{ {code.sample} }}", "return p;")
        f.function(f"MCQ_INLINE mcq_real mcq_est_pdf_{j}(const mcq_real *y, "
                   "__global const double *prm)",
                   "mcq_real p;", f"{{ {code.pdf} }}", "return p;")
        if code.draws:
            f.comment(f"strategy {j}: the rejection candidates a point used")
            f.function(f"MCQ_INLINE mcq_real mcq_est_draws_{j}({REAL_ARGS})",
                       "mcq_real nd = (mcq_real)0.0;", code.draws, "return nd;")
        return wname, j, code

    def source(self, body: CSource, extra: CSource | None = None) -> str:
        b = self.base
        if b.code is not None:
            raise McqclError("an estimator composes a plain integrand (a family or an "
                             "expression), not an already generated one")
        src = CSource().include("warps.h").define("MCQ_XD", self.xd)
        src.comment("the target f(x) on its domain, under another name")
        src.define("mcq_integrand", "mcq_target_").include(b.header).undef("mcq_integrand")
        src.comment("user expressions (g, map, density) and the MIS powers: pow without "
                    "PoCL's vector bug for zero bases (mcq_common.h)")
        src.line("MCQ_SAFE_POW_BEGIN").undef("pow", "powr")
        src.define("pow(a, b)", "mcq_user_pow(a, b)").define("powr(a, b)", "mcq_user_powr(a, b)")
        src.extend(_DIV).extend(self.funcs)
        if extra is not None:
            src.extend(extra)
        return src.extend(body).text()


_DIV = CSource().comment("f / p, and 0 where p is 0 or infinite (nothing can sample there: "
                         "no inf, no NaN).").function(
    "MCQ_INLINE mcq_real mcq_est_div_(const mcq_real f, const mcq_real p)",
    "const mcq_mask ok = (mcq_mask)(p > 0.0) & (mcq_mask)(p <= MCQ_DBL_MAX);",
    "return mcq_select_real((mcq_real)0.0, f / mcq_select_real((mcq_real)1.0, p, ok), ok);")


def _single_value(src: CSource, j: int, name: str = "mcq_est_value_") -> CSource:
    """Append ``name(u, prm)``: one sample f(y) / p of strategy j."""
    return src.function(f"MCQ_INLINE mcq_real {name}({REAL_ARGS})",
                        "mcq_real y[MCQ_XD];",
                        f"const mcq_real p = mcq_est_sample_{j}(u, y, prm);",
                        "return mcq_est_div_(mcq_target_(y, prm), p);")


def _compose(base: Integrand, label: str, code: str, data: list[float], uniforms: int,
             channels: int = 1, finish=None, *, warps: tuple[str, ...] = (),
             smoothness: str = "smooth", weight_diag: bool = False) -> Integrand:
    """The composed integrand; its smoothness class is the worst of the base integrand's,
    the warps' and the estimator's own (``smoothness``: a one-sample MIS choice is a jump
    in the function of the uniforms). ``weight_diag``: the kernel also sums the
    importance-weight diagnostics (mcqcl/catalog/weights.py)."""
    for w in warps:
        smoothness = rougher(smoothness, warp_of_label(w).smoothness)
    if weight_diag:
        code = weights.DEFINE + code
    return dataclasses.replace(base, code=code, params=np.asarray(data, dtype=np.float64),
                               dim=uniforms, channels=channels, finish=finish,
                               estimator=label,
                               smoothness=rougher(base.smoothness, smoothness),
                               weight_diag=weight_diag)


def _diagnostics(spec, path: str) -> bool:
    """An estimator's ``diagnostics`` key: the weight diagnostics on (default) or off."""
    v = spec.get("diagnostics", True)
    if not isinstance(v, bool):
        raise McqclError(f"{path}.diagnostics: expected true or false (the importance-weight "
                         f"diagnostics weight_ess, weight_max_share, weight_khat), got {v!r}")
    return v


def _smoothed(f: Integrand, spec, path: str) -> Integrand:
    """An ``is`` or ``mis`` estimator with its ``smooth`` key: ``psis`` Pareto-smooths the
    largest weights of each trial (mcqcl/catalog/weights.py; biased but consistent)."""
    if "smooth" not in spec:
        return f
    v = spec["smooth"]
    if v not in weights.SMOOTHERS:
        raise McqclError(f"{path}.smooth: expected one of {', '.join(weights.SMOOTHERS)} "
                         f"(Pareto-smoothed importance sampling), got {v!r}")
    if not f.weight_diag:
        raise McqclError(f"{path}.smooth: {v} smooths the largest weights, which "
                         "diagnostics: false does not keep; drop one of the two keys")
    label = f.estimator if spec.get("name") else f"{f.estimator}+{v}"
    return dataclasses.replace(f, smooth=v, estimator=label)


# ---- estimator types --------------------------------------------------------------------
def _mc(base, spec, domain, xd, path):
    if domain.uniform is None:
        allowed = [w.name for w in WARPS.values() if domain.name in w.domains]
        raise McqclError(f"{path}: plain MC needs a uniform density, which the "
                         f"{domain.name} domain has not; use {{type: is, warp: ...}} with "
                         f"one of {', '.join(allowed)}")
    if domain.name == "cube":
        return dataclasses.replace(base, estimator=spec.get("name", "mc"))
    return _is(base, dict(spec, warp=domain.uniform), domain, xd, path,
               default_label="mc", weighted=False)


def _is(base, spec, domain, xd, path, default_label=None, weighted=True):
    if "defensive" in spec or "defensive_warp" in spec:
        if "defensive" not in spec:
            raise McqclError(f"{path}.defensive_warp: goes with defensive: <weight in "
                             "(0, 1)>, the defensive component's share of the mixture")
        return _defensive(base, spec, domain, xd, path)
    diag = weighted and _diagnostics(spec, path)
    gen = _Gen(base, xd)
    wname, j, code = gen.warp({k: v for k, v in spec.items()
                               if k not in ("type", "name", "diagnostics", "smooth")}, domain,
                               path)
    label = spec.get("name") or default_label or f"is:{wname}"
    if not code.draws:
        body = _single_value(CSource(), j, "mcq_integrand")
        return _smoothed(_compose(base, label, gen.source(body), gen.data, code.uniforms,
                                  warps=(wname,), weight_diag=diag), spec, path)
    # A rejection warp: a second channel sums the candidates each point used, so the
    # acceptance rate (accepted / drawn) is recorded per trial (trials.csv).
    body = _single_value(CSource(), j).define("MCQ_K", 2)
    body.comment("channels: the sample, and the rejection candidates it used")
    body.function(f"MCQ_INLINE void mcq_integrand_channels({REAL_ARGS}, mcq_real *out)",
                  "out[0] = mcq_est_value_(u, prm);", f"out[1] = mcq_est_draws_{j}(u, prm);")
    accepts = code.accepts

    def finish(sums: np.ndarray, n: int) -> np.ndarray:
        return sums[:, 0] / n

    def diagnostics(sums: np.ndarray, n: int) -> dict:
        with np.errstate(divide="ignore", invalid="ignore"):
            return {"acceptance_rate": accepts * float(n) / sums[:, 1]}

    f = _compose(base, label, gen.source(body), gen.data, code.uniforms, channels=2,
                 finish=finish, warps=(wname,), weight_diag=diag)
    return _smoothed(dataclasses.replace(f, diagnostics=diagnostics), spec, path)


DEFENSIVE_WARPS = {
    "real_line": {"warp": "change_of_variables", "map": "tan(M_PI * (u[0] - 0.5))",
                  "density": "1.0 / (M_PI * (1.0 + x[0] * x[0]))"},
    "half_line": {"warp": "change_of_variables", "map": "tan(0.5 * M_PI * u[0])",
                  "density": "2.0 / (M_PI * (1.0 + x[0] * x[0]))"},
}
"""The default defensive component of a domain without a uniform density: the standard
(half-)Cauchy, whose tails are heavier than those of any integrand with f = O(x^-2)."""


def _defensive(base, spec, domain, xd, path):
    """``is`` with ``defensive: lambda``: the defensive mixture q = (1 - lambda) p +
    lambda p0 (Hesterberg 1995), sampled by picking a component per point, each sample
    weighted by f / q (one-sample MIS with the balance heuristic: unbiased, and f / q <=
    f / (lambda p0)). p0 is ``defensive_warp`` (default: the domain's uniform density,
    a Cauchy on the real line, a half-Cauchy on the half line)."""
    lam = _num(spec, "defensive", path, low=0.0)
    if lam >= 1.0:
        raise McqclError(f"{path}.defensive: expected the defensive component's weight "
                         f"in (0, 1), e.g. 0.1, got {spec['defensive']!r}")
    comp = spec.get("defensive_warp")
    if comp is None:
        comp = ({"warp": domain.uniform} if domain.uniform is not None
                else DEFENSIVE_WARPS[domain.name])
    elif isinstance(comp, str):
        comp = {"warp": comp}
    elif not isinstance(comp, Mapping):
        raise McqclError(f"{path}.defensive_warp: expected a warp name or {{warp, ...}}, "
                         f"got {comp!r}")
    main = {k: v for k, v in spec.items() if k not in (
        "type", "name", "diagnostics", "smooth", "defensive", "defensive_warp")}
    mis = {"type": "mis", "mode": "one_sample", "heuristic": "balance",
           "strategies": [main, dict(comp)]}
    mis.update({k: spec[k] for k in ("name", "diagnostics", "smooth") if k in spec})
    return _mis(base, mis, domain, xd, path, defensive=lam)


def _antithetic(base, spec, domain, xd, path):
    if domain.uniform is None and "warp" not in spec:
        raise McqclError(f"{path}.warp: the {domain.name} domain needs a proposal warp")
    gen = _Gen(base, xd)
    wname, j, code = gen.warp({k: v for k, v in spec.items() if k not in ("type", "name")},
                              domain, path)
    U = code.uniforms
    body = _single_value(CSource(), j)
    body.comment("antithetic pair: u and 1 - u (clamped below one: u = 0 pairs with 1 - 2^-53)")
    body.function(f"MCQ_INLINE mcq_real mcq_integrand({REAL_ARGS})",
                  f"mcq_real v[{U}];",
                  f"for (int j = 0; j < {U}; ++j) v[j] = mcq_clamp_unit(1.0 - u[j]);",
                  "return 0.5 * (mcq_est_value_(u, prm) + mcq_est_value_(v, prm));")
    label = spec.get("name") or ("antithetic" if "warp" not in spec else f"antithetic:{wname}")
    return _compose(base, label, gen.source(body), gen.data, U)


HEURISTICS = ("balance", "power")
MIS_MODES = ("multi_sample", "one_sample")


def _mis_terms(gen: _Gen, S: int, beta: float) -> CSource:
    """C: the MIS factor w_j / (c_j p_j) at y from the weighted densities q_k = c_k p_k.

    With m = max_k q_k and t_k = q_k / m: balance 1 / (m sum t_k); power beta
    t_j^(beta - 1) / (m sum t_k^beta). m = 0 or inf gives 0. beta = 1 and 2 are written
    as products (no pow), other exponents are parameters."""
    pw = ("t{k}" if beta == 1 else "t{k} * t{k}" if beta == 2 else
          f"pow(t{{k}}, (mcq_real){gen.param(beta)})")
    pw1 = ("(mcq_real)1.0" if beta == 1 else "tj" if beta == 2 else
           f"pow(tj, (mcq_real){gen.param(beta - 1)})")
    src = CSource()
    with src.block("MCQ_INLINE mcq_real mcq_est_mis_(const mcq_real *q, const mcq_real qj, "
                   "__global const double *prm)"):
        src.line("mcq_real m = q[0];")
        src.lines(f"m = mcq_select_real(m, q[{k}], (mcq_mask)(q[{k}] > m));"
                  for k in range(1, S))
        src.line("const mcq_mask ok = (mcq_mask)(m > 0.0) & (mcq_mask)(m <= MCQ_DBL_MAX);",
                 "const mcq_real inv = 1.0 / mcq_select_real((mcq_real)1.0, m, ok);",
                 "const mcq_real tj = qj * inv;", "mcq_real den = (mcq_real)0.0;")
        src.lines(f"{{ const mcq_real t{k} = q[{k}] * inv; den += {pw.format(k=k)}; }}"
                  for k in range(S))
        src.line(f"const mcq_real r = {pw1} * inv / mcq_select_real((mcq_real)1.0, den, ok);")
        src.comment("qj = 0 (its own density 0): no contribution; for beta < 1 the power "
                    "tj^(beta-1) would be inf and 0 * inf NaN")
        src.line("return mcq_select_real((mcq_real)0.0, r, ok & (mcq_mask)(qj > 0.0));")
    return src.line("")


def _mis(base, spec, domain, xd, path, defensive: float | None = None):
    """Multiple importance sampling; ``defensive`` (from :func:`_defensive`): one-sample
    balance MIS of the two strategies with probabilities 1 - defensive and defensive."""
    strategies = spec.get("strategies")
    if not isinstance(strategies, list) or len(strategies) < 2:
        raise McqclError(f"{path}.strategies: expected a list of two or more strategies, "
                         f"e.g. [{{warp: cosine_hemisphere}}, {{warp: uniform_hemisphere}}]")
    heuristic = spec.get("heuristic", "balance")
    if heuristic not in HEURISTICS:
        raise McqclError(f"{path}.heuristic: expected one of {', '.join(HEURISTICS)}, "
                         f"got {heuristic!r}")
    if heuristic == "balance" and "beta" in spec:
        raise McqclError(f"{path}.beta: the balance heuristic has no exponent; beta goes "
                         f"with heuristic: power")
    beta = 1.0 if heuristic == "balance" else _num(spec, "beta", path, 2.0, low=0.0)
    mode = spec.get("mode", "multi_sample")
    if mode not in MIS_MODES:
        raise McqclError(f"{path}.mode: expected one of {', '.join(MIS_MODES)}, got {mode!r}")
    gen = _Gen(base, xd)
    codes, counts, names, warp_names = [], [], [], []
    for i, st in enumerate(strategies):
        sp = (f"{path}.strategies[{i}]" if defensive is None else
              path if i == 0 else f"{path}.defensive_warp")
        st = {"warp": st} if isinstance(st, str) else st
        if not isinstance(st, Mapping):
            raise McqclError(f"{sp}: expected a warp name or {{warp, count, ...}}")
        c = st.get("count", 1)
        if isinstance(c, bool) or not isinstance(c, numbers.Integral) or c < 1:
            raise McqclError(f"{sp}.count: expected an integer >= 1, got {c!r}")
        wname, _, code = gen.warp(st, domain, sp)
        codes.append(code)
        counts.append(int(c))
        names.append(wname if c == 1 else f"{wname}*{c}")
        warp_names.append(wname)
    S = len(codes)
    total = sum(counts)
    fracs = [c / total for c in counts] if defensive is None else [1.0 - defensive, defensive]
    weights = counts if mode == "multi_sample" else fracs
    helper = _mis_terms(gen, S, beta)
    wq = [gen.param(w) for w in weights]     # q_k = c_k p_k
    body = CSource()
    if mode == "multi_sample":
        U = sum(c.uniforms * n for c, n in zip(codes, counts))
        with body.block(f"MCQ_INLINE mcq_real mcq_integrand({REAL_ARGS})"):
            body.line(f"mcq_real acc = (mcq_real)0.0, q[{S}], y[MCQ_XD];")
            off = 0
            for j, (code, n) in enumerate(zip(codes, counts)):
                for _ in range(n):
                    with body.block():
                        body.line(f"const mcq_real pj = mcq_est_sample_{j}(u + {off}, y, prm);")
                        body.lines(f"q[{k}] = {wq[k]} * "
                                   + ("pj;" if k == j else f"mcq_est_pdf_{k}(y, prm);")
                                   for k in range(S))
                        body.line(f"acc += mcq_target_(y, prm) * mcq_est_mis_(q, q[{j}], prm);")
                    off += code.uniforms
            body.line("return acc;")
    else:
        Umax = max(c.uniforms for c in codes)
        U = Umax + 1
        cum = np.cumsum(fracs)
        # strategy j takes pick in [cum[j-1], cum[j]): the bounds are parameters
        lows = ["0.0"] + [gen.param(float(c)) for c in cum[:-1]]

        def picked(j: int) -> str:
            cond = f"(mcq_mask)(pick >= {lows[j]})"
            return cond + (f" & (mcq_mask)(pick < {lows[j + 1]})" if j < S - 1 else "")

        body.comment(f"one-sample MIS: u[{Umax}] picks strategy j with probability c_j")
        with body.block(f"MCQ_INLINE mcq_real mcq_integrand({REAL_ARGS})"):
            body.line(f"mcq_real q[{S}], y[MCQ_XD], ys[MCQ_XD], pj = (mcq_real)0.0, qj;",
                      f"const mcq_real pick = u[{Umax}];",
                      "for (int i = 0; i < MCQ_XD; ++i) y[i] = (mcq_real)0.0;")
            for j in range(S):
                with body.block():
                    body.line(f"const mcq_real ps = mcq_est_sample_{j}(u, ys, prm);",
                              f"const mcq_mask take = {picked(j)};",
                              "for (int i = 0; i < MCQ_XD; ++i) "
                              "y[i] = mcq_select_real(y[i], ys[i], take);",
                              "pj = mcq_select_real(pj, ps, take);")
            # The chosen strategy's density at y is the one its sampler returned; the
            # others are evaluated at y.
            body.line("qj = (mcq_real)0.0;")
            for k in range(S):
                with body.block():
                    body.line(f"const mcq_mask mine = {picked(k)};",
                              f"q[{k}] = {wq[k]} * mcq_select_real(mcq_est_pdf_{k}(y, prm), "
                              "pj, mine);",
                              f"qj = mcq_select_real(qj, q[{k}], mine);")
            body.line("return mcq_target_(y, prm) * mcq_est_mis_(q, qj, prm);")
    body.line("")
    shown_beta = "" if heuristic == "balance" or beta == 2 else f"{beta:g}"
    label = spec.get("name") or (f"mis_{heuristic}{shown_beta}"
                                 f"{'_one' if mode == 'one_sample' else ''}:"
                                 + "+".join(names))
    if defensive is not None and not spec.get("name"):
        label = f"is:{names[0]}+defensive({defensive:g})"
    return _smoothed(_compose(base, label, gen.source(body, helper), gen.data, U,
                              warps=tuple(warp_names),
                              smoothness="discontinuous" if mode == "one_sample" else "smooth",
                              weight_diag=_diagnostics(spec, path)), spec, path)


COEFFICIENTS = ("optimal", "cross")


def _cv_finish(mode: str):
    """Per-trial estimates from the channel sums (S_a, S_b, S_ab, S_bb), b = g/p - G.

    beta = cov(a, b) / var(b) from the trial's sums (``optimal``: the estimate is biased
    by O(1/N), since beta and mean(b) are correlated; that is a factor ~N^-1/2 below the
    standard error) or pooled over the other trials (``cross``: beta is independent of
    the trial's samples, so the estimate is unbiased; needs two or more trials). b has
    mean zero exactly (G is subtracted per sample, in the kernel), so S_b S_b / n and
    S_a S_b / n are small next to S_bb and S_ab: no catastrophic cancellation there."""
    def finish(sums: np.ndarray, n: int) -> np.ndarray:
        sa, sb, sab, sbb = (sums[:, i] for i in range(4))
        if mode == "cross":
            if len(sa) < 2:
                raise McqclError("coefficient: cross takes beta from the other trials and "
                                 "needs two or more; use optimal for one trial")
            ta, tb, tab, tbb = (x.sum() - x for x in (sa, sb, sab, sbb))
            m = n * (len(sa) - 1)
            cov, var = tab - ta * tb / m, tbb - tb * tb / m
        else:
            cov, var = sab - sa * sb / n, sbb - sb * sb / n
        with np.errstate(divide="ignore", invalid="ignore"):
            beta = np.where(var > 0, cov / np.where(var > 0, var, 1.0), 0.0)
        return (sa - beta * sb) / n
    return finish


def _control_variate(base, spec, domain, xd, path):
    g = spec.get("g")
    if not isinstance(g, Mapping) or ("expr" in g) == ("opencl" in g):
        raise McqclError(f"{path}.g: expected {{expr: <expression in x[..]>, "
                         f"exact: <its integral over the domain>}}")
    gkey = "expr" if "expr" in g else "opencl"
    unknown = set(g) - {gkey, "exact"}
    if unknown:
        raise McqclError(f"{path}.g: unknown key(s) {sorted(unknown)}; g takes {gkey}, exact")
    if "exact" not in g:
        raise McqclError(f"{path}.g.exact: required")
    G = expr_lang.exact_value(g["exact"], xd, f"{path}.g.exact")
    if not math.isfinite(G):
        raise McqclError(f"{path}.g.exact: expected a finite number, got {G!r}")
    gc = _user_code(g[gkey] if gkey == "expr" else {"opencl": g["opencl"]}, f"{path}.g.{gkey}",
                    expr_lang.point_scope(xd), "mcq_uexpr_g", "an expression in x[..]")
    coef = spec.get("coefficient", "optimal")
    fixed = None
    if isinstance(coef, numbers.Real) and not isinstance(coef, bool):
        fixed = _num(spec, "coefficient", path)
    elif coef not in COEFFICIENTS:
        raise McqclError(f"{path}.coefficient: expected a number (a fixed beta) or one of "
                         f"{', '.join(COEFFICIENTS)}, got {coef!r}")
    if domain.uniform is None and "warp" not in spec:
        raise McqclError(f"{path}.warp: the {domain.name} domain needs a proposal warp")
    gen = _Gen(base, xd)
    wname, j, code = gen.warp({k: v for k, v in spec.items()
                               if k not in ("type", "name", "g", "coefficient")}, domain, path)
    gfun = CSource().snippet(gc.helpers).function(
        "MCQ_INLINE mcq_real mcq_cv_g_(const mcq_real *x)",
        "const int d = MCQ_XD;", "(void)d;", f"return (mcq_real)({gc.expr});")
    head = ("mcq_real y[MCQ_XD];",
            f"const mcq_real p = mcq_est_sample_{j}(u, y, prm);",
            "const mcq_real a = mcq_est_div_(mcq_target_(y, prm), p);",
            f"const mcq_real b = mcq_est_div_(mcq_cv_g_(y), p) - {gen.param(G)};")
    body = CSource()
    if fixed is not None:
        body.function(f"MCQ_INLINE mcq_real mcq_integrand({REAL_ARGS})",
                      *head, f"return a - {gen.param(fixed)} * b;")
        label = spec.get("name") or f"cv:{fixed:g}"
        return _compose(base, label, gen.source(body, gfun), gen.data, code.uniforms,
                        warps=(wname,), smoothness=gc.smoothness)
    body.define("MCQ_K", 4)
    body.comment("channels: a = f/p, b = g/p - G, a b, b b (beta is formed on the host)")
    body.function(f"MCQ_INLINE void mcq_integrand_channels({REAL_ARGS}, mcq_real *out)",
                  *head, "out[0] = a; out[1] = b; out[2] = a * b; out[3] = b * b;")
    label = spec.get("name") or f"cv:{coef}"
    f = _compose(base, label, gen.source(body, gfun), gen.data, code.uniforms,
                 channels=4, finish=_cv_finish(coef), warps=(wname,),
                 smoothness=gc.smoothness)
    return dataclasses.replace(f, min_trials=2) if coef == "cross" else f


def _metropolis(base, spec, domain, xd, path):
    """A Metropolis-Hastings chain per trial (mcqcl/catalog/metropolis.py, kernels/metropolis.cl):
    the estimate is the chain average of the integrand g under the target density."""
    opts = metropolis.parse(spec, domain.name, xd, path)
    metropolis.check_start(opts, domain.name, xd, path)
    dens = _user_code(opts.target, f"{path}.target", expr_lang.point_scope(xd),
                      "mcq_uexpr_mh_", "an expression in x[..]: the target density "
                      "(unnormalized, >= 0 and finite)")
    gen = _Gen(base, xd)
    warps: tuple[str, ...] = ()
    if opts.proposal == "independence":
        wname, _, wcode = gen.warp(opts.warp, domain, f"{path}.proposal")
        uniforms, warps = wcode.uniforms + 1, (wname,)
        label = f"metropolis:independence({wname})"
    else:
        uniforms = xd + 1
        label = f"metropolis:rw(step={opts.step:g})"
    if opts.burn_in:
        label += f",burn_in={opts.burn_in}"
    if opts.thin != 1:
        label += f",thin={opts.thin}"
    offset = len(gen.data)
    gen.data.extend([opts.step, *opts.start])
    body = CSource().snippet(metropolis.code(domain.name, uniforms, offset, dens.expr,
                                             independence=opts.proposal == "independence"))
    extra = CSource().snippet(dens.helpers) if dens.helpers else None
    f = _compose(base, spec.get("name") or label, gen.source(body, extra), gen.data, uniforms,
        channels=metropolis.Chain.channels, finish=lambda sums, n: sums[:, 0] / n,
        warps=warps)
    chain = metropolis.Chain(opts.burn_in, opts.thin, opts.diagnostics, path)
    return dataclasses.replace(f, chain=chain)


@dataclass(frozen=True)
class EstimatorType:
    name: str
    keys: tuple[str, ...]
    build: Callable
    description: str


WARP_KEYS = tuple(dict.fromkeys(k for w in WARPS.values() for k in w.params))
"""Every warp parameter: accepted next to ``warp`` in an estimator (and checked per warp)."""

ESTIMATORS: Mapping[str, EstimatorType] = {e.name: e for e in [
    EstimatorType("mc", ("name",), _mc, "plain Monte Carlo: the domain's uniform density"),
    EstimatorType("is", ("name", "warp", "diagnostics", "smooth", "defensive",
                         "defensive_warp") + WARP_KEYS, _is,
                  "importance sampling: mean of f/p with a proposal warp"),
    EstimatorType("mis", ("name", "strategies", "heuristic", "beta", "mode", "diagnostics",
                          "smooth"),
                  _mis,
                  "multiple importance sampling (Veach): balance or power heuristic, "
                  "multi-sample or one-sample"),
    EstimatorType("control_variate", ("name", "g", "coefficient", "warp") + WARP_KEYS,
                  _control_variate, "f/p - beta (g/p - G); beta fixed, optimal (per "
                  "trial) or cross (from the other trials)"),
    EstimatorType("antithetic", ("name", "warp") + WARP_KEYS, _antithetic,
                  "mean of the samples at u and 1 - u"),
    EstimatorType("metropolis", metropolis.KEYS, _metropolis,
                  "Metropolis-Hastings chains (one per trial) with a target density; "
                  "the chain average of the integrand (random walk or independence "
                  "proposal, burn-in)"),
]}


def normalize(spec, path: str = "estimator") -> dict:
    """An estimator spec as a mapping with a valid ``type`` and known keys."""
    if spec is None:
        return {"type": "mc"}
    if isinstance(spec, str):
        spec = {"type": spec}
    if not isinstance(spec, Mapping):
        raise McqclError(f"{path}: expected an estimator type or a mapping {{type, ...}}; "
                         f"types: {', '.join(ESTIMATORS)}")
    spec = dict(spec)
    t = spec.get("type", "mc")
    if not isinstance(t, str) or t not in ESTIMATORS:
        raise McqclError(f"{path}.type: unknown estimator {t!r}; choose one of "
                         f"{', '.join(ESTIMATORS)}")
    spec["type"] = t
    unknown = set(spec) - {"type", *ESTIMATORS[t].keys}
    if unknown:
        raise McqclError(f"{path}: unknown key(s) {sorted(unknown)} for estimator {t}; "
                         f"allowed: {', '.join(ESTIMATORS[t].keys)}")
    if "name" in spec and (not isinstance(spec["name"], str) or not spec["name"].strip()):
        raise McqclError(f"{path}.name: expected a non-empty label")
    return spec


def compose(base: Integrand, spec, domain: str, d: int, path: str = "estimator") -> Integrand:
    """``base`` (f on ``domain``, dimension d for the cube) under an estimator."""
    spec = normalize(spec, path)
    dom = domain_of(domain, f"{path} domain")
    xd = d if dom.coords is None else dom.coords
    return ESTIMATORS[spec["type"]].build(base, spec, dom, xd, path)


# ---- reports --------------------------------------------------------------------------
VARIANCE_COLUMNS = ["sampler", "randomize", "integrand", "d", "n", "estimator", "trials",
                    "variance", "rmse", "seconds", "efficiency", "baseline",
                    "variance_ratio", "ratio_ci_low", "ratio_ci_high", "efficiency_ratio"]
PLAIN_MC = ("random", "none", "mc")


def shared_resample_variances(xs: list[np.ndarray], idx: np.ndarray) -> list[np.ndarray]:
    """``np.var(x[idx], axis=1, ddof=1)`` (the unbiased variance of each bootstrap
    resample, the rows of ``idx``) of several series ``xs`` of the same length at once:
    the resamples' counts (n_boot, T) times the centered series y = x - mean(x) and their
    squares, one matrix product, gives each resample's sums of y and y^2, so the cost
    hardly grows with the series. Centering keeps the one-pass formula accurate (its
    terms are of the size of the variance, not of the mean's square): it agrees with
    np.var to a few ulps (tests/test_variance_table_grouping.py). The one-pass form's
    rounding is ~log2(T) eps s2 (absolute); where v (T - 1) < 1e-6 s2 (equal values
    drawn; NaN; an overflow) np.var computes the resample again, so a zero variance is
    exactly zero, as np.var gives it."""
    B, T = idx.shape
    if T < 2:
        return [np.full(B, np.nan) for _ in xs]
    xs = [np.asarray(x, dtype=np.float64) for x in xs]
    ys = [x - np.mean(x) for x in xs]
    with np.errstate(over="ignore", invalid="ignore"):
        Y = np.column_stack([c for y in ys for c in (y, y * y)])
        sums = np.empty((B, Y.shape[1]))
        step = max(1, (1 << 22) // T)            # counts of at most 32 MiB at a time
        for r0 in range(0, B, step):
            rows = idx[r0:r0 + step]
            k = len(rows)
            counts = np.bincount((rows + T * np.arange(k)[:, None]).ravel(),
                                 minlength=k * T).reshape(k, T).astype(np.float64)
            sums[r0:r0 + k] = counts @ Y
        s1, s2 = sums[:, 0::2], sums[:, 1::2]
        v = (s2 - s1 * s1 / T) / (T - 1)
        again = ~(v * (T - 1) > 1e-6 * s2)       # np.var decides these
    out = []
    for j, x in enumerate(xs):
        vj = v[:, j].copy()
        if again[:, j].any():
            vj[again[:, j]] = np.var(x[idx[again[:, j]]], axis=1, ddof=1)
        out.append(vj)
    return out


def ratio_interval(va: np.ndarray, vb: np.ndarray, alpha: float) -> tuple[float, float]:
    """The (alpha, 1 - alpha) quantiles of the finite ratios va / vb (NaN, NaN if none)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = va / vb
    r = r[np.isfinite(r)]
    if not r.size:
        return float("nan"), float("nan")
    lo, hi = np.quantile(r, [alpha, 1 - alpha])
    return float(lo), float(hi)


def variance_table(trials, *, seed: int = 0, n_boot: int = 2000,
                   confidence: float = 0.95, on_group=None):
    """Per (sampler, randomize, estimator) x integrand x d x N: the variance of the
    per-trial estimates and its ratio to plain MC, with a bootstrap interval.

    The baseline is plain MC (sampler ``random``, estimator ``mc``) at the same
    integrand, d and N when the study has it, else the same sampler's ``mc`` estimator.
    ``variance`` is the unbiased sample variance over trials (two-pass), ``efficiency``
    1 / (variance x seconds per trial estimate) and ``efficiency_ratio`` its ratio to the
    baseline's (> 1: cheaper per unit of accuracy). The interval resamples trial indices,
    paired where both cells have the same trials (the same seed and trial give both the
    same random numbers, so their estimates are correlated, and pairing keeps that), at a
    fixed seed. The cells of T trials share their resamples, across the table (one set
    for the paired, one for the unpaired cells, one for the unpaired baselines: each
    ratio's two sides are paired or independent as they should be, and the intervals of
    different rows use common random numbers), so every series' resampled variances come
    from one matrix product per set.
    Cells of one trial (deterministic point sets) have no variance: NaN.
    ``on_group(done, total)``, when given, is called before each (integrand, d, N) group
    and at the end (a progress line); the results do not depend on it.
    """
    import pandas as pd

    if trials.empty or "estimator" not in trials.columns:
        return pd.DataFrame(columns=VARIANCE_COLUMNS)
    trials = trials.assign(estimator=trials["estimator"].fillna("mc"))
    rng = np.random.default_rng([seed, 0x5a11])
    alpha = (1.0 - confidence) / 2.0
    rows = []
    # One grouping of the rows by (integrand, d, n, sampler, randomize, estimator), in
    # sorted order (the (integrand, d, n) groups in order, their cells in order within),
    # and the columns as arrays: no pandas work per cell. The bootstrap draws are the
    # same, in the same order, as cell-by-cell grouping makes them.
    cell_by = ["integrand", "d", "n", "sampler", "randomize", "estimator"]
    grouped = trials.groupby(cell_by, sort=True)
    number = grouped.ngroup().to_numpy()
    keep = number >= 0                      # rows with a missing key are in no group
    order = np.argsort(number, kind="stable")
    order = order[keep[order]]
    bounds = np.concatenate([[0], np.cumsum(np.bincount(number[keep],
                                                        minlength=grouped.ngroups))])
    cols = {c: trials[c].to_numpy()[order] for c in ("estimate", "error", "trial")}
    seconds = trials["seconds"].to_numpy(dtype=np.float64)[order]
    outer: dict[tuple, dict] = {}           # (integrand, d, n) -> {cell key: row slice}
    for i, key in enumerate(grouped.size().index):
        outer.setdefault(tuple(key[:3]), {})[tuple(key[3:])] = slice(bounds[i],
                                                                      bounds[i + 1])

    def cell_arrays(sl):
        t = cols["trial"][sl]
        by_trial = np.argsort(t, kind="stable")
        return (t[by_trial], cols["estimate"][sl][by_trial].astype(np.float64),
                cols["error"][sl][by_trial].astype(np.float64),
                pd.Series(seconds[sl][by_trial]).mean())   # pandas' NaN-skipping mean

    n_groups = len(outer)
    draws: dict[tuple, np.ndarray] = {}   # (role, T) -> the table's resamples
    wanted: list[tuple] = []   # (row, (set, series), (set, baseline series))
    series_of: dict[tuple, np.ndarray] = {}   # (integrand, d, n, cell key) -> estimates
    for done, ((integrand, d, n), slices) in enumerate(outer.items()):
        if on_group is not None:
            on_group(done, n_groups)
        cells = {k: cell_arrays(sl) for k, sl in slices.items()}
        for key, (ta, est, err, sec) in cells.items():
            base_key = PLAIN_MC if PLAIN_MC in cells else (key[0], key[1], "mc")
            base = cells.get(base_key)
            T = len(est)
            var = float(np.var(est, ddof=1)) if T >= 2 else float("nan")
            with np.errstate(over="ignore"):
                rmse = (float(np.sqrt(np.mean(err * err))) if np.isfinite(err).all()
                        else float("nan"))
            sec = float(sec)
            eff = 1.0 / (var * sec) if var > 0 and sec > 0 else (
                float("inf") if var == 0 else float("nan"))
            ratio = lo = hi = eff_ratio = float("nan")
            if base is not None and T >= 2 and len(base[1]) >= 2:
                tb, b, _, bsec = base
                vb = float(np.var(b, ddof=1))
                if vb > 0:
                    ratio = var / vb
                    bsec = float(bsec)
                    if var > 0 and sec > 0 and bsec > 0:
                        eff_ratio = (vb * bsec) / (var * sec)
                    elif var == 0:
                        eff_ratio = float("inf")
                    # The table's resample sets, drawn at the first cell that needs one:
                    # paired cells and their baseline share one set of T trials; an
                    # unpaired cell's set ("cell", T) and its baseline's ("base", Tb)
                    # are independent. Computed below, each series once per set.
                    if np.array_equal(ta, tb):
                        sets = (("paired", T), ("paired", T))
                    else:
                        sets = (("cell", T), ("base", len(b)))
                    for role, size in sets:
                        if (role, size) not in draws:
                            draws[role, size] = rng.integers(0, size, size=(n_boot, size))
                    g = (integrand, d, n)
                    series_of[g + (key,)], series_of[g + (base_key,)] = est, b
                    wanted.append((len(rows), (sets[0], g + (key,)),
                                   (sets[1], g + (base_key,))))
            rows.append([key[0], key[1], integrand, d, n, key[2], T, var, rmse, sec, eff,
                         "/".join(base_key) if base is not None else "", ratio, lo, hi,
                         eff_ratio])
    v = {}
    for name, idx in draws.items():
        series = list(dict.fromkeys(k for w in wanted for s_, k in w[1:] if s_ == name))
        v.update(((name, k), x) for k, x in zip(series, shared_resample_variances(
            [series_of[k] for k in series], idx)))
    for i, a, b in wanted:
        rows[i][13:15] = ratio_interval(v[a], v[b], alpha)
    if on_group is not None:
        on_group(n_groups, n_groups)
    out = pd.DataFrame(rows, columns=VARIANCE_COLUMNS)
    # Only where there is something to compare with.
    return out if (out["baseline"] != "").any() else pd.DataFrame(columns=VARIANCE_COLUMNS)
