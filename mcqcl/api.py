"""The public Python API: :func:`points` and :func:`estimate`.

Both validate their arguments against the registry (errors name the argument and the
allowed values), resolve the device, and call the engine.
"""
from __future__ import annotations

import math
import numbers
import warnings

import numpy as np
import pandas as pd

from . import engine, limits
from .catalog import metropolis
from .results import schema as results_schema
from .device import get_device
from .errors import McqclError, McqclTypeError, McqclValueError, SingularWarning, short
from .catalog.integrands import resolve_integrand
from .catalog.registry import SAMPLERS, Design, design_for, plan_passes  # noqa: F401 (api.plan_passes)
from .catalog.metropolis import COLUMNS as CHAIN_COLUMNS
from .catalog.weights import COLUMNS as WEIGHT_COLUMNS

TRIAL_COLUMNS = results_schema.ESTIMATE_COLUMNS
"""The columns of :func:`estimate`'s frame (:mod:`mcqcl.results.schema`)."""

STANDALONE_ALL_N = 1 << 8
"""Every N up to this of a one-pass ladder (below the pass's N) is timed by a stand-alone
run of that N (median of 3): there a run's fixed cost (launch, read-back, the host's block
tree, thread wake-ups) outweighs the per-sample cost that pro-rata charging (pass time x
N / N_max) sees."""

STANDALONE_MAX_N = 1 << 12
"""Above :data:`STANDALONE_ALL_N`, the one N nearest this (one summation block: up to it a
trial's whole run is one lane) is timed by one stand-alone run; the N between timed N are
interpolated log-log, never below pro rata."""


INDEX_LIMIT = 1 << 64
"""Point indices, seeds and starts are 64-bit unsigned in the kernels."""
MAX_D = 21201
"""The widest point set (mcqcl.study.config.MAX_D)."""


def _sampler(name: str):
    if not isinstance(name, str):
        raise McqclTypeError(f"sampler: expected a sampler name (str), got "
                             f"{type(name).__name__}")
    if name not in SAMPLERS:
        raise McqclValueError(f"sampler: unknown sampler {short(name)}; choose one of "
                              f"{', '.join(SAMPLERS)}")
    return SAMPLERS[name]


def _int(value, what: str, minimum: int = 0, below: int | None = None) -> int:
    """``value`` as an int in [minimum, below): McqclTypeError for a bool, float, str or
    None, McqclValueError out of range; both name the argument."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise McqclTypeError(f"{what}: expected an integer, got {type(value).__name__} "
                             f"{short(value)}")
    if value < minimum or (below is not None and value >= below):
        upper = "" if below is None else f" and < {_power(below)}"
        raise McqclValueError(f"{what}: expected an integer >= {minimum}{upper}, got "
                              f"{short(value)}")
    return int(value)


def _power(x: int) -> str:
    return f"2^{x.bit_length() - 1}" if x > 1 << 20 and x & (x - 1) == 0 else str(x)


def _randomize(randomize) -> str:
    if not isinstance(randomize, str):
        raise McqclTypeError(f"randomize: expected a randomization name (str), got "
                             f"{type(randomize).__name__}")
    return randomize


def _geometry(lanes, max_blocks_per_launch, local_size) -> dict:
    lanes = _int(lanes, "lanes", 1, 65)
    if lanes & (lanes - 1):
        raise McqclValueError(f"lanes: expected a power of two from 1 to 64, got {lanes}")
    blocks = _int(max_blocks_per_launch, "max_blocks_per_launch", 1, (1 << 30) + 1)
    if blocks & (blocks - 1):
        raise McqclValueError(f"max_blocks_per_launch: expected a power of two, got {blocks}")
    if local_size is not None:
        local_size = _int(local_size, "local_size", 1, 1 << 16)
    return dict(lanes=lanes, max_blocks_per_launch=blocks, local_size=local_size)


def points(sampler: str, n: int, d: int, *, randomize: str = "none", seed: int = 0,
           trial: int = 0, start: int = 0, device=None) -> np.ndarray:
    """Points ``start .. start + n - 1`` of a sampler in [0, 1)^d.

    Parameters
    ----------
    sampler : str
        A sampler name (``mcqcl list``): random, jittered, latin_hypercube, multi_jittered,
        halton, hammersley, sobol, lattice, or a quadrature rule.
    n, d : int
        Number of points and dimension.
    randomize : str
        The sampler's randomization (``none`` gives the deterministic set; unscrambled
        Sobol and Halton equal scipy.stats.qmc's points bit for bit).
    seed, trial : int
        The randomization of trial ``trial`` of a study seeded with ``seed``: the same
        numbers the estimator uses.
    start : int
        Index of the first point (64-bit). For a fixed-size design (jittered,
        latin_hypercube, multi_jittered, hammersley, quadrature rules) the n points are the
        whole design and start must be 0; jittered and the rules need n = k^d.
    device : str, pyopencl.Context, pyopencl.CommandQueue or mcqcl Device, optional
        Defaults to MCQCL_DEVICE or PoCL's CPU device.

    Returns
    -------
    numpy.ndarray of shape (n, d), float64, every value in [0, 1).
    """
    s = _sampler(sampler)
    s.check_randomize(_randomize(randomize))
    n = _int(n, "n")
    d = _int(d, "d", 0)
    start = _int(start, "start", 0, INDEX_LIMIT)
    seed = _int(seed, "seed", 0, INDEX_LIMIT)
    trial = _int(trial, "trial", 0, 1 << 32)
    if start + n > INDEX_LIMIT:
        raise McqclValueError(f"start: start + n = {start + n} passes 2^64, the last point "
                              "index; lower start or n")
    need = 2 * 8 * n * d
    if need > limits.DEFAULT_MAX_MEMORY:
        raise McqclValueError(f"n: {n} points x d = {d} need {limits.gib(need)} of memory, "
                              f"above the limit of {limits.gib(limits.DEFAULT_MAX_MEMORY)}; "
                              "ask for fewer points at a time (start= continues a sequence)")
    if d > 0:
        s.check_d(d)
    design = None
    if s.grid and n > 0:
        design = s.design(n, max(d, 1))
        if design.n != n:
            raise McqclError(f"n: {sampler} needs n = k^d with start 0 (d={d}); "
                             f"the nearest design has n = {design.n} (k = {design.k})")
        if start != 0:
            raise McqclError(f"start: {sampler} is a point set of fixed size n; "
                             f"its points are asked for from start 0, got {start}")
    return engine.generate_points(get_device(device), sampler, randomize, n, d, seed=seed,
                                  trial=trial, start=start, set_n=n,
                                  strata_k=design.k if design else 0,
                                  design_table=design.table if design else None)


def estimate(integrand, sampler: str, *, d: int, n, trials: int = 1, randomize: str = "none",
             seed: int = 0, device=None, estimator=None, lanes: int = engine.DEFAULT_LANES,
             max_blocks_per_launch: int = 1 << 14, local_size: int | None = 1,
             progress=None, time_small_n: bool = True,
             allow_larger_n: bool = False, max_memory: int | None = None) -> pd.DataFrame:
    """Per-trial estimates of an integral at every N of a ladder.

    Parameters
    ----------
    integrand : str or dict
        A family with parameters, e.g. ``{"name": "genz_gaussian", "a": 5.0, "u": 0.5}``,
        or an expression ``{"expr": "1.0 + cos(2*M_PI*x[0]) * x[1]", "exact": 1.0}``
        (mcqcl's expression language, ``docs/expressions.md``; ``exact`` may be an
        expression in ``d`` or a mapping from d; a bad expression raises
        :class:`mcqcl.catalog.expr.ExpressionError` before any device work), optionally on
        another ``domain`` (``{"expr": "x[2]", "domain": "hemisphere",
        "exact": math.pi}``: the integral of cos(theta) over the hemisphere in solid
        angle; see :data:`mcqcl.catalog.estimators.DOMAINS`). Raw OpenCL C (trusted code) goes
        under ``{"opencl": "...", "exact": ...}`` instead of ``expr``.
    sampler : str
        A sampler name (``mcqcl list``).
    d : int
        Dimension of the integrand's domain (the cube's d; 2 for the disk, hemisphere
        and sphere, 1 for the half line). The sampler's points have the dimension the
        estimator needs (e.g. 2 d for multi-sample MIS of two strategies).
    n : int or list of int
        Sample sizes. Extensible samplers (random, halton, sobol, lattice) compute every N
        in one pass to max(N) when the N are powers of two (other N cost a pass each);
        fixed-size designs run one pass per N (jittered and the quadrature rules map each
        N to the nearest k^d not above max(N), see ``allow_larger_n``, and report both,
        ``n`` and ``n_requested``).
    trials : int
        Independent randomizations (trial t uses the randomization of (seed, t)).
    randomize, seed : str, int
        As in :func:`points`.
    estimator : str or dict, optional
        How points become samples (:mod:`mcqcl.catalog.estimators`): ``"mc"`` (default),
        ``{"type": "is", "warp": "cosine_hemisphere"}``, ``{"type": "mis", "strategies":
        [...], "heuristic": "power"}``, ``{"type": "control_variate", "g": {"expr": ...,
        "exact": ...}, "coefficient": "optimal"}``, ``"antithetic"``. Overrides an
        ``estimator`` key of the integrand spec.
    lanes, max_blocks_per_launch, local_size :
        Launch geometry; results are bit-identical whatever their values.
    progress : callable, optional
        Called after each device launch with the number of samples (points x trials) it
        evaluated, e.g. ``tqdm.update``; the results do not depend on it.
    allow_larger_n : bool
        Let a fixed-size design take the nearest k^d even above max(n) (by default the
        largest design not above it; a sampler whose smallest design is above max(n)
        is refused).
    time_small_n : bool
        Time the small N of a one-pass ladder by stand-alone runs (every N up to 2^8 and
        the one nearest 2^12, :data:`STANDALONE_ALL_N`, :data:`STANDALONE_MAX_N`; the
        estimates still come from the one pass), so that ``seconds`` is what a run of
        that N costs; False charges pro rata (cheaper, but small N then look almost
        free).
    max_memory : int, optional
        Host bytes a pass may need (default :data:`mcqcl.limits.DEFAULT_MAX_MEMORY`): a
        larger n x trials is refused before anything is allocated.

    Raises
    ------
    McqclTypeError, McqclValueError
        An argument of the wrong type or out of range (the message names it).

    Returns
    -------
    pandas.DataFrame with one row per N and trial and the columns ``sampler, randomize,
    integrand, d, n, n_requested, trial, estimate, exact, error, seconds, estimator,
    exact_kind, exact_se, acceptance_rate``: ``exact_kind`` is ``exact`` (analytic) or
    ``estimated`` (a long reference run, e.g. a scene without a closed form; ``exact_se``
    its standard error, 0 for an analytic value); ``acceptance_rate`` the accepted /
    drawn candidates of an ``is`` estimator with a rejection warp (NaN otherwise);
    ``build_seconds`` what building and first-launching the program cost (once per
    process and program; never part of ``seconds``).
    ``seconds`` is the device time of one trial's estimate at N, builds excluded: the
    pass's time / trials at the pass's own N; at a smaller N of a one-pass ladder, a
    stand-alone run's where one was timed (see ``time_small_n``), else log-log
    interpolation between the timed N around it, never below the pass's time x N /
    N_pass / trials (pro rata, the cost above the largest timed N).

    Warns :class:`mcqcl.SingularWarning` when an estimate is not finite (an integrand
    singular at a node the points hit, e.g. the origin, point 0 of an unrandomized net).
    """
    s = _sampler(sampler)
    s.check_randomize(_randomize(randomize))
    d = _int(d, "d", 1)
    if d > MAX_D:  # before the integrand's per-dimension parameters are built
        raise McqclValueError(f"d: mcqcl supports d <= {MAX_D}, got {d}")
    trials = _int(trials, "trials", 1, 1 << 32)
    seed = _int(seed, "seed", 0, INDEX_LIMIT)
    geometry = _geometry(lanes, max_blocks_per_launch, local_size)
    if isinstance(n, (numbers.Integral, bool)):
        ns = [n]
    elif isinstance(n, (list, tuple, range, np.ndarray)):
        ns = list(n)
    else:
        raise McqclTypeError(f"n: expected an integer or a list of integers, got "
                             f"{type(n).__name__}")
    if not ns:
        raise McqclValueError("n: expected at least one sample size")
    ns = [_int(v, "n", 1, INDEX_LIMIT) for v in ns]
    spec = {"name": integrand} if isinstance(integrand, str) else integrand
    if estimator is not None:
        if not isinstance(spec, dict):
            raise McqclError(f"integrand: expected a name or a mapping, got {spec!r}")
        spec = dict(spec, estimator=estimator)
    dev = get_device(device)
    f = resolve_integrand(spec, d, device=dev)
    if trials < f.min_trials:
        raise McqclError(f"trials: estimator {f.estimator} needs at least {f.min_trials} "
                         f"trials, got {trials}")
    D = point_dim(spec, f, d)
    s.check_d(D)
    if D > MAX_D:
        raise McqclValueError(f"d: points of dimension {D}; mcqcl supports up to {MAX_D}")
    used, passes = plan_passes(s, ns, D, None if allow_larger_n else max(ns))
    wanted = {u.n for u in used.values()}
    for _, design in passes:  # before anything is allocated
        limits.check_pass_memory(design.n, trials, f.channels, len(ns) * trials,
                                 "n, trials", max_memory,
                                 per_sample=metropolis.trace_host_bytes(spec.get("estimator")))
    build = engine.prepare(dev, sampler, randomize, f, D, lanes=lanes, local_size=local_size)
    results: dict[int, tuple[np.ndarray, float]] = {}
    for _, design in passes:
        n_pass = design.n
        res = engine.run_pass(dev, sampler, randomize, f, D, n_pass, trials, seed,
                              strata_k=design.k, design_table=design.table,
                              report_powers=s.extensible, progress=progress,
                              tail_ns=wanted, **geometry)
        mine = sorted(n for n in res.sums if n in wanted and n not in results)
        per_trial = res.seconds / trials
        timed = {n_pass: per_trial}
        if time_small_n:
            # Extra timing runs, not planned work: the progress bar does not count them.
            for n_got in standalone_points([n for n in mine if n < n_pass]):
                timed[n_got] = standalone_seconds(
                    dev, sampler, randomize, f, D, n_got, trials, seed, geometry,
                    repeats=3 if n_got <= STANDALONE_ALL_N else 1) / trials
        for n_got in mine:
            sec = timed.get(n_got)
            if sec is None:
                sec = max(per_trial * n_got / n_pass, loglog_between(timed, n_got))
            top = res.tails.get(n_got) if res.tails else None
            low = res.residuals.get(n_got) if res.residuals else None
            results[n_got] = (f.estimates(sums := res.sums[n_got], n_got, top, low), sec,
                              f.extras(sums, n_got, top))
    rows = trial_rows(sampler, randomize, f, d, ns, {r: u.n for r, u in used.items()},
                      results, trials, build_seconds=build)
    warn_singular(rows, f, sampler, randomize, D, dev, seed, geometry)
    if f.weight_diag:
        warn_weights(rows, stacklevel=2)
    return rows


def standalone_points(below: list[int]) -> list[int]:
    """The N of a one-pass ladder (those ``below`` the pass's N) timed stand-alone: all up
    to :data:`STANDALONE_ALL_N`, and the one nearest :data:`STANDALONE_MAX_N` (not above
    it)."""
    below = sorted(n for n in below if n <= STANDALONE_MAX_N)
    picks = {n for n in below if n <= STANDALONE_ALL_N}
    rest = [n for n in below if n > STANDALONE_ALL_N]
    if rest:
        picks.add(min(rest, key=lambda n: (abs(math.log2(n / STANDALONE_MAX_N)), n)))
    return sorted(picks)


def loglog_between(timed: dict[int, float], n: int) -> float:
    """Seconds at N = n interpolated log-log between the timed N around it (0 when n is
    outside them)."""
    xs = sorted(x for x in timed if timed[x] > 0)
    lo = [x for x in xs if x <= n]
    hi = [x for x in xs if x >= n]
    if not lo or not hi:
        return 0.0
    a, b = lo[-1], hi[0]
    if a == b:
        return timed[a]
    w = (math.log(n) - math.log(a)) / (math.log(b) - math.log(a))
    return math.exp((1 - w) * math.log(timed[a]) + w * math.log(timed[b]))


def standalone_seconds(dev, sampler: str, randomize: str, f, D: int, n: int, trials: int,
                       seed: int, geometry: dict, repeats: int = 3) -> float:
    """Median seconds of ``repeats`` stand-alone passes of N = n (an extensible sampler;
    the sums are discarded: the estimates come from the longer pass, bit-identical)."""
    times = [engine.run_pass(dev, sampler, randomize, f, D, n, trials, seed,
                             report_powers=False, **geometry).seconds
             for _ in range(repeats)]
    return float(np.median(times))


def warn_singular(rows: pd.DataFrame, f, sampler: str, randomize: str, D: int, dev,
                  seed: int, geometry: dict | None = None) -> None:
    """Warn (:class:`~mcqcl.errors.SingularWarning`) when estimates are not finite,
    naming the point: for a one-pass sampler, the sums at N = 1, 2, 4, ... of the first
    bad trial locate the first point whose value is not finite (exactly when it is point
    0, otherwise within a power-of-two range)."""
    bad = rows[~np.isfinite(rows["estimate"].to_numpy(dtype=float))]
    if bad.empty:
        return
    n_bad = int(bad["n"].min())
    trial = int(bad[bad["n"] == n_bad]["trial"].iloc[0])
    if f.chain is not None:
        warnings.warn(f"{f.name}: the chain average at N = {n_bad} (trial {trial}) with "
                      f"estimator {f.estimator} is not finite: the integrand is not finite "
                      f"at a state of the chain (where the target density is positive)",
                      SingularWarning, stacklevel=3)
        return
    where = ""
    if SAMPLERS[sampler].extensible and n_bad & (n_bad - 1) == 0:
        res = engine.run_pass(dev, sampler, randomize, f, D, n_bad, 1, seed,
                              trial_first=trial, **(geometry or {}))
        first = next((n for n in sorted(res.sums)
                      if not np.all(np.isfinite(res.sums[n]))), None)
        if first is not None:
            lo = first // 2          # the first bad point is in [lo, first)
            if first - lo == 1:      # N = 1 or 2: exactly that point
                x = points(sampler, first, D, randomize=randomize, seed=seed, trial=trial,
                           device=dev)[lo]
                shown = (f"{x[0]:.17g}" if D == 1 else
                         "(" + ", ".join(f"{v:.17g}" for v in x[:6]) +
                         (", ..." if D > 6 else "") + ")")
                where = f"point i = {lo} is x = {shown}"
            else:
                where = f"the first such point is one of i = {lo} .. {first - 1}"
    msg = (f"{f.name}: the estimate at N = {n_bad} (trial {trial}) with {sampler}/"
           f"{randomize} is not finite: singular at a node"
           + (f": {where}" if where else "") +
           ". Remedies: randomize the points (e.g. randomize: owen, lms or shift), or use "
           "an open rule that avoids the boundary (midpoint, gauss_legendre); mcqcl does "
           "not drop point 0 of a net (that would cost scrambled Sobol its rate).")
    warnings.warn(msg, SingularWarning, stacklevel=3)


def point_dim(spec, f, d: int) -> int:
    """The sampler's dimension for integrand ``f`` at domain dimension d (checked)."""
    domain = spec.get("domain", "cube") if isinstance(spec, dict) else "cube"
    if domain != "cube":
        from .catalog.estimators import DOMAINS

        dom = DOMAINS[domain]
        if d != dom.uniforms:
            raise McqclError(f"d: the {domain} domain has dimension {dom.uniforms}, got {d}")
    return f.dim if f.dim is not None else d


def trial_rows(sampler: str, randomize: str, f, d: int, ns, used: dict[int, int],
               results: dict[int, tuple[np.ndarray, float]], trials: int, *,
               build_seconds: float = float("nan")) -> pd.DataFrame:
    """The rows of :func:`estimate` from per-N estimates: ``used`` maps each requested N
    to the N of its design, ``results`` each N used to (estimates per trial, seconds) or
    (estimates, seconds, diagnostic columns). Built a column at a time (a dict per row
    was most of a study cell's host time after its passes): the frame
    :func:`mcqcl.results.schema.trial_row` rows give, value for value
    (tests/test_estimate.py)."""
    ns = list(ns)
    nan = np.full(trials, np.nan)
    blocks = {c: [] for c in ["n", "n_requested", "estimate", "seconds", "acceptance_rate"]
              + list(WEIGHT_COLUMNS + CHAIN_COLUMNS)}
    for req in ns:
        n_used = used[req]
        est, sec, *extra = results[n_used]
        extra = extra[0] if extra else {}
        blocks["n"].append(np.full(trials, n_used, dtype=np.int64))
        blocks["n_requested"].append(np.full(trials, req, dtype=np.int64))
        blocks["estimate"].append(np.asarray(est, dtype=np.float64)[:trials])
        blocks["seconds"].append(np.full(trials, sec, dtype=np.float64))
        for c in ("acceptance_rate",) + tuple(WEIGHT_COLUMNS + CHAIN_COLUMNS):
            blocks[c].append(np.asarray(extra.get(c, nan), dtype=np.float64)[:trials])
    rows = len(ns) * trials
    cat = {c: (np.concatenate(v) if v else np.zeros(0)) for c, v in blocks.items()}
    exact = float(f.exact) if f.exact is not None else np.nan
    given = dict(
        sampler=sampler, randomize=randomize, integrand=f.name, d=d,
        trial=np.tile(np.arange(trials, dtype=np.int64), len(ns)), exact=exact,
        error=cat["estimate"] - exact, estimator=f.estimator, exact_kind=f.exact_kind,
        exact_se=float(getattr(f, "exact_se", 0.0)), build_seconds=build_seconds, **cat)
    return results_schema.column_frame(given, rows, TRIAL_COLUMNS)


def warn_weights(df: pd.DataFrame, stacklevel: int = 2) -> None:
    """A :class:`mcqcl.WeightWarning` when most trials' k-hat at the largest N exceed
    0.7: the estimate of that estimator cannot be trusted."""
    import warnings

    from .errors import WeightWarning
    from .catalog.weights import ADVICE, KHAT_UNRELIABLE, unreliable

    top = df[df["n"] == df["n"].max()]
    if not unreliable(top["weight_khat"]):
        return
    k = float(np.nanmedian(top["weight_khat"]))
    ess = float(np.nanmedian(top["weight_ess"]))
    share = float(np.nanmedian(top["weight_max_share"]))
    warnings.warn(WeightWarning(
        f"estimator {df['estimator'].iloc[0]} on {df['integrand'].iloc[0]}: its importance "
        f"weights are unreliable at N = {int(top['n'].iloc[0])}: Pareto k-hat {k:.2f} > "
        f"{KHAT_UNRELIABLE} (median over {len(top)} trials; weight_ess {ess:.3g} of N, "
        f"the largest weight {share:.3g} of their sum). The proposal's tails are lighter "
        f"than the integrand's, so the variance is infinite or nearly so and the estimate "
        f"can be far off without looking it; {ADVICE}"), stacklevel=stacklevel + 1)
