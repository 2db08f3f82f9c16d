"""The catalogue: every sampler, randomization and integrand family mcqcl knows.

One registry entry here plus one kernel header in ``kernels/`` adds a sampler or an
integrand family; the config validator, the CLI's ``mcqcl list``, the planner and the
code generator all read these tables and nothing else.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from . import genz, quadrature, tables


class McqclError(Exception):
    """An error caused by the user's input, with a message meant for them."""


@dataclass(frozen=True)
class Randomization:
    name: str
    define: str
    description: str


RANDOMIZATIONS: Mapping[str, Randomization] = {
    r.name: r
    for r in [
        Randomization("none", "MCQ_RANDOMIZE_NONE", "the deterministic point set"),
        Randomization("shift", "MCQ_RANDOMIZE_SHIFT",
                      "random digital shift (XOR) per trial and dimension"),
        Randomization("owen", "MCQ_RANDOMIZE_OWEN",
                      "hash-based nested uniform (Owen) scrambling per trial and dimension"),
        Randomization("permute_digits", "MCQ_RANDOMIZE_PERMUTE_DIGITS",
                      "independent random digit permutations per dimension and digit"),
    ]
}


@dataclass(frozen=True)
class Design:
    """A fixed-size point set chosen for a requested N.

    k: strata or nodes per axis (the kernel's ctx->k); n: points used, k^d;
    size: the design's own size parameter (panels, nodes) for reports;
    table: per-design tables (quadrature nodes and scaled weights), uint64 bits.
    """

    k: int
    n: int
    size: int
    table: np.ndarray | None = field(default=None, compare=False)


def grid_size(n: int, d: int) -> tuple[int, int]:
    """The k^d grid nearest to n (in log scale, ties to the larger): (k, k^d)."""
    if n < 1:
        raise McqclError(f"n must be >= 1, got {n}")
    k = max(1, int(round(n ** (1.0 / d))))
    best = None
    for kk in sorted({max(1, k - 1), k, k + 1}):
        dist = abs(math.log(kk) * d - math.log(n))
        if best is None or dist <= best[0] + 1e-12:
            best = (dist, kk)
    k = best[1]
    if k ** d >= 1 << 63:
        raise McqclError(f"a grid of {k}^{d} points overflows 64-bit indices")
    return k, k ** d


def _jittered_design(n: int, d: int) -> Design:
    k, size = grid_size(n, d)
    return Design(k, size, k)


def _rule_design(name: str) -> Callable[[int, int], Design]:
    rule = quadrature.RULES[name]

    def design(n: int, d: int) -> Design:
        try:
            m, size = rule.nearest(n, d)
            k = rule.nodes_for(m)
            if k ** d >= 1 << 63:
                raise McqclError(f"{name}: a grid of {k}^{d} nodes overflows 64-bit indices")
            x, w = rule.sizes(m)
        except ValueError as exc:
            raise McqclError(str(exc)) from None
        # Weights scaled by k: the product over d axes is N w_i (see sampler_tensor.h).
        table = np.concatenate([x, w * k]).view(np.uint64)
        return Design(k, k ** d, m, table)

    return design


@dataclass(frozen=True)
class Sampler:
    """A point family (i, j, trial) -> u in [0, 1).

    extensible: prefixes of one run are the point sets of every smaller N (one pass
        serves the whole N ladder); otherwise the design is rebuilt per N.
    design: for fixed-size designs (stratified grids, quadrature rules), the design
        nearest a requested N in dimension d; the planner reports the N actually used.
    table: host tables uploaded for an extensible sampler, as uint64, for dimension d.
    weighted: a quadrature rule (points carry weights; deterministic unless shifted).
    """

    name: str
    header: str
    randomizations: tuple[str, ...]
    extensible: bool
    order: str
    description: str
    design: Callable[[int, int], Design] | None = None
    max_d: int | None = None
    always_random: bool = False
    table: Callable[[int], np.ndarray] | None = None
    halton_bases: bool = False
    weighted: bool = False

    @property
    def grid(self) -> bool:
        return self.design is not None

    def check_randomize(self, randomize: str, where: str = "randomize") -> None:
        if randomize not in self.randomizations:
            raise McqclError(
                f"{where}: {randomize!r} is not available for {self.name!r}; "
                f"choose one of {', '.join(self.randomizations)}")

    def check_d(self, d: int, where: str = "d") -> None:
        if not isinstance(d, (int, np.integer)) or isinstance(d, bool) or d < 1:
            raise McqclError(f"{where}: dimension must be a positive integer, got {d!r}")
        if self.max_d is not None and d > self.max_d:
            raise McqclError(f"{where}: {self.name} supports d <= {self.max_d}, got {d}")


def _sobol_table(d: int) -> np.ndarray:
    return np.ascontiguousarray(tables.sobol_direction_numbers(d).reshape(-1))


def _prime_table(d: int) -> np.ndarray:
    return tables.first_primes(d).astype(np.uint64)


SAMPLERS: Mapping[str, Sampler] = {
    s.name: s
    for s in [
        Sampler("random", "sampler_random.h", ("none",), extensible=True, always_random=True,
                order="index order; u_ij = Philox4x32-10(counter=(i, j/2, trial), key=seed)",
                description="iid uniform (plain Monte Carlo)"),
        Sampler("jittered", "sampler_jittered.h", ("none",), extensible=False,
                design=_jittered_design, always_random=True,
                order="stratum i = sum_j i_j k^j (dimension 0 fastest), one jitter each",
                description="stratified: k^d strata, one uniform point in each"),
        Sampler("halton", "sampler_halton.h", ("none", "permute_digits"), extensible=True,
                table=_prime_table, halton_bases=True,
                order="index order, point 0 is the origin (as scipy.stats.qmc.Halton)",
                description="radical inverses in the first d primes"),
        Sampler("sobol", "sampler_sobol.h", ("none", "shift", "owen"), extensible=True,
                max_d=tables.SOBOL_MAX_DIM, table=_sobol_table,
                order="Gray-code order, point 0 is the origin (as scipy.stats.qmc.Sobol)",
                description="Sobol' sequence, Joe-Kuo new-joe-kuo-6.21201 direction numbers"),
    ] + [
        Sampler(rule.name, "sampler_tensor.h",
                ("none", "shift") if rule.name == "midpoint" else ("none",),
                extensible=False, design=_rule_design(rule.name), weighted=True,
                order="tensor grid, index i = sum_j i_j k^j (dimension 0 fastest), "
                      "nodes ascending",
                description=f"tensor {rule.description}")
        for rule in quadrature.RULES.values()
    ]
}


@dataclass(frozen=True)
class IntegrandFamily:
    name: str
    header: str
    define: str | None
    params: Mapping[str, str]
    description: str


INTEGRAND_FAMILIES: Mapping[str, IntegrandFamily] = {
    name: IntegrandFamily(name, "integrand_genz.h", "MCQ_" + name.upper(), genz.PARAMS,
                          f"Genz {name[5:].replace('_', ' ')} family")
    for name in genz.FAMILIES
}
EXPR_PARAMS = {"expr": "OpenCL C expression in x[0] .. x[d-1] and d",
               "exact": "exact integral over [0,1]^d (optional; error columns are NaN without it)"}


@dataclass(frozen=True)
class Integrand:
    """An integrand resolved for one dimension: what the kernel needs and its exact value."""

    name: str
    header: str
    define: str | None
    params: np.ndarray = field(compare=False)
    exact: float
    expr: str | None = None

    @property
    def structural_key(self) -> tuple:
        return (self.header, self.define, self.expr)


def resolve_integrand(spec, d: int, where: str = "integrand") -> Integrand:
    """Turn a user's integrand spec (a name, or a dict) into an :class:`Integrand` at d."""
    if isinstance(spec, str):
        spec = {"name": spec}
    if not isinstance(spec, Mapping):
        raise McqclError(f"{where}: expected a name or a mapping, got {type(spec).__name__}")
    spec = dict(spec)
    if "expr" in spec:
        unknown = set(spec) - {"name", "expr", "exact", "dims", "trials", "n"}
        if unknown:
            raise McqclError(f"{where}: unknown key(s) {sorted(unknown)}; "
                             f"an expression integrand takes name, expr, exact")
        expr = spec["expr"]
        if not isinstance(expr, str) or not expr.strip():
            raise McqclError(f"{where}.expr: expected a non-empty OpenCL C expression")
        exact = spec.get("exact")
        if exact is not None and not isinstance(exact, (int, float)):
            raise McqclError(f"{where}.exact: expected a number, got {exact!r}")
        return Integrand(spec.get("name") or "expr", "integrand_expr.h", None,
                         np.zeros(1), float("nan") if exact is None else float(exact), expr)
    name = spec.get("name")
    if name not in INTEGRAND_FAMILIES:
        raise McqclError(f"{where}.name: unknown integrand {name!r}; choose one of "
                         f"{', '.join(INTEGRAND_FAMILIES)} or give an 'expr'")
    fam = INTEGRAND_FAMILIES[name]
    unknown = set(spec) - {"name", *fam.params, "dims", "trials", "n"}
    if unknown:
        raise McqclError(f"{where}: unknown key(s) {sorted(unknown)} for {name}; "
                         f"its parameters are {', '.join(fam.params)}")
    try:
        a, u = genz.broadcast_params(name, d, spec.get("a"), spec.get("u"))
    except ValueError as exc:
        raise McqclError(f"{where}: {exc}") from None
    return Integrand(name, fam.header, fam.define, np.concatenate([a, u]),
                     float(genz.exact(name, a, u)))
