"""The catalogue: every sampler, randomization and integrand family mcqcl knows.

Data and meaning only: nothing here runs a device or reads a study. A user's integrand
spec becomes an :class:`Integrand` in :mod:`mcqcl.catalog.integrands`.

A registry entry here and a kernel header in ``kernels/samplers/`` (or
``kernels/integrands/``) add a sampler or an integrand family, with an oracle and a docs
row (docs/ARCHITECTURE.md, "Adding a sampler"); the config validator, the CLI's ``mcqcl
list``, the planner and the code generator all read these tables and nothing else.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from . import genz, quadrature, tables, weights
from ..errors import McqclError

#: Smoothness classes, from the best to the worst for a point set's rate: what an
#: integrand family declares and what an estimator can make of it (the worse one wins).
SMOOTHNESS = ("smooth", "kink", "discontinuous", "rejection")


def rougher(a: str, b: str) -> str:
    """The worse of two smoothness classes."""
    return max(a, b, key=SMOOTHNESS.index)


@dataclass(frozen=True)
class Randomization:
    """random: False for a deterministic choice (every trial gives the same points).

    kind: what theory needs to know (:mod:`mcqcl.analysis.theory`): ``none`` (the
        deterministic point set, or a deterministic permutation of it), ``rqmc`` (a
        randomization that keeps the point set's discrepancy: shifts, digit
        permutations), ``scramble`` (nested or linear scrambling, which gives a digital
        net the N^-3/2 rate on smooth integrands).
    """

    name: str
    define: str
    description: str
    random: bool = True
    kind: str = "rqmc"

    @property
    def header(self) -> str:
        """Its kernel header: the randomization hooks (kernels/randomize/randomize.h) it implements."""
        return f"randomize_{self.name}.h"


RANDOMIZATIONS: Mapping[str, Randomization] = {
    r.name: r
    for r in [
        Randomization("none", "MCQ_RANDOMIZE_NONE", "the deterministic point set",
                      random=False, kind="none"),
        Randomization("shift", "MCQ_RANDOMIZE_SHIFT",
                      "random shift per trial and dimension: digital (XOR) for sobol, "
                      "Cranley-Patterson frac(x + U) for the others"),
        Randomization("owen", "MCQ_RANDOMIZE_OWEN",
                      "hash-based nested (Owen) scrambling per trial and dimension: nested "
                      "uniform on sobol's base-2 digits, nested random affine digit "
                      "permutations in base b on halton and hammersley", kind="scramble"),
        Randomization("lms", "MCQ_RANDOMIZE_LMS",
                      "random linear matrix scramble (lower-triangular, unit diagonal, "
                      "over GF(2)) plus a digital shift, per trial and dimension",
                      kind="scramble"),
        Randomization("permute_digits", "MCQ_RANDOMIZE_PERMUTE_DIGITS",
                      "independent random digit permutations per dimension and digit"),
        Randomization("faure", "MCQ_RANDOMIZE_FAURE",
                      "Faure's deterministic digit permutations per base (the same for "
                      "every trial: a structural choice, not a randomization)", random=False,
                      kind="none"),
        Randomization("shift_baker", "MCQ_RANDOMIZE_SHIFT_BAKER",
                      "Cranley-Patterson shift, then the baker's (tent) transform "
                      "1 - |2x - 1|"),
    ]
}


@dataclass(frozen=True)
class Design:
    """A fixed-size point set chosen for a requested N.

    k: the kernel's ctx->k: strata or nodes per axis (jittered, rules; n = k^d), the
        columns m of the multi-jittered grid, N itself for the other point sets;
    n: points used;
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


def _set_design(name: str, max_n: int) -> Callable[[int, int], Design]:
    """A point set of exactly the requested size N (any N up to max_n - 1)."""

    def design(n: int, d: int) -> Design:
        if n < 1:
            raise McqclError(f"n must be >= 1, got {n}")
        if n >= max_n:
            raise McqclError(f"{name}: n must be below 2^{max_n.bit_length() - 1}, got {n}")
        return Design(n, n, n)

    return design


def cmj_columns(n: int) -> int:
    """Columns m of the correlated multi-jittered grid for N = n: the largest divisor of
    n not above sqrt(n), so that m x (n / m) is exactly n cells (n prime: m = 1)."""
    r = math.isqrt(n)
    cand = np.arange(1, r + 1, dtype=np.int64)
    return int(cand[n % cand == 0].max())


def _cmj_design(n: int, d: int) -> Design:
    base = _set_design("multi_jittered", 1 << 31)(n, d)
    m = cmj_columns(n)
    return Design(m, base.n, m)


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


def design_for(s, req: int, D: int, n_max: int | None = None) -> Design:
    """The design of a fixed-size sampler for a requested N: the nearest k^d (in log
    scale), but never above ``n_max`` (the largest N asked for; None: no bound), in which
    case the largest design not above it. A sampler whose smallest design exceeds
    ``n_max`` is refused (pass ``allow_larger_n``)."""
    design = s.design(req, D)
    if n_max is None or design.n <= n_max:
        return design
    smallest = s.design(1, D)
    if smallest.n > n_max:
        raise McqclError(
            f"n: {s.name}'s smallest design in d = {D} has N = {smallest.n}, above the "
            f"largest N asked for ({n_max}); add larger N, or allow_larger_n: true (the "
            f"sampler entry's key; allow_larger_n=True in mcqcl.estimate) to run it")
    lo, hi = 1, req          # design(lo).n <= n_max < design(hi).n; design.n grows with N
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if s.design(mid, D).n <= n_max:
            lo = mid
        else:
            hi = mid
    return s.design(lo, D)


@dataclass(frozen=True)
class Sampler:
    """A point family (i, j, trial) -> u in [0, 1).

    extensible: prefixes of one run are the point sets of every smaller N (one pass
        serves the whole N ladder); otherwise the design is rebuilt per N.
    design: for fixed-size designs (stratified grids and sets, point sets of a given N,
        quadrature rules), the design nearest a requested N in dimension d; the planner
        reports the N actually used.
    table: host tables uploaded for an extensible sampler, as uint64, for dimension d.
    weighted: a quadrature rule (points carry weights; deterministic unless shifted).
    family: the theory class (:mod:`mcqcl.analysis.theory`): ``mc`` (iid), ``stratified``
        (one point per cell of a grid), ``lhs`` (one point per row in every dimension),
        ``qmc`` (a low-discrepancy sequence or point set), ``rule`` (a tensor quadrature
        rule, whose rate is its order).
    digital_net: a (t, m, s)-net in base 2 in every 2^m prefix, so scrambling
        (``owen``, ``lms``) gives it the N^-3/2 rate on smooth integrands.
    theory: a sampler's own theory where the family's table does not hold:
        (randomize, smoothness, d) -> (rate, description), or None to use the table.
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
    family: str = "qmc"
    digital_net: bool = False
    theory: Callable[[str, str, int], tuple[float, str] | None] | None = None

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


def _cmj_theory(randomize: str, smoothness: str, d: int):
    if d > 2:
        # jittered within each dimension pair, pairs independent: only the parts of f
        # that live in one pair are stratified
        return (-0.5, "multi-jittered pairs, d > 2: N^-1/2 (each pair stratified, the "
                      "pairs independent)")
    if smoothness == "smooth":
        return (math.nan, "multi-jittered, Kensler's correlated variant: N^(-1/2-1/d) holds "
                          "for independent jitter (Chiu, Shirley, Wang 1994); here the "
                          "sub-cell offsets are shared along rows and columns, so no rate is "
                          "proven: between N^-1/2 and N^-1 (about N^-0.8 measured in d = 2)")
    return None


def _lattice_theory(randomize: str, smoothness: str, d: int):
    if randomize == "shift_baker" and smoothness == "smooth":
        return (-2.0, "lattice + baker's transform: ~N^-2 for smooth f (Hickernell 2002)")
    return None


def _sobol_table(d: int) -> np.ndarray:
    return np.ascontiguousarray(tables.sobol_direction_numbers(d).reshape(-1))


def _prime_table(d: int) -> np.ndarray:
    return tables.first_primes(d).astype(np.uint64)


def _lattice_table(d: int) -> np.ndarray:
    return tables.lattice_generating_vector(d)


def _kronecker_table(d: int) -> np.ndarray:
    return tables.kronecker_alphas(d)


SAMPLERS: Mapping[str, Sampler] = {
    s.name: s
    for s in [
        Sampler("random", "sampler_random.h", ("none",), extensible=True, always_random=True,
                family="mc",
                order="index order; u_ij = Philox4x32-10(counter=(i, j/2, trial), key=seed)",
                description="iid uniform (plain Monte Carlo)"),
        Sampler("random32", "sampler_random32.h", ("none",), extensible=True,
                always_random=True, family="mc",
                order="index order; u_ij = (w + 1/2) 2^-32, w word j mod 4 of "
                      "Philox4x32-10(counter=(i, 2^31 + j/4, trial), key=seed)",
                description="iid uniform (plain Monte Carlo), all four Philox words per "
                            "call: 32-bit uniforms at half random's cost"),
        Sampler("jittered", "sampler_jittered.h", ("none",), extensible=False,
                design=_jittered_design, always_random=True, family="stratified",
                order="stratum i = sum_j i_j k^j (dimension 0 fastest), one jitter each",
                description="stratified: k^d strata, one uniform point in each"),
        Sampler("latin_hypercube", "sampler_latin_hypercube.h", ("none",), extensible=False,
                design=_set_design("latin_hypercube", 1 << 32), always_random=True,
                family="lhs",
                order="index order; point i is in row pi_j(i) of N in dimension j, pi_j a "
                      "hash permutation (Kensler 2013) per trial and dimension, one jitter",
                description="Latin hypercube (N-rooks): one point per 1/N row in every "
                            "dimension, any N"),
        Sampler("multi_jittered", "sampler_multi_jittered.h", ("none",), extensible=False,
                design=_cmj_design, always_random=True, family="stratified",
                theory=_cmj_theory,
                order="Kensler's correlated multi-jittered pattern on dimension pairs (0, 1), "
                      "(2, 3), ... (an odd last dimension: Latin hypercube); sample order "
                      "shuffled by a hash permutation",
                description="correlated multi-jittered (Kensler 2013): m x N/m jittered cells "
                            "and N-rooks in each dimension pair, any N"),
        Sampler("halton", "sampler_halton.h",
                ("none", "permute_digits", "faure", "owen", "shift"), extensible=True,
                table=_prime_table, halton_bases=True,
                order="index order, point 0 is the origin (as scipy.stats.qmc.Halton)",
                description="radical inverses in the first d primes"),
        Sampler("hammersley", "sampler_hammersley.h",
                ("none", "permute_digits", "faure", "owen", "shift"), extensible=False,
                design=_set_design("hammersley", 1 << 53), table=_prime_table,
                halton_bases=True,
                order="index order; point i is (i/N, radical inverses of i in the first "
                      "d - 1 primes), point 0 is the origin",
                description="Hammersley point set of N points, any N"),
        Sampler("sobol", "sampler_sobol.h", ("none", "shift", "owen", "lms"), extensible=True,
                max_d=tables.SOBOL_MAX_DIM, table=_sobol_table, digital_net=True,
                order="Gray-code order, point 0 is the origin (as scipy.stats.qmc.Sobol)",
                description="Sobol' sequence, Joe-Kuo new-joe-kuo-6.21201 direction numbers"),
        Sampler("lattice", "sampler_lattice.h", ("none", "shift", "shift_baker"),
                extensible=True, max_d=tables.LATTICE_MAX_DIM, table=_lattice_table,
                theory=_lattice_theory,
                order="radical-inverse order: x_i = frac(phi_2(i) z), so every 2^m prefix "
                      "is a lattice; point 0 is the origin",
                description="rank-1 lattice sequence, Cools-Kuo-Nuyens "
                            "lattice-32001-1024-1048576.3600 generating vector"),
        Sampler("kronecker", "sampler_kronecker.h", ("none", "shift"), extensible=True,
                max_d=tables.KRONECKER_MAX_DIM, table=_kronecker_table, family="qmc",
                order="index order: x_i = frac(i alpha), alpha_j = frac(sqrt(p_j)) for the "
                      "first d primes (Richtmyer); point 0 is the origin",
                description="Kronecker (Weyl) sequence of the square roots of the primes, "
                            "any N"),
    ] + [
        Sampler(rule.name, "sampler_tensor.h",
                ("none", "shift") if rule.name == "midpoint" else ("none",),
                extensible=False, design=_rule_design(rule.name), weighted=True,
                family="rule",
                order="tensor grid, index i = sum_j i_j k^j (dimension 0 fastest), "
                      "nodes ascending",
                description=f"tensor {rule.description}")
        for rule in quadrature.RULES.values()
    ]
}


@dataclass(frozen=True)
class IntegrandFamily:
    """smoothness: the theory class of the family (:mod:`mcqcl.analysis.theory`):
    ``smooth``, ``kink`` (continuous, a discontinuous first derivative) or
    ``discontinuous``."""

    name: str
    header: str
    define: str | None
    params: Mapping[str, str]
    description: str
    smoothness: str = "smooth"


INTEGRAND_FAMILIES: Mapping[str, IntegrandFamily] = {
    name: IntegrandFamily(name, "integrand_genz.h", "MCQ_" + name.upper(), genz.PARAMS,
                          f"Genz {name[5:].replace('_', ' ')} family",
                          smoothness=genz.SMOOTHNESS[name])
    for name in genz.FAMILIES
}
EXPR_PARAMS = {"expr": "expression in x[0] .. x[d-1] and d (docs/expressions.md)",
               "exact": "exact integral over [0,1]^d: a number, an expression in d or a "
                        "mapping from d (optional; error columns are NaN without it)",
               "opencl": "instead of expr: raw OpenCL C, trusted code (a study needs "
                         "mcqcl run --trusted-code)"}


@dataclass(frozen=True)
class Integrand:
    """An integrand resolved for one dimension: what the kernel needs and its exact value."""

    name: str
    header: str
    define: str | None
    params: np.ndarray = field(compare=False)
    exact: float
    expr: str | None = None
    """The OpenCL C of an expression integrand (generated from its parse tree, or the
    trusted ``opencl`` text), compiled as ``MCQ_USER_EXPR``."""
    code: str | None = None
    """Generated OpenCL text defining ``mcq_integrand`` (estimators, scenes): compiled
    after the sampler header, its quoted ``#include`` lines expanded like any kernel
    file's. ``header`` is then a label, not a file."""
    dim: int | None = None
    """The point dimension the integrand needs (a composed estimator consumes a fixed
    number of uniforms), or None: any d."""
    exact_kind: str = "exact"
    """``exact`` (analytic) or ``estimated`` (a long reference run, see reports)."""
    channels: int = 1
    """Sums per sample (``MCQ_K``): 1, or more for an estimator that combines several
    sums per trial (a control variate with an estimated coefficient)."""
    finish: Callable | None = field(default=None, compare=False)
    """(sums (trials, channels), n) -> per-trial estimates, when channels > 1."""
    estimator: str = "mc"
    """The estimator's label (trials.csv column ``estimator``)."""
    min_trials: int = 1
    """Trials the estimator needs (a cross-fitted control variate: 2)."""
    smoothness: str = "smooth"
    """The theory class of the function of the uniforms the sampler sees (the integrand
    composed with its estimator): ``smooth``, ``kink``, ``discontinuous`` or
    ``rejection`` (a rejection warp: the accepted points are a data-dependent subsequence
    and the point set's structure is lost). See :data:`SMOOTHNESS`."""
    diagnostics: Callable | None = field(default=None, compare=False)
    """(sums (trials, channels), n) -> {column: per-trial values}: what a pass records
    beside the estimate (a rejection warp's ``acceptance_rate``)."""
    helpers: str | None = None
    """Generated helper functions ``expr`` calls (an expression's sum/prod), one line,
    compiled as ``MCQ_USER_HELPERS`` before the integrand."""
    weight_diag: bool = False
    """Whether the kernel also sums the weight diagnostics of :mod:`mcqcl.catalog.weights` (its
    generated code defines MCQ_WEIGHT_DIAG): :data:`mcqcl.catalog.weights.CHANNELS` more channels
    after the integrand's own, and the largest weights of every trial."""
    chain: object | None = None
    """A Metropolis estimator's :class:`mcqcl.catalog.metropolis.Chain` (burn-in, trace): the
    engine runs kernels/metropolis.cl, one chain per trial, instead of the fused
    estimator; None for every other integrand."""
    smooth: str | None = None
    """``psis``: the estimates are Pareto-smoothed (:func:`mcqcl.catalog.weights.psis_estimates`:
    biased but consistent); needs ``weight_diag`` and the tails."""

    @property
    def total_channels(self) -> int:
        """Channels the kernel writes per trial: the integrand's and the diagnostics'."""
        return self.channels + (weights.CHANNELS if self.weight_diag else 0)

    def _own(self, sums: np.ndarray) -> np.ndarray:
        """The integrand's channels of a pass's sums (without the weight diagnostics)."""
        sums = np.asarray(sums, dtype=np.float64)
        if not self.weight_diag:
            return sums
        return sums[:, 0] if self.channels == 1 else sums[:, :self.channels]

    def extras(self, sums: np.ndarray, n: int, tails=None) -> dict:
        """The diagnostic columns at N = n (empty for most integrands); ``tails``: the
        largest weights per trial (:attr:`mcqcl.engine.PassResult.tails` at n), or a
        Metropolis chain's trace (trials x n)."""
        out = {}
        if self.diagnostics is not None:
            out.update(self.diagnostics(self._own(sums), n))
        if self.weight_diag:
            out.update(weights.columns(np.asarray(sums)[:, self.channels:], n, tails))
        if self.chain is not None:
            out.update(self.chain.columns(self._own(sums), n, tails))
        return out

    def estimates(self, sums: np.ndarray, n: int, tails=None, residuals=None) -> np.ndarray:
        """Per-trial estimates at N = n from the pass's sums (and, for a smoothed
        estimator, the largest weights per trial, ``tails``, and what the double sums
        miss, ``residuals``: :func:`mcqcl.engine.merge_slices`)."""
        own = self._own(sums)
        est = self.finish(own, n) if self.finish is not None else own / n
        if self.smooth is not None:
            if tails is None:
                raise McqclError(
                    f"estimator {self.estimator}: smooth: {self.smooth} needs the largest "
                    "weights of every trial, which this caller does not keep (use "
                    "mcqcl.estimate or a study)")
            sums = np.asarray(sums, dtype=np.float64)
            low = (np.zeros(len(sums)) if residuals is None
                   else np.asarray(residuals, dtype=np.float64)[:, 0])
            est = weights.psis_estimates(sums[:, 0], low, sums[:, self.channels], n, tails)
        return est

    @property
    def structural_key(self) -> tuple:
        return (self.header, self.define, self.expr, self.code, self.helpers)


def plan_passes(s, ns, D: int, n_max: int | None = None
                ) -> tuple[dict[int, Design], list[tuple[int, Design]]]:
    """Requested N -> the design used, and the fused passes that give them all, as
    (a requested N, its design), largest first: a pass of an extensible sampler also
    reports every power of two below its N, so those need no pass of their own.
    ``n_max`` bounds a fixed-size design's N (:func:`design_for`)."""
    used = {req: design_for(s, req, D, n_max) if s.grid else Design(0, req, req)
            for req in ns}
    todo = sorted({u.n for u in used.values()})
    passes = []
    while todo:
        n_pass = todo[-1]
        passes.append(next((r, u) for r, u in used.items() if u.n == n_pass))
        todo = [n for n in todo[:-1] if not (s.extensible and n & (n - 1) == 0)]
    return used, passes
