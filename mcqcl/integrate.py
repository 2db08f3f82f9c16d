"""Integrate to a tolerance: adaptive stopping criteria on the fused engine.

:func:`integrate` answers "give me the integral to 1e-4; how many samples and seconds
does it take, and what error bound does the method claim?". It drives the engine's
block machinery (:func:`mcqcl.engine.run_blocks`) stage by stage: every stage extends
the point stream where the previous one stopped, so a stage costs only its new samples
(see :class:`PointStream`). Criteria, their assumptions and references:
``docs/integrate.md``.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import time
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from . import cone, engine
from .api import point_dim
from .catalog.criteria import (CONE_CRITERIA, CONE_POINT_SETS, CRITERIA, check_criterion,  # noqa: F401 (public)
                               criteria_for, is_randomized)
from .csource import CSource
from .device import get_device
from .errors import McqclValueError
from .catalog.integrands import resolve_integrand
from .catalog.registry import SAMPLERS, Integrand

BLOCK = engine.BLOCK

DEFAULTS = {
    # n_init: pilot samples (clt, mc_guaranteed) or samples per replication (rqmc_t);
    # inflate: the variance inflation factor. These are QMCPy 2.4's defaults.
    "clt": {"n_init": 1024, "inflate": 1.2},
    "mc_guaranteed": {"n_init": 1024, "inflate": 1.2},
    "rqmc_t": {"n_init": 256, "inflate": 1.0},
    # n_init: the first N; the bound's fudge factor fudge 2^-m (QMCPy 2.4's defaults).
    "fourier_cone": {"n_init": 1024, "fudge": cone.DEFAULT_FUDGE},
    "walsh_cone": {"n_init": 1024, "fudge": cone.DEFAULT_FUDGE},
}
DEFAULT_N_MAX = 1 << 30
DEFAULT_CONE_N_MAX = 1 << 24
"""The cone criteria's default budget: they keep every value (mcqcl.cone)."""
DEFAULT_REPLICATIONS = 16
DEFAULT_ALPHA = 0.01


@dataclass(frozen=True)
class Stage:
    """One stage of an integration: samples used so far (all replications), the
    estimate and the half-width the criterion claims at that point."""

    n: int
    estimate: float
    bound: float


@dataclass(frozen=True)
class IntegrationResult:
    """What :func:`integrate` returns.

    estimate: the integral; bound: the half-width the criterion claims at confidence
    1 - alpha; n: samples used (all replications); seconds: wall time of the call
    (device passes and host work; the first call for a kernel variant also builds it);
    criterion; stopped_by: ``tolerance`` (the criterion judged the tolerance met) or
    ``n_max`` (the budget ran out: ``bound`` is what was reached, possibly above the
    tolerance); tolerance: max(abs_tol, rel_tol |estimate|) at the end; history: the
    stages; exact: the integrand's known value (NaN if none).
    """

    estimate: float
    bound: float
    n: int
    seconds: float
    criterion: str
    stopped_by: str
    tolerance: float
    history: tuple[Stage, ...]
    alpha: float
    exact: float = math.nan

    @property
    def error(self) -> float:
        """estimate - exact (NaN without a known value)."""
        return self.estimate - self.exact


def combined_tolerance(abs_tol: float, rel_tol: float, value: float) -> float:
    """QMCPy's combined rule ("EITHER"): the looser of the two, max(abs_tol, rel_tol |value|)."""
    return max(abs_tol, rel_tol * abs(value))


# ---- the point stream ---------------------------------------------------------------
def _dd_sum(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """x + y for double-double rows (rows, 2): the engine's tree addition (one level of
    :func:`mcqcl.engine.tree_levels`), so a doubling equals the pass's own tree node."""
    return engine.tree_levels(np.stack([x, y], axis=1))[-1][:, 0]


def _dd_value(pairs: np.ndarray) -> np.ndarray:
    hi = pairs[..., 0]
    return np.where(np.isinf(hi), hi, hi + pairs[..., 1])


class PointStream:
    """Sums of an integrand over a sampler's point stream, per trial, extended without
    recomputation.

    The engine sums blocks of 4096 consecutive indices and adds blocks in a fixed binary
    tree (:mod:`mcqcl.engine`). An aligned slice, blocks [k 2^q, (k + 1) 2^q), is a node
    of that tree and :func:`mcqcl.engine.run_blocks` computes it alone. So:

    - :meth:`prefix` (N a power of two): [0, N) for N <= 4096 comes from block 0's prefix
      record (block 0 is computed once, with 4096 points); for N > 4096 the sum over
      [0, 2N) is the tree node over [0, N) plus the slice over blocks [N/4096, 2N/4096),
      ``run_blocks(n_total=2N, block_first=N/4096, log2_blocks=log2(N/4096))``, added
      with the tree's own double-double addition. The sums equal those of one pass to the
      final N bit for bit, and doubling N costs only the N new samples.
    - :meth:`whole` (any N): one pass over [0, N).
    - :meth:`span` (a block-aligned start, any end): the blocks in between as a few aligned
      slices (a dyadic decomposition), added left to right; :meth:`fresh` starts it at
      an aligned block so it is one slice: the independent second stage of iid MC.

    ``samples`` counts the points the device evaluated.
    """

    def __init__(self, dev, sampler: str, randomize: str, f: Integrand, D: int,
                 trials: int, seed: int, **geometry):
        self.dev, self.sampler, self.randomize, self.f, self.D = dev, sampler, randomize, f, D
        self.trials, self.seed, self.geometry = trials, seed, geometry
        self.samples = 0
        self._head = None                     # block 0 of a pass of BLOCK points
        self._powers: dict[int, np.ndarray] = {}   # N >= BLOCK -> dd rows

    def _slice(self, n_total: int, block_first: int = 0, log2_blocks=None):
        s = engine.run_blocks(self.dev, self.sampler, self.randomize, self.f, self.D,
                              n_total, self.trials, self.seed, block_first=block_first,
                              log2_blocks=log2_blocks, **self.geometry)
        first = block_first * BLOCK
        size = (1 << s.log2_blocks) * BLOCK
        self.samples += max(0, min(n_total, first + size) - first)
        return s

    def sums(self, pairs: np.ndarray) -> np.ndarray:
        """Double-double rows -> float sums, (trials,) or (trials, channels)."""
        v = _dd_value(pairs)
        K = self.f.channels
        return v.reshape(self.trials, K) if K > 1 else v

    def prefix(self, n: int) -> np.ndarray:
        """The sums over [0, n), n a power of two, as double-double rows."""
        if n & (n - 1) or n < 1:
            raise ValueError(f"prefix needs a power of two, got {n}")
        if n < BLOCK:
            if self._head is None:
                self.prefix(BLOCK)
            return self._head.prefix[:, n.bit_length() - 1]
        if n not in self._powers:
            below = [m for m in self._powers if m < n]
            if below:   # continue: double from the longest sum there is
                m = max(below)
                while m < n:
                    q = (m // BLOCK).bit_length() - 1
                    right = self._slice(2 * m, m // BLOCK, q).root
                    self._powers[2 * m] = _dd_sum(self._powers[m], right)
                    m *= 2
            else:   # nothing to continue from: one pass, whose tree gives the nodes below
                whole = self._slice(n)
                for p, node in enumerate(whole.edge):
                    self._powers.setdefault(BLOCK << p, node)
                if self._head is None:
                    self._head = whole   # block 0's prefix record, the same in any pass
        return self._powers[n]

    def whole(self, n: int) -> np.ndarray:
        """The sums over [0, n), any n >= 1: one pass."""
        return self._slice(n).root

    def fresh(self, block_after: int, n: int) -> tuple[np.ndarray, int]:
        """The sums over n new points starting at the first block >= block_after that
        is aligned to the n points' own block count rounded up to a power of two: one
        aligned slice, so one launch set (iid points: the blocks skipped are never
        evaluated). Returns (sums, the block after the last one used)."""
        q = max(0, (engine.pass_blocks(n) - 1).bit_length())
        lo = -(-block_after // (1 << q)) << q
        return self.span(lo, lo * BLOCK + n), engine.pass_blocks(lo * BLOCK + n)

    def span(self, block_lo: int, n_end: int) -> np.ndarray:
        """The sums over [block_lo * 4096, n_end): aligned slices of one pass of n_end."""
        nb = engine.pass_blocks(n_end)
        total = None
        lo = block_lo
        while lo < nb:
            need = (nb - lo - 1).bit_length()              # 2^need >= the blocks left
            tz = (lo & -lo).bit_length() - 1 if lo else need
            q = min(tz, need)
            root = self._slice(n_end, lo, q).root
            total = root if total is None else _dd_sum(total, root)
            lo += 1 << q
        return total


# ---- argument checks ----------------------------------------------------------------
def _tol(value, name: str) -> float:
    if value is None:
        return 0.0
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            math.isfinite(value) and value > 0):
        raise McqclValueError(f"{name}: expected a finite number > 0 (or None), "
                              f"got {value!r}")
    return float(value)


def _pos_int(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise McqclValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def _finite(values: np.ndarray, f: Integrand, n: int) -> None:
    if not np.all(np.isfinite(values)):
        raise McqclValueError(
            f"integrand {f.name!r}: a non-finite value (inf or NaN) in the sums of the "
            f"first {n} samples; integrate needs a finite integrand (is it singular at a "
            f"point the sampler hits, e.g. the origin, which unrandomized sequences "
            f"start with?)")


def with_square(f: Integrand) -> Integrand:
    """f composed to two channels, f and f^2 (the sample variance of iid MC)."""
    if f.channels != 1:
        raise McqclValueError(
            f"criterion: clt and mc_guaranteed need the sample variance of a one-channel "
            f"integrand; estimator {f.estimator!r} of {f.name!r} sums {f.channels} "
            f"channels; use criterion rqmc_t (replicated) instead")
    src = CSource()
    if f.code is not None:
        src.snippet(f.code)
    else:
        src.include(f.header)
    src.line("").define("MCQ_K", 2)
    src.comment("channels: f and f^2 (mcqcl/integrate.py: the sample variance)")
    src.function("MCQ_INLINE void mcq_integrand_channels(const mcq_real *x, "
                 "__global const double *prm, mcq_real *out)",
                 "const mcq_real v = mcq_integrand(x, prm);", "out[0] = v; out[1] = v * v;")
    return dataclasses.replace(f, code=src.text(), channels=2, finish=None)


def _mean_var(s: np.ndarray, n: int) -> tuple[float, float]:
    """Mean and sample variance (n - 1) from the sums of f and f^2 of one trial.

    The variance is S2/n - mean^2 rescaled: it loses about log10(mean^2 / var) of the
    ~16 digits the double-double sums carry, harmless for a stopping rule."""
    s1, s2 = float(s[0]), float(s[1])
    mean = s1 / n
    var = max(0.0, (s2 - s1 * mean) / (n - 1)) if n > 1 else math.inf
    return mean, var


# ---- Berry-Esseen / Chebyshev sample size (Hickernell, Jiang, Liu, Owen 2013) ---------
_BE_A, _BE_A1, _BE_A2 = 18.1139, 0.3328, 0.429   # the paper's Berry-Esseen constants


def _be_excess(sqrt_n: float, r: float, alpha: float, m3: float) -> float:
    """P(|error| > r sigma) bound from the non-uniform Berry-Esseen inequality, minus
    alpha / 2 (one tail): negative when sqrt_n samples suffice."""
    x = sqrt_n * r
    tail = 0.5 * math.erfc(x / math.sqrt(2.0))               # Phi(-x)
    return tail + min(_BE_A1 * (m3 + _BE_A2), _BE_A * m3 / (1.0 + x ** 3)) / sqrt_n \
        - alpha / 2.0


def guaranteed_n(r: float, alpha: float, kurtosis_max: float) -> int:
    """N_CB(r, alpha, kappa^(3/4)): the smaller of Chebyshev's ceil(1/(alpha r^2)) and
    the least n with the Berry-Esseen bound <= alpha (r = tolerance / sigma_up)."""
    from scipy import optimize   # deferred: scipy.optimize is slow to import

    m3 = kurtosis_max ** 0.75
    n_cheb = math.ceil(1.0 / (alpha * r * r))
    g = lambda log_sqrt_n: _be_excess(math.exp(log_sqrt_n), r, alpha, m3)  # noqa: E731
    hi = 2.0
    while g(hi) > 0 and hi < 40:
        hi += 4.0
    root = optimize.brentq(g, -30.0, hi, xtol=1e-12)
    n_be = math.ceil(math.exp(2 * root))
    return max(1, min(n_cheb, n_be))


def guaranteed_halfwidth(n: int, alpha: float, kurtosis_max: float) -> float:
    """The half-width / sigma_up that n samples guarantee at level 1 - alpha: the
    smaller of Chebyshev's 1/sqrt(n alpha) and the Berry-Esseen one."""
    from scipy import optimize

    m3 = kurtosis_max ** 0.75
    sq = math.sqrt(n)
    g = lambda r: _be_excess(sq, r, alpha, m3)  # noqa: E731
    hi = 1.0
    while g(hi) > 0:
        hi *= 2.0
        if hi > 1e12:
            return 1.0 / math.sqrt(n * alpha)
    return min(1.0 / math.sqrt(n * alpha), optimize.brentq(g, 0.0, hi, xtol=1e-14))


def kurtosis_bound(n_sigma: int, alpha_sigma: float, inflate: float) -> float:
    """kappa_max(n_sigma, alpha_sigma, C): the largest kurtosis for which C times the
    sample standard deviation of n_sigma samples bounds sigma with probability
    1 - alpha_sigma (Cantelli; Hickernell et al. 2013, eq. (9))."""
    return ((n_sigma - 3) / (n_sigma - 1)
            + alpha_sigma * n_sigma / (1 - alpha_sigma) * (1 - 1 / inflate ** 2) ** 2)


def pilot_for_kurtosis(kurtosis_max: float, alpha_sigma: float, inflate: float) -> int:
    """The least n_sigma whose :func:`kurtosis_bound` reaches kurtosis_max."""
    lo, hi = 4, 4
    while kurtosis_bound(hi, alpha_sigma, inflate) < kurtosis_max:
        hi *= 2
        if hi > 1 << 40:
            raise McqclValueError(f"kurtosis_max: {kurtosis_max} needs a pilot of more "
                                  f"than 2^40 samples at inflate {inflate}")
    while lo < hi:
        mid = (lo + hi) // 2
        if kurtosis_bound(mid, alpha_sigma, inflate) >= kurtosis_max:
            hi = mid
        else:
            lo = mid + 1
    return lo


# ---- the entry point ----------------------------------------------------------------
def _default_criterion(sampler: str) -> str:
    return "clt" if SAMPLERS[sampler].family == "mc" else "rqmc_t"


def _problem(integrand, d: int, device):
    """(device, resolved integrand, point dimension) of an integrand spec or name."""
    spec = {"name": integrand} if isinstance(integrand, str) else integrand
    dev = get_device(device)
    f = resolve_integrand(spec, d, device=dev)
    return dev, f, point_dim(spec, f, d)


def prepare_programs(integrand, sampler: str, *, d: int, criterion: str | None = None,
                     randomize: str = "none", device=None,
                     lanes: int = engine.DEFAULT_LANES) -> float:
    """Build and first-launch the programs :func:`integrate` runs for this criterion
    (the integrand's, the integrand-and-square variant of clt and mc_guaranteed, the
    value pass of the cone criteria), so that a later call's ``seconds`` holds no
    compile. Returns the seconds it took. The tolerance study calls it before the first
    run of each cell and criterion, as the runner builds the cells' programs first."""
    t0 = time.perf_counter()
    criterion = check_criterion(criterion or _default_criterion(sampler), sampler,
                                randomize)
    dev, f, D = _problem(integrand, d, device)
    if criterion in CONE_CRITERIA:
        if f.channels == 1:   # (integrate refuses the others)
            engine.run_values(dev, sampler, randomize, f, D, 0, 1 << engine.LOG2_BLOCK, 1,
                              0, lanes=lanes)
    elif criterion == "rqmc_t":
        engine.prepare(dev, sampler, randomize, f, D, lanes=lanes)
    else:
        engine.prepare(dev, sampler, randomize, with_square(f), D, lanes=lanes)
    # and the modules a first call would import inside its seconds (0.1-0.3 s each)
    from scipy import special

    special.stdtrit(3, 0.975)   # (rqmc_t's t quantile; clt's normal one likewise)
    if criterion == "mc_guaranteed":
        from scipy import optimize  # noqa: F401
    return time.perf_counter() - t0


def integrate(integrand, sampler: str, *, d: int, abs_tol=None, rel_tol=None,
              criterion: str | None = None, randomize: str = "none", seed: int = 0,
              n_init: int | None = None, n_max: int | None = None,
              replications: int = DEFAULT_REPLICATIONS, alpha: float = DEFAULT_ALPHA,
              inflate: float | None = None, kurtosis_max: float | None = None,
              fudge: float | None = None, trial_first: int = 0, device=None,
              lanes: int = engine.DEFAULT_LANES,
              max_blocks_per_launch: int = 1 << 14) -> IntegrationResult:
    """Integrate to an absolute and/or relative tolerance.

    Parameters
    ----------
    integrand : str or dict
        As in :func:`mcqcl.estimate` (a family, an ``expr``, a domain or estimator).
    sampler, randomize : str
        An extensible sampler (random, halton, sobol, lattice) and its randomization.
    d : int
        Dimension of the integrand's domain.
    abs_tol, rel_tol : float, optional
        At least one, each finite and > 0. With both, the target is QMCPy's combined
        ("EITHER") rule, the looser of the two: max(abs_tol, rel_tol |I|).
    criterion : str
        ``clt`` (iid MC, CLT with an inflated pilot variance; QMCPy CubMCCLT),
        ``mc_guaranteed`` (iid MC, guaranteed for integrands of kurtosis <= kurtosis_max,
        Hickernell, Jiang, Liu & Owen 2013; QMCPy CubMCG) or ``rqmc_t``
        (``replications`` independent randomizations, a Student-t interval over their
        means, N per replication doubled until it holds; QMCPy CubQMCRepStudentT),
        ``fourier_cone`` (a shifted rank-1 lattice, its Fourier coefficients by FFT of
        the values; Jiménez Rugama & Hickernell 2016; QMCPy CubQMCLatticeG) or
        ``walsh_cone`` (a linearly randomized Sobol net, its Walsh coefficients by a fast
        Walsh transform; Hickernell & Jiménez Rugama 2016; QMCPy CubQMCNetG): the cone
        criteria, deterministic bounds for integrands in their cone of functions
        (:mod:`mcqcl.cone`). Default: ``clt`` for the ``random`` sampler, ``rqmc_t``
        otherwise.
    seed, trial_first : int
        The randomization: trials trial_first, trial_first + 1, ... of ``seed`` (clt
        and mc_guaranteed use one trial; rqmc_t one per replication). Independent runs
        take distinct seeds (or disjoint trial ranges).
    n_init : int, optional
        clt / mc_guaranteed: the pilot sample size (default 1024) and the least
        second-stage size; rqmc_t: the first N per replication, a power of two (256);
        the cone criteria: the first N, a power of two >= 256 (1024).
    n_max : int, optional
        The budget, samples over all replications (default 2^30; the cone criteria
        2^24, at most 2^25: they keep every value, about 48 bytes per sample at the
        last stage). Reaching it stops with ``stopped_by == "n_max"`` and the bound
        reached.
    replications : int
        rqmc_t's R >= 2 (default 16).
    alpha : float
        1 - the confidence level the bound claims (default 0.01, as QMCPy). The cone
        criteria claim their bound with certainty for integrands in the cone and ignore
        it (their result's ``alpha`` is 0).
    inflate : float, optional
        Variance inflation factor C >= 1 (clt, mc_guaranteed: 1.2; rqmc_t: 1).
    kurtosis_max : float, optional
        mc_guaranteed: the kurtosis bound of the cone of integrands it guarantees. None
        takes the one n_init implies (QMCPy's rule, kappa_max(n_init, alpha/2, C));
        given, the pilot grows to the least size whose bound reaches it.
    fudge : float, optional
        The cone criteria: C in the bound's factor C 2^-m (default 5, GAIL's and
        QMCPy's); a wider cone for a larger C.

    How stages continue the stream
    ------------------------------
    rqmc_t's N = n_init, 2 n_init, ... : the sum over [0, 2N) is the engine tree's node
    over [0, N) plus ``run_blocks(n_total=2N, block_first=N/4096,
    log2_blocks=log2(N/4096))`` (:class:`PointStream`), equal bit for bit to one pass of
    2N; below 4096 points, block 0 (4096 points, computed once) gives every power of two
    from its prefix record. clt and mc_guaranteed run the pilot over [0, n_sigma) and the
    second, independent stage over [b 4096, b 4096 + n_mu), b the first block after the
    pilot that is a multiple of 2^q, 2^q >= the stage's blocks: one aligned slice, one
    launch set (iid points: the blocks skipped are never evaluated).
    ``n`` counts the samples in the estimates; the device evaluates whole 4096-blocks,
    so a run below 4096 points per replication costs one block.

    Returns
    -------
    :class:`IntegrationResult`.
    """
    t0 = time.perf_counter()
    if sampler not in SAMPLERS:
        raise McqclValueError(f"sampler: unknown sampler {sampler!r}; choose one of "
                              f"{', '.join(SAMPLERS)}")
    s = SAMPLERS[sampler]
    s.check_randomize(randomize)
    a_tol, r_tol = _tol(abs_tol, "abs_tol"), _tol(rel_tol, "rel_tol")
    if not (a_tol or r_tol):
        raise McqclValueError("abs_tol, rel_tol: give at least one tolerance (a finite "
                              "number > 0)")
    if criterion is None:
        criterion = _default_criterion(sampler)
    criterion = check_criterion(criterion, sampler, randomize)
    if isinstance(alpha, bool) or not isinstance(alpha, numbers.Real) or not 0 < alpha < 1:
        raise McqclValueError(f"alpha: expected a number in (0, 1), got {alpha!r}")
    defaults = DEFAULTS[criterion]
    cone_kind = CONE_CRITERIA.get(criterion)
    if cone_kind is None:
        if fudge is not None:
            raise McqclValueError(f"fudge: applies to criteria fourier_cone and walsh_cone "
                                  f"only, not {criterion}")
        inflate = defaults["inflate"] if inflate is None else inflate
        if isinstance(inflate, bool) or not isinstance(inflate, numbers.Real) or not (
                math.isfinite(inflate) and inflate >= 1):
            raise McqclValueError(f"inflate: expected a finite number >= 1, got "
                                  f"{inflate!r}")
    else:
        if inflate is not None:
            raise McqclValueError(f"inflate: applies to criteria clt, mc_guaranteed and "
                                  f"rqmc_t; {criterion} takes fudge")
        fudge = defaults["fudge"] if fudge is None else fudge
        if isinstance(fudge, bool) or not isinstance(fudge, numbers.Real) or not (
                math.isfinite(fudge) and fudge > 0):
            raise McqclValueError(f"fudge: expected a finite number > 0, got {fudge!r}")
    n_init = _pos_int(defaults["n_init"] if n_init is None else n_init, "n_init", 2)
    if n_max is None:
        n_max = DEFAULT_CONE_N_MAX if cone_kind else DEFAULT_N_MAX
    n_max = _pos_int(n_max, "n_max", 1)
    if cone_kind:
        if n_init & (n_init - 1) or n_init < cone.MIN_N_INIT:
            raise McqclValueError(f"n_init: {criterion} doubles N from n_init, which must "
                                  f"be a power of two >= {cone.MIN_N_INIT} (its bound reads "
                                  f"the coefficients 2^(m-5) .. 2^(m-4)), got {n_init}")
        if n_max > cone.N_LIMIT:
            raise McqclValueError(
                f"n_max: {criterion} keeps every function value and its transform, about "
                f"{cone.BYTES_PER_SAMPLE} bytes per sample on the host at the last stage; "
                f"n_max {n_max} is above its limit {cone.N_LIMIT} (2^25, ~1.5 GiB); choose "
                f"n_max <= {cone.N_LIMIT}, or criterion rqmc_t (sums only)")
    R = _pos_int(replications, "replications", 2) if criterion == "rqmc_t" else 1
    if criterion == "rqmc_t" and n_init & (n_init - 1):
        raise McqclValueError(f"n_init: rqmc_t doubles N per replication from n_init, "
                              f"which must be a power of two (a net's and a lattice's "
                              f"balanced sizes), got {n_init}")
    if n_max < n_init * R:
        raise McqclValueError(f"n_max: must be at least n_init x replications = "
                              f"{n_init * R} samples, got {n_max}")
    if R == 1 and n_max < 2 * n_init and not cone_kind:
        raise McqclValueError(f"n_max: {criterion} takes a pilot of n_init samples and a "
                              f"second stage of at least n_init more, so n_max must be at "
                              f"least 2 n_init = {2 * n_init}, got {n_max}")
    if criterion == "mc_guaranteed":
        if kurtosis_max is not None and (isinstance(kurtosis_max, bool) or not isinstance(
                kurtosis_max, numbers.Real) or not (math.isfinite(kurtosis_max)
                                                     and kurtosis_max > 1)):
            raise McqclValueError(f"kurtosis_max: expected a finite number > 1, got "
                                  f"{kurtosis_max!r}")
    elif kurtosis_max is not None:
        raise McqclValueError(f"kurtosis_max: applies to criterion mc_guaranteed only, "
                              f"not {criterion}")
    d = _pos_int(d, "d", 1)
    seed = _pos_int(seed, "seed", 0)
    trial_first = _pos_int(trial_first, "trial_first", 0)
    dev, f, D = _problem(integrand, d, device)
    s.check_d(D)
    geometry = dict(lanes=lanes, max_blocks_per_launch=max_blocks_per_launch)
    if cone_kind:
        if f.channels != 1:
            raise McqclValueError(
                f"criterion: {criterion} transforms the values of a one-channel integrand; "
                f"estimator {f.estimator!r} of {f.name!r} sums {f.channels} channels; use "
                f"criterion rqmc_t (replicated) instead")
        values = cone.ValueStream(dev, sampler, randomize, f, D, seed, trial_first,
                                  lanes=lanes)

        def check(y, n):
            if not np.all(np.isfinite(y)):
                _finite(np.array([math.nan]), f, n)

        est, bound, n, stopped, hist = cone.run_cone(
            cone_kind, values.extend, lambda x: combined_tolerance(a_tol, r_tol, x),
            n_init, n_max, fudge, on_values=check)
        history = [Stage(*h) for h in hist]
        alpha = 0.0
    elif criterion == "rqmc_t":
        stream = PointStream(dev, sampler, randomize, f, D, R, seed, **geometry)
        stream.geometry["trial_first"] = trial_first
        est, bound, n, stopped, history = _rqmc_t(stream, f, a_tol, r_tol, n_init, n_max,
                                                  R, alpha, inflate)
    else:
        f2 = with_square(f)
        stream = PointStream(dev, sampler, randomize, f2, D, 1, seed, **geometry)
        stream.geometry["trial_first"] = trial_first
        run = _clt if criterion == "clt" else _mc_guaranteed
        est, bound, n, stopped, history = run(stream, f, a_tol, r_tol, n_init, n_max,
                                              alpha, inflate, kurtosis_max)
    return IntegrationResult(float(est), float(bound), int(n), time.perf_counter() - t0,
                             criterion, stopped, combined_tolerance(a_tol, r_tol, est),
                             tuple(history), float(alpha), float(f.exact))


def _two_stage(stream: PointStream, f: Integrand, n_sigma: int, n_mu_of, n_max: int):
    """Pilot over [0, n_sigma), then n_mu = n_mu_of(mean0, sigma0) samples after the
    pilot's last block (capped by n_max). Returns (pilot mean, pilot sigma, mean, sigma,
    n_mu, capped)."""
    s0 = stream.sums(stream.whole(n_sigma))[0]
    _finite(s0, f, n_sigma)
    mean0, var0 = _mean_var(s0, n_sigma)
    n_mu, extra = n_mu_of(mean0, math.sqrt(var0))
    capped = n_sigma + n_mu > n_max
    if capped:
        n_mu = n_max - n_sigma
    s1 = stream.sums(stream.fresh(engine.pass_blocks(n_sigma), n_mu)[0])[0]
    _finite(s1, f, n_sigma + n_mu)
    mean, var = _mean_var(s1, n_mu)
    return mean0, math.sqrt(var0), mean, math.sqrt(var), n_mu, capped, extra


def _clt(stream, f, a_tol, r_tol, n_init, n_max, alpha, inflate, _kurt):
    """CubMCCLT: n_mu = max(n_init, ceil((z C sigma0 / tol)^2)), tol from the pilot mean;
    the bound z C sigma / sqrt(n_mu) from the second stage's own sample deviation."""
    z = NormalDist().inv_cdf(1 - alpha / 2)

    def n_mu_of(mean0, sig0):
        tol = combined_tolerance(a_tol, r_tol, mean0)
        return max(n_init, math.ceil((z * inflate * sig0 / tol) ** 2)), None

    mean0, sig0, mean, sig, n_mu, capped, _ = _two_stage(stream, f, n_init, n_mu_of, n_max)
    bound = z * inflate * sig / math.sqrt(n_mu)
    history = [Stage(n_init, mean0, z * inflate * sig0 / math.sqrt(n_init)),
               Stage(n_init + n_mu, mean, bound)]
    return mean, bound, n_init + n_mu, "n_max" if capped else "tolerance", history


def _mc_guaranteed(stream, f, a_tol, r_tol, n_init, n_max, alpha, inflate, kurtosis_max):
    """CubMCG: a pilot of n_sigma samples bounds sigma by C s with probability
    1 - alpha/2 for kurtosis <= kappa_max. Absolute tolerance: the second stage takes
    N_CB(tol / (C s), alpha_mu, kappa_max^(3/4)) samples. With a relative tolerance:
    the iteration of :func:`_mc_guaranteed_relative`."""
    alpha_sigma = alpha / 2
    alpha_mu = 1 - (1 - alpha) / (1 - alpha_sigma)
    if kurtosis_max is None:
        n_sigma = n_init
        kurtosis_max = kurtosis_bound(n_sigma, alpha_sigma, inflate)
    else:
        n_sigma = max(n_init, pilot_for_kurtosis(kurtosis_max, alpha_sigma, inflate))
    if n_sigma + n_init > n_max:
        raise McqclValueError(f"n_max: the pilot for kurtosis_max {kurtosis_max:g} needs "
                              f"{n_sigma} samples; n_max = {n_max} leaves less than n_init "
                              f"= {n_init} for the second stage")
    if r_tol:
        return _mc_guaranteed_relative(stream, f, a_tol, r_tol, n_init, n_sigma, n_max,
                                       alpha, alpha_sigma, inflate, kurtosis_max)

    def n_mu_of(mean0, sig0):
        sigma_up = inflate * sig0
        if sigma_up == 0:
            return n_init, sigma_up
        return guaranteed_n(a_tol / sigma_up, alpha_mu, kurtosis_max), sigma_up

    mean0, sig0, mean, _sig, n_mu, capped, sigma_up = _two_stage(
        stream, f, n_sigma, n_mu_of, n_max)
    bound = sigma_up * guaranteed_halfwidth(n_mu, alpha_mu, kurtosis_max)
    history = [Stage(n_sigma, mean0, math.nan), Stage(n_sigma + n_mu, mean, bound)]
    return mean, bound, n_sigma + n_mu, "n_max" if capped else "tolerance", history


def _mc_guaranteed_relative(stream, f, a_tol, r_tol, n_init, n_sigma, n_max, alpha,
                            alpha_sigma, inflate, kurtosis_max):
    """The relative (combined) tolerance of CubMCG / GAIL's meanMC_g: after the pilot,
    batches of new samples with shrinking half-widths eps_i at uncertainties
    alpha_i = (alpha - alpha_sigma) / (1 - alpha_sigma) 2^-i (so they sum to less than
    it), until the interval mean +- eps_i satisfies (tol(lo) + tol(hi)) / 2 >= eps_i;
    each batch's mean comes from its own samples, the estimate is shifted by
    (tol(lo) - tol(hi)) / 2. QMCPy 2.4 writes 2^+i in this step (its alpha_i then grows
    past 1 after a few iterations); mcqcl follows the union bound."""
    s0 = stream.sums(stream.whole(n_sigma))[0]
    _finite(s0, f, n_sigma)
    mean0, var0 = _mean_var(s0, n_sigma)
    sigma_up = inflate * math.sqrt(var0)
    history = [Stage(n_sigma, mean0, math.nan)]
    base = (alpha - alpha_sigma) / (1 - alpha_sigma)
    tau = 1
    hw = sigma_up * guaranteed_halfwidth(n_init, base / 2, kurtosis_max)
    n, used = n_init, n_sigma
    block = engine.pass_blocks(n_sigma)
    while True:
        n = min(n, n_max - used)
        pairs, block = stream.fresh(block, n)
        s1 = stream.sums(pairs)[0]
        used += n
        _finite(s1, f, used)
        mean = float(s1[0]) / n
        lb = combined_tolerance(a_tol, r_tol, mean - hw)
        ub = combined_tolerance(a_tol, r_tol, mean + hw)
        if (lb + ub) / 2 >= hw:
            est = mean + (lb - ub) / 2
            history.append(Stage(used, est, hw))
            return est, hw, used, "tolerance", history
        history.append(Stage(used, mean, hw))
        if used >= n_max:
            return mean, hw, used, "n_max", history
        hw = min(hw / 2, max(a_tol, 0.95 * r_tol * abs(mean)))
        tau += 1
        n = (n_init if sigma_up == 0 else
             guaranteed_n(hw / sigma_up, base * 2.0 ** -tau, kurtosis_max))


def _rqmc_t(stream, f, a_tol, r_tol, n_init, n_max, R, alpha, inflate):
    """CubQMCRepStudentT: R replicate means at N per replication, half-width
    t_{R-1, 1-alpha/2} C s / sqrt(R); stop when the interval [lo, hi] satisfies
    hi - lo <= tol(lo) + tol(hi) (QMCPy's rule, tol(x) = max(abs_tol, rel_tol |x|)),
    estimate the midpoint shifted by (tol(lo) - tol(hi)) / 2; otherwise double N."""
    # scipy.stats.t.ppf is scipy.special.stdtrit, bit for bit (tests/test_analysis.py):
    # without importing scipy.stats (~1 s, which the first call's seconds used to hold)
    from scipy import special

    t_star = float(special.stdtrit(R - 1, 1 - alpha / 2))
    n = n_init
    history = []
    while True:
        sums = stream.sums(stream.prefix(n))
        _finite(sums, f, n * R)
        means = np.asarray(f.estimates(sums, n), dtype=np.float64)
        mean = float(means.mean())
        hw = t_star * inflate * float(means.std(ddof=1)) / math.sqrt(R)
        lo, hi = mean - hw, mean + hw
        tl, th = combined_tolerance(a_tol, r_tol, lo), combined_tolerance(a_tol, r_tol, hi)
        est = 0.5 * (lo + hi + tl - th)
        history.append(Stage(n * R, est, hw))
        if hi - lo <= tl + th:
            return est, hw, n * R, "tolerance", history
        if 2 * n * R > n_max:
            return est, hw, n * R, "n_max", history
        n *= 2
