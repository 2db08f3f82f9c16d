"""One-dimensional quadrature rules on [0, 1]: nodes, weights and orders.

The tensor-product kernel (``kernels/samplers/sampler_tensor.h``) takes a rule's 1-D nodes and
weights from here and forms the s-dimensional product on the device. Weights sum to one
(the volume of [0, 1]). Gauss–Legendre nodes come from Newton's method on the
three-term recurrence, started from Tricomi's asymptotic approximation, accurate to a
few ulp for n up to several thousand.

References
----------
P. J. Davis and P. Rabinowitz, *Methods of Numerical Integration*, 2nd ed., 1984.
G. H. Golub and J. H. Welsch, "Calculation of Gauss quadrature rules", Math. Comp. 23
(1969) — the eigenvalue alternative to the Newton iteration used here.
L. N. Trefethen, "Is Gauss quadrature better than Clenshaw–Curtis?", SIAM Rev. 50 (2008).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Rule:
    """A family of 1-D rules indexed by a size parameter m (panels, or nodes for Gauss).

    order: the algebraic convergence order r for smooth f (error O(h^r), h = 1/m), or
        None for spectral rules (Gauss, Clenshaw–Curtis: geometric on analytic f).
    degree: polynomial degree integrated exactly (of one panel for composite rules).
    nodes_for(m): nodes per dimension for size m; valid(m): whether m is allowed.
    """

    name: str
    order: int | None
    degree: Callable[[int], int]
    nodes_for: Callable[[int], int]
    valid: Callable[[int], bool]
    make: Callable[[int], tuple[np.ndarray, np.ndarray]]
    description: str
    min_m: int = 1
    max_nodes: int | None = None

    def sizes(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        if not self.valid(m):
            raise ValueError(f"{self.name}: size {m} is not allowed")
        if self.max_nodes is not None and self.nodes_for(m) > self.max_nodes:
            raise ValueError(f"{self.name}: at most {self.max_nodes} nodes per axis "
                             f"(asked for {self.nodes_for(m)}); a spectral rule reaches "
                             "rounding long before")
        return _sizes(self, m)

    def nearest(self, n: int, d: int) -> tuple[int, int]:
        """The size m whose tensor grid nodes_for(m)^d is nearest n in log scale."""
        target = math.log(max(n, 1)) / d
        # nodes_for is increasing: bisect for the first m with log(nodes) >= target,
        # then compare the valid sizes around it (validity repeats with period <= 4).
        lo, hi = self.min_m, self.min_m
        while math.log(self.nodes_for(hi)) < target:
            hi *= 2
        while lo < hi:
            mid = (lo + hi) // 2
            if math.log(self.nodes_for(mid)) < target:
                lo = mid + 1
            else:
                hi = mid
        best = None
        for m in range(max(self.min_m, lo - 8), lo + 9):
            if self.valid(m):
                dist = abs(math.log(self.nodes_for(m)) - target)
                if best is None or dist < best[0] - 1e-12:
                    best = (dist, m)
        m = best[1]
        if self.max_nodes is not None and self.nodes_for(m) > self.max_nodes:
            raise ValueError(f"{self.name}: N = {n} in d = {d} needs {self.nodes_for(m)} "
                             f"nodes per axis; at most {self.max_nodes} are offered "
                             "(a spectral rule reaches rounding long before)")
        return m, self.nodes_for(m) ** d


@functools.lru_cache(maxsize=512)
def _sizes(rule: Rule, m: int) -> tuple[np.ndarray, np.ndarray]:
    """A rule's nodes and weights at size m, made once (planning asks for the same sizes
    again for every cell and N; a 1000-node Gauss rule takes ~0.1 s, a composite rule's
    weights ~0.02 s), read-only so that no caller can change the shared arrays."""
    x, w = rule.make(m)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def _newton_cotes(weights_panel: list[float], panel_nodes: int):
    """Composite closed Newton–Cotes with panels of (panel_nodes - 1) intervals."""
    base = np.array(weights_panel, dtype=np.float64)
    base = base / base.sum()
    q = panel_nodes - 1

    def make(m: int):
        panels = m // q
        x = np.arange(m + 1, dtype=np.float64) / m
        # Panel p adds base / panels at nodes p q .. p q + q: a shared node (p q, 0 < p <
        # panels) gets the last weight of one panel plus the first of the next, each
        # other node one panel's weight (the sums a loop over the panels forms).
        bp = base / panels
        w = np.empty(m + 1)
        w[:m].reshape(panels, q)[:] = bp[:q]
        w[m] = bp[q]
        w[q:m:q] += bp[q]
        return x, w

    return make


def _midpoint(m: int):
    return (np.arange(m, dtype=np.float64) + 0.5) / m, np.full(m, 1.0 / m)


# ---- double-double helpers (arrays): the Legendre recurrence near x = +-1 loses ~n
# ulps in double, which left the endpoint weights of n = 1000 wrong by ~1e-9 relative.
def _two_sum(a, b):
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _split(a):
    c = 134217729.0 * a
    hi = c - (c - a)
    return hi, a - hi


def _two_prod(a, b):
    p = a * b
    ah, al = _split(a)
    bh, bl = _split(b)
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def _norm(s, e):
    hi = s + e
    return hi, e - (hi - s)


def _dd_add(ah, al, bh, bl):
    s, e = _two_sum(ah, bh)
    return _norm(s, e + (al + bl))


def _dd_mul(ah, al, bh, bl):
    p, e = _two_prod(ah, bh)
    return _norm(p, e + (ah * bl + al * bh))


def _dd_scale(ah, al, c: float):
    p, e = _two_prod(ah, np.full_like(ah, c))
    return _norm(p, e + al * c)


def _dd_div(ah, al, c: float):
    q = ah / c
    p, e = _two_prod(q, np.full_like(q, c))
    return _norm(q, (ah - p - e + al) / c)


def _legendre_dd(xh, xl, n: int):
    """P_n and P_{n-1} at x = xh + xl, in double-double."""
    p0h, p0l = np.ones_like(xh), np.zeros_like(xh)
    p1h, p1l = xh.copy(), xl.copy()
    for j in range(2, n + 1):
        th, tl = _dd_mul(xh, xl, p1h, p1l)
        th, tl = _dd_scale(th, tl, 2 * j - 1)
        uh, ul = _dd_scale(p0h, p0l, -(j - 1))
        th, tl = _dd_add(th, tl, uh, ul)
        p0h, p0l, (p1h, p1l) = p1h, p1l, _dd_div(th, tl, j)
    if n == 1:
        p0h, p0l = np.ones_like(xh), np.zeros_like(xh)
    return (p1h, p1l), (p0h, p0l)


@functools.lru_cache(maxsize=64)
def gauss_legendre_unit(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n-point Gauss–Legendre nodes and weights on [-1, 1] (ascending nodes).

    Newton's method on the three-term recurrence evaluated in double-double, started
    from Tricomi's approximation of the roots; weights 2 / ((1 - x^2) P_n'(x)^2) from
    the double-double root. Nodes and weights are correct to about one ulp.
    """
    if n < 1:
        raise ValueError("gauss_legendre: n must be >= 1")
    k = np.arange(1, n + 1, dtype=np.float64)
    theta = np.pi * (4 * k - 1) / (4 * n + 2)
    xh = np.cos(theta) * (1 - (n - 1) / (8.0 * n**3))
    xl = np.zeros_like(xh)
    half = n // 2 + n % 2  # the positive half (and 0); the rest by symmetry
    xh, xl = xh[:half], xl[:half]
    for _ in range(100):
        (pnh, pnl), (pmh, pml) = _legendre_dd(xh, xl, n)
        one_m_x2 = (1.0 - xh) * (1.0 + xh) - 2.0 * xh * xl
        dp = n * (pmh - xh * pnh) / one_m_x2  # P_n'(x)
        step = (pnh + pnl) / dp
        xh, xl = _dd_add(xh, xl, -step, np.zeros_like(step))
        if np.max(np.abs(step)) < 1e-30:  # converged to double-double resolution
            break
    (pnh, pnl), (pmh, pml) = _legendre_dd(xh, xl, n)
    # 1 - x^2 and P_n' in double-double: the endpoint weights need both.
    ah, al = _dd_add(np.ones_like(xh), np.zeros_like(xh), -xh, -xl)
    bh, bl = _dd_add(np.ones_like(xh), np.zeros_like(xh), xh, xl)
    omh, oml = _dd_mul(ah, al, bh, bl)
    xph, xpl = _dd_mul(xh, xl, pnh, pnl)
    dh, dl = _dd_add(pmh, pml, -xph, -xpl)
    dh, dl = _dd_scale(dh, dl, float(n))
    # w = 2 (1 - x^2) / (n (P_{n-1} - x P_n))^2
    w = 2.0 * (omh + oml) / (dh * dh * (1.0 + 2.0 * dl / dh))
    x = xh + xl
    if n % 2:
        x[-1] = 0.0
        x = np.concatenate([-x[:-1], x[::-1]])
        w = np.concatenate([w[:-1], w[::-1]])
    else:
        x = np.concatenate([-x, x[::-1]])
        w = np.concatenate([w, w[::-1]])
    return x, w


def _gauss(n: int):
    t, w = gauss_legendre_unit(n)
    return 0.5 * (t + 1.0), 0.5 * w


MAX_SPECTRAL_NODES = 2049
"""Gauss–Legendre and Clenshaw–Curtis nodes per axis are O(n^2) to build here and reach
rounding error on smooth integrands with a few dozen nodes; larger requests are refused."""

GAUSS_PANEL = 3  # nodes per panel of composite Gauss (order 2 * 3 = 6)


def _composite_gauss(m: int):
    t, w = gauss_legendre_unit(GAUSS_PANEL)
    left = np.arange(m, dtype=np.float64)[:, None] / m
    x = (left + (0.5 * (t + 1.0))[None, :] / m).ravel()
    return x, np.tile(0.5 * w / m, m)


def _clenshaw_curtis(m: int):
    """(m + 1)-point Clenshaw–Curtis on [0, 1], weights by the explicit cosine sum."""
    if m == 1:
        return np.array([0.0, 1.0]), np.array([0.5, 0.5])
    theta = np.pi * np.arange(m + 1) / m
    x = 0.5 * (1.0 - np.cos(theta))
    j = np.arange(1, m // 2 + 1)
    b = np.where(2 * j == m, 1.0, 2.0) / (4.0 * j * j - 1.0)
    s = np.cos(2.0 * np.outer(theta, j)) @ b
    c = np.where((np.arange(m + 1) == 0) | (np.arange(m + 1) == m), 1.0, 2.0)
    w = c / m * (1.0 - s)
    return x, 0.5 * w


RULES: dict[str, Rule] = {r.name: r for r in [
    Rule("midpoint", 2, lambda m: 1, lambda m: m, lambda m: m >= 1, _midpoint,
         "composite midpoint, m panels"),
    Rule("trapezoid", 2, lambda m: 1, lambda m: m + 1, lambda m: m >= 1,
         _newton_cotes([1, 1], 2), "composite trapezoid, m panels"),
    Rule("simpson", 4, lambda m: 3, lambda m: m + 1, lambda m: m >= 2 and m % 2 == 0,
         _newton_cotes([1, 4, 1], 3), "composite Simpson, m panels (m even)", min_m=2),
    Rule("boole", 6, lambda m: 5, lambda m: m + 1, lambda m: m >= 4 and m % 4 == 0,
         _newton_cotes([7, 32, 12, 32, 7], 5), "composite Boole, m panels (m a multiple of 4)",
         min_m=4),
    Rule("gauss_legendre", None, lambda m: 2 * m - 1, lambda m: m, lambda m: m >= 1, _gauss,
         "Gauss–Legendre, m nodes (exact to degree 2m-1)", max_nodes=MAX_SPECTRAL_NODES),
    Rule("composite_gauss", 2 * GAUSS_PANEL, lambda m: 2 * GAUSS_PANEL - 1,
         lambda m: GAUSS_PANEL * m, lambda m: m >= 1, _composite_gauss,
         f"composite Gauss–Legendre, m panels of {GAUSS_PANEL} nodes"),
    Rule("clenshaw_curtis", None, lambda m: m if m % 2 else m + 1, lambda m: m + 1,
         lambda m: m >= 1, _clenshaw_curtis, "Clenshaw–Curtis, m + 1 nodes (nested)",
         max_nodes=MAX_SPECTRAL_NODES),
]}
