"""The Koksma–Hlawka bound |Q_N - I| <= V_HK(f) D*_N(P) for the Genz families that are
products of one-dimensional functions, beside the measured error.

Hardy–Krause variation (anchored at 1, the variation that pairs with the star
discrepancy D* of boxes anchored at 0; Niederreiter 1992, Theorem 2.11):

    V_HK(f) = sum over nonempty u of V_Vitali(f restricted to the face x_j = 1, j not in u).

For f(x) = prod_j g_j(x_j), every alternating difference over a box factorizes,
Delta f = prod_{j in u} Delta_j g_j * prod_{j not in u} g_j(1), so the sum over a grid
partition is prod_j sum_i |Delta_j g_j| * prod |g_j(1)|, whose supremum is
prod_{j in u} V(g_j) prod_{j not in u} |g_j(1)| (Owen 2005, "Multidimensional variation
for quasi-Monte Carlo", Sec. 9), and summing over u,

    V_HK(f) = prod_j (V(g_j) + |g_j(1)|) - prod_j |g_j(1)|.

Each g_j here is monotone on [0, u_j] and on [u_j, 1] (the Genz Gaussian, continuous and
product peak; the discontinuous family's jump at u_j), so V(g_j) = |g(u) - g(0)| +
|g(u+) - g(u)| + |g(1) - g(u+)|. The oscillatory and corner-peak families are not
products and are refused.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .errors import McqclError

__all__ = ["PRODUCT_FAMILIES", "factors", "hardy_krause_variation", "koksma_hlawka",
           "koksma_hlawka_bound", "star_discrepancy_upper", "star_discrepancy_bound"]

PRODUCT_FAMILIES = ("genz_gaussian", "genz_continuous", "genz_product_peak",
                    "genz_discontinuous")


def _params(name: str, d: int, a, u):
    from .catalog import genz

    if name not in PRODUCT_FAMILIES:
        raise McqclError(f"integrand: {name!r} has no closed-form Hardy–Krause variation "
                         f"here; choose one of {', '.join(PRODUCT_FAMILIES)}")
    if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 1:
        raise McqclError(f"d: expected an integer >= 1, got {d!r}")
    try:
        return genz.broadcast_params(name, int(d), a, u)
    except ValueError as exc:
        raise McqclError(str(exc)) from None


def _factor(name: str, a: float, u: float, x: float) -> float:
    """g_j(x) of the product ``name`` (the discontinuous family's e^(a x) without its cut)."""
    if name == "genz_gaussian":
        return float(np.exp(-a * a * (x - u) ** 2))
    if name == "genz_continuous":
        return float(np.exp(-a * abs(x - u)))
    if name == "genz_product_peak":
        return 1.0 / (a ** -2 + (x - u) ** 2)
    return float(np.exp(a * x))


def factors(name: str, d: int, a=None, u=None) -> list[tuple[float, float]]:
    """Per dimension j: (V(g_j), |g_j(1)|), the variation on [0, 1] of the one-dimensional
    factor g_j of the product ``name`` and its value at the anchor 1."""
    a, u = _params(name, d, a, u)
    out = []
    for j in range(int(d)):
        aj, uj = float(a[j]), float(u[j])
        g0, gu, g1 = (_factor(name, aj, uj, x) for x in (0.0, uj, 1.0))
        if name == "genz_discontinuous" and j < 2 and uj < 1.0:
            # e^(a x) on [0, u], 0 beyond: |e^(a u) - 1| and the jump e^(a u) down to 0
            out.append((abs(gu - g0) + abs(gu), 0.0))
        else:
            out.append((abs(gu - g0) + abs(g1 - gu), abs(g1)))
    return out


def hardy_krause_variation(name: str, d: int, a=None, u=None) -> float:
    """V_HK of the Genz product family ``name`` in dimension ``d`` with parameters ``a``,
    ``u`` (as :func:`mcqcl.catalog.genz.broadcast_params`): prod_j (V(g_j) + |g_j(1)|) -
    prod_j |g_j(1)| (module docstring)."""
    f = factors(name, d, a, u)
    return float(np.prod([v + e for v, e in f]) - np.prod([e for _, e in f]))


def koksma_hlawka_bound(points, name: str, *, a=None, u=None,
                        max_cells: int = 1 << 24) -> tuple[float, str]:
    """(V_HK(f) D*(points), kind) for the Genz product family ``name`` on a point set
    (n, d): ``kind`` is ``"exact"`` when D* is (then the value bounds |Q_N - I| of the
    equal-weight rule), ``"lower_bound"`` when :func:`mcqcl.quality.star_discrepancy`
    could only bound D* from below (then the product bounds nothing)."""
    from .quality import star_discrepancy, unit_points

    x = unit_points(points)
    var = hardy_krause_variation(name, x.shape[1], a, u)
    star, kind = star_discrepancy(x, max_cells=max_cells)
    return var * star, kind


def koksma_hlawka(name: str, d: int, sampler: str, ns, *, a=None, u=None,
                  randomize: str = "none", trials: int = 1, seed: int = 0,
                  star_trials: int | None = None, max_cells: int = 1 << 24,
                  device=None) -> pd.DataFrame:
    """The Koksma–Hlawka bound beside the measured error, per N.

    For every N in ``ns`` and trial t (``mcqcl.points(sampler, N, d, randomize=...,
    seed=seed, trial=t)``): the error Q_N - I of the equal-weight rule on those points
    (the Genz integrand evaluated by :func:`mcqcl.catalog.genz.evaluate`, I from
    :func:`mcqcl.catalog.genz.exact`), and for the first ``star_trials`` trials (default all) the
    star discrepancy by :func:`mcqcl.quality.star_discrepancy` (exact while the critical
    grid has at most ``max_cells`` cells, else a *lower bound*, and then V_HK D* is no
    bound at all: ``star_kind`` says which).

    Returns
    -------
    pandas.DataFrame
        ``integrand, d, sampler, randomize, n, trials, variation, star`` (mean D* over
        the star trials), ``star_kind`` (``exact``, or ``lower_bound`` if any was one),
        ``bound`` (V_HK times ``star``), ``abs_error`` (|error| of trial 0), ``rmse`` (over
        all trials), ``max_abs_error``, ``holds`` (|error_t| <= V_HK D*_t for every star
        trial, with a relative slack of 1e-12 for rounding; NA where a D* was a lower
        bound) and ``ratio`` (bound over rmse).
    """
    from .catalog import genz
    from .api import points
    from .quality import star_discrepancy

    pa, pu = _params(name, d, a, u)
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise McqclError(f"trials: expected an integer >= 1, got {trials!r}")
    star_trials = trials if star_trials is None else star_trials
    if isinstance(star_trials, bool) or not isinstance(star_trials, int) or \
            not 1 <= star_trials <= trials:
        raise McqclError(f"star_trials: expected an integer in 1 .. trials ({trials}), "
                         f"got {star_trials!r}")
    exact = genz.exact(name, pa, pu)
    var = hardy_krause_variation(name, d, a, u)
    rows = []
    for n in ns:
        errors, stars, kinds, holds = [], [], [], []
        for t in range(trials):
            x = points(sampler, int(n), int(d), randomize=randomize, seed=seed, trial=t,
                       device=device)
            err = float(np.mean(genz.evaluate(name, x, pa, pu)) - exact)
            errors.append(err)
            if t < star_trials:
                value, kind = star_discrepancy(x, max_cells=max_cells)
                stars.append(value)
                kinds.append(kind)
                holds.append(abs(err) <= var * value * (1 + 1e-12) + 1e-15)
        errors = np.asarray(errors)
        exact_star = all(k == "exact" for k in kinds)
        star = float(np.mean(stars))
        rmse = float(np.sqrt(np.mean(errors ** 2)))
        rows.append({"integrand": name, "d": int(d), "sampler": sampler,
                     "randomize": randomize, "n": int(n), "trials": trials,
                     "variation": var, "star": star,
                     "star_kind": "exact" if exact_star else "lower_bound",
                     "bound": var * star, "abs_error": abs(float(errors[0])), "rmse": rmse,
                     "max_abs_error": float(np.max(np.abs(errors))),
                     "holds": bool(all(holds)) if exact_star else pd.NA,
                     "ratio": var * star / rmse if rmse > 0 else np.inf})
    return pd.DataFrame(rows)


def star_discrepancy_upper(points, k: int) -> float:
    """An upper bound on the star discrepancy from a grid of k cells per axis (a
    delta-cover): every box [0, y) lies between the boxes [0, a) and [0, b] at the
    lower and upper corners of y's grid cell, so

        A([0, y))/n - vol([0, y)) <= A([0, b])/n - vol([0, a)),
        vol([0, y)) - A([0, y))/n <= vol([0, b)) - A([0, a))/n,

    and the maximum of the right-hand sides over the k^d cells bounds D* from above
    (Thiemard 2001, "An algorithm to compute bounds for the star discrepancy", J.
    Complexity 17; here with a uniform grid). It exceeds D* by at most about 2 d / k.
    O(n d + k^d) time and memory by cumulative counts."""
    from .quality import unit_points

    x = unit_points(points)
    n, d = x.shape
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise McqclError(f"k: expected an integer >= 1, got {k!r}")
    shape = (k + 1,) * d
    # closed boxes [0, i/k]: x_j <= i_j / k  <=>  ceil(x_j k) <= i_j. Rounding of x k
    # may only err to the safe side: a point counted in a closed box it is just outside
    # (the 1e-12 guard) or left out of an open box it is just inside makes the bound
    # larger, never smaller (fl is monotone and i is exact).
    closed = np.maximum(np.minimum(np.ceil(x * k - 1e-12 * k).astype(np.int64), k), 0)
    # open boxes [0, i/k): x_j < i_j / k  <=>  floor(x_j k) + 1 <= i_j
    opened = np.minimum(np.floor(x * k).astype(np.int64) + 1, k + 1)

    def cumulative(idx):
        inside = np.all(idx <= k, axis=1)
        flat = np.ravel_multi_index(tuple(idx[inside].T), shape)
        h = np.bincount(flat, minlength=(k + 1) ** d).astype(np.int32).reshape(shape)
        for j in range(d):
            np.cumsum(h, axis=j, out=h)
        return h

    c_closed, c_open = cumulative(closed), cumulative(opened)
    g = np.arange(k + 1) / k
    vol = g
    for _ in range(d - 1):
        vol = np.multiply.outer(vol, g)
    lo = (slice(0, k),) * d
    hi = (slice(1, k + 1),) * d
    over = c_closed[hi] / n - vol[lo]
    under = vol[hi] - c_open[lo] / n
    return float(max(over.max(), under.max(), 0.0))


def star_discrepancy_bound(points, *, max_cells: int = 1 << 24,
                           bound_cells: int = 1 << 21) -> tuple[float, str]:
    """D* exactly (``"exact"``, :func:`mcqcl.quality.star_discrepancy`) while the critical
    grid has at most ``max_cells`` cells, else the grid upper bound of
    :func:`star_discrepancy_upper` with the most cells per axis that ``bound_cells``
    allows (``"upper_bound"``): a value that is never below D*, so V_HK times it is
    still a Koksma–Hlawka bound (a looser one: the grid adds up to ~2 d / k)."""
    from .quality import star_discrepancy, unit_points

    x = unit_points(points)
    d = x.shape[1]
    cells = math.prod(len(np.unique(x[:, j])) + 1 for j in range(d))
    if d == 1 or cells <= max_cells:
        return star_discrepancy(x, max_cells=max_cells)[0], "exact"
    k = max(1, int(math.floor(bound_cells ** (1.0 / d) + 1e-9)) - 1)
    return star_discrepancy_upper(x, k), "upper_bound"
