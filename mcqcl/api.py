"""The public Python API: :func:`points` and :func:`estimate`.

Both validate their arguments against the registry (errors name the argument and the
allowed values), resolve the device, and call the engine.
"""
from __future__ import annotations

import numbers

import numpy as np
import pandas as pd

from . import engine
from .device import get_device
from .errors import McqclError
from .integrands import resolve_integrand
from .registry import SAMPLERS, Design

TRIAL_COLUMNS = ["sampler", "randomize", "integrand", "d", "n", "n_requested", "trial",
                 "estimate", "exact", "error", "seconds", "estimator", "exact_kind",
                 "exact_se", "acceptance_rate"]


def _sampler(name: str):
    if name not in SAMPLERS:
        raise McqclError(f"sampler: unknown sampler {name!r}; choose one of {', '.join(SAMPLERS)}")
    return SAMPLERS[name]


def _int(value, what: str, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise McqclError(f"{what}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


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
    s.check_randomize(randomize)
    n = _int(n, "n")
    d = _int(d, "d")
    start = _int(start, "start")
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
                                  trial=_int(trial, "trial"), start=start, set_n=n,
                                  strata_k=design.k if design else 0,
                                  design_table=design.table if design else None)


def estimate(integrand, sampler: str, *, d: int, n, trials: int = 1, randomize: str = "none",
             seed: int = 0, device=None, estimator=None, lanes: int = engine.DEFAULT_LANES,
             max_blocks_per_launch: int = 1 << 14, local_size: int | None = 1,
             progress=None) -> pd.DataFrame:
    """Per-trial estimates of an integral at every N of a ladder.

    Parameters
    ----------
    integrand : str or dict
        A family with parameters, e.g. ``{"name": "genz_gaussian", "a": 5.0, "u": 0.5}``,
        or an expression ``{"expr": "1.0 + cos(2*M_PI*x[0]) * x[1]", "exact": 1.0}``
        (mcqcl's expression language, ``docs/expressions.md``; ``exact`` may be an
        expression in ``d`` or a mapping from d; a bad expression raises
        :class:`mcqcl.expr.ExpressionError` before any device work), optionally on
        another ``domain`` (``{"expr": "x[2]", "domain": "hemisphere",
        "exact": math.pi}``: the integral of cos(theta) over the hemisphere in solid
        angle; see :data:`mcqcl.estimators.DOMAINS`). Raw OpenCL C (trusted code) goes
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
        N to the nearest k^d and report both, ``n`` and ``n_requested``).
    trials : int
        Independent randomizations (trial t uses the randomization of (seed, t)).
    randomize, seed : str, int
        As in :func:`points`.
    estimator : str or dict, optional
        How points become samples (:mod:`mcqcl.estimators`): ``"mc"`` (default),
        ``{"type": "is", "warp": "cosine_hemisphere"}``, ``{"type": "mis", "strategies":
        [...], "heuristic": "power"}``, ``{"type": "control_variate", "g": {"expr": ...,
        "exact": ...}, "coefficient": "optimal"}``, ``"antithetic"``. Overrides an
        ``estimator`` key of the integrand spec.
    lanes, max_blocks_per_launch, local_size :
        Launch geometry; results are bit-identical whatever their values.
    progress : callable, optional
        Called after each device launch with the number of samples (points x trials) it
        evaluated, e.g. ``tqdm.update``; the results do not depend on it.

    Returns
    -------
    pandas.DataFrame with one row per N and trial and the columns ``sampler, randomize,
    integrand, d, n, n_requested, trial, estimate, exact, error, seconds, estimator,
    exact_kind, exact_se, acceptance_rate``: ``exact_kind`` is ``exact`` (analytic) or
    ``estimated`` (a long reference run, e.g. a scene without a closed form; ``exact_se``
    its standard error, 0 for an analytic value); ``acceptance_rate`` the accepted /
    drawn candidates of an ``is`` estimator with a rejection warp (NaN otherwise).
    ``seconds`` is the fused pass time attributed to the estimate: pass time x N / N_pass
    / trials.
    """
    s = _sampler(sampler)
    s.check_randomize(randomize)
    d = _int(d, "d", 1)
    trials = _int(trials, "trials", 1)
    ns = [n] if isinstance(n, numbers.Integral) else list(n)
    if not ns:
        raise McqclError("n: expected at least one sample size")
    ns = [_int(v, "n", 1) for v in ns]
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

    used, passes = plan_passes(s, ns, D)
    wanted = {u.n for u in used.values()}
    results: dict[int, tuple[np.ndarray, float]] = {}
    geometry = dict(lanes=lanes, max_blocks_per_launch=max_blocks_per_launch,
                    local_size=local_size)
    for _, design in passes:
        n_pass = design.n
        res = engine.run_pass(dev, sampler, randomize, f, D, n_pass, trials, seed,
                              strata_k=design.k, design_table=design.table,
                              report_powers=s.extensible, progress=progress, **geometry)
        for n_got, sums in res.sums.items():
            if n_got in wanted and n_got not in results:
                results[n_got] = (f.estimates(sums, n_got),
                                  res.seconds * n_got / n_pass / trials,
                                  f.extras(sums, n_got))
    return trial_rows(sampler, randomize, f, d, ns, {r: u.n for r, u in used.items()},
                      results, trials)


def plan_passes(s, ns, D: int) -> tuple[dict[int, Design], list[tuple[int, Design]]]:
    """Requested N -> the design used, and the fused passes that give them all, as
    (a requested N, its design), largest first: a pass of an extensible sampler also
    reports every power of two below its N, so those need no pass of their own."""
    used = {req: s.design(req, D) if s.grid else Design(0, req, req) for req in ns}
    todo = sorted({u.n for u in used.values()})
    passes = []
    while todo:
        n_pass = todo[-1]
        passes.append(next((r, u) for r, u in used.items() if u.n == n_pass))
        todo = [n for n in todo[:-1] if not (s.extensible and n & (n - 1) == 0)]
    return used, passes


def point_dim(spec, f, d: int) -> int:
    """The sampler's dimension for integrand ``f`` at domain dimension d (checked)."""
    domain = spec.get("domain", "cube") if isinstance(spec, dict) else "cube"
    if domain != "cube":
        from .estimators import DOMAINS

        dom = DOMAINS[domain]
        if d != dom.uniforms:
            raise McqclError(f"d: the {domain} domain has dimension {dom.uniforms}, got {d}")
    return f.dim if f.dim is not None else d


def trial_rows(sampler: str, randomize: str, f, d: int, ns, used: dict[int, int],
               results: dict[int, tuple[np.ndarray, float]], trials: int) -> pd.DataFrame:
    """The rows of :func:`estimate` from per-N estimates: ``used`` maps each requested N
    to the N of its design, ``results`` each N used to (estimates per trial, seconds) or
    (estimates, seconds, diagnostic columns)."""
    rows = []
    nan = np.full(trials, np.nan)
    for req in ns:
        n_used = used[req]
        est, sec, *extra = results[n_used]
        acc = (extra[0] if extra else {}).get("acceptance_rate", nan)
        for t in range(trials):
            rows.append((sampler, randomize, f.name, d, n_used, req, t, est[t], f.exact,
                         est[t] - f.exact, sec, f.estimator, f.exact_kind,
                         float(getattr(f, "exact_se", 0.0)), acc[t]))
    return pd.DataFrame(rows, columns=TRIAL_COLUMNS)
