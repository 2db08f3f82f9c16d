"""Host-side definitions of the six Genz test families on the unit cube.

This module has one responsibility: everything about the Genz (1984) test
integrands that lives on the host.  It provides

* parameter broadcasting and validation (:func:`broadcast_params`),
* closed-form exact integrals over ``[0, 1]^d`` (:func:`exact`), computed
  with care for cancellation, and
* a plain NumPy reference evaluation (:func:`evaluate`), which is the oracle
  the OpenCL kernels are tested against.

The six families, with difficulty parameters ``a`` and offsets ``u`` (both
vectors of length ``d``), are

============================  ===============================================
name                          integrand ``f(x)``
============================  ===============================================
``genz_oscillatory``          ``cos(2 pi u_1 + sum_j a_j x_j)``
``genz_product_peak``         ``prod_j 1 / (a_j^-2 + (x_j - u_j)^2)``
``genz_corner_peak``          ``(1 + sum_j a_j x_j)^-(d+1)``
``genz_gaussian``             ``exp(-sum_j a_j^2 (x_j - u_j)^2)``
``genz_continuous``           ``exp(-sum_j a_j |x_j - u_j|)``
``genz_discontinuous``        ``0`` if ``x_1 > u_1`` or (``d >= 2`` and
                              ``x_2 > u_2``), else ``exp(sum_j a_j x_j)``
============================  ===============================================

References
----------
.. [1] A. Genz, "Testing multidimensional integration routines", in
   *Tools, Methods and Languages for Scientific and Engineering Computation*,
   B. Ford, J. C. Rault and F. Thomasset (eds.), North-Holland, 1984,
   pp. 81-94.
.. [2] S. Surjanovic and D. Bingham, *Virtual Library of Simulation
   Experiments: Test Functions and Datasets* (Integration functions / Genz
   functions), Simon Fraser University, https://www.sfu.ca/~ssurjano/.
"""

from __future__ import annotations

import math
import warnings
from fractions import Fraction

import numpy as np

# scipy (integrate, special) is imported where an exact value needs it: importing it
# costs ~1 s, which every 'mcqcl' command (--help, list) paid through the registry.

__all__ = ["FAMILIES", "PARAMS", "SMOOTHNESS", "broadcast_params", "exact", "evaluate"]

FAMILIES = (
    "genz_oscillatory",
    "genz_product_peak",
    "genz_corner_peak",
    "genz_gaussian",
    "genz_continuous",
    "genz_discontinuous",
)

#: family -> smoothness class (theory: a kink caps a scrambled net at N^-1, a jump
#: costs a point set its bounded variation)
SMOOTHNESS = {name: "smooth" for name in FAMILIES} | {
    "genz_continuous": "kink", "genz_discontinuous": "discontinuous"}

PARAMS = {
    "a": "difficulty (scalar or per-dimension list), default 5.0",
    "u": "offset in [0,1] (scalar or per-dimension list), default 0.5",
}

_DEFAULT_A = 5.0
_DEFAULT_U = 0.5

#: Largest dimension for which the corner-peak integral is computed by exact
#: rational inclusion-exclusion (2^d terms); above it a 1-D quadrature is used.
_CORNER_PEAK_FRACTION_MAX_D = 12


def _check_name(name: str) -> None:
    if name not in FAMILIES:
        raise ValueError(
            f"unknown Genz family {name!r}; allowed names are: "
            + ", ".join(FAMILIES)
        )


def _describe(value) -> str:
    arr = np.asarray(value, dtype=object)
    if arr.ndim == 0:
        return f"scalar {value!r}"
    if arr.ndim == 1:
        return f"a list of length {arr.shape[0]}"
    return f"an array of shape {arr.shape}"


def _broadcast_one(pname: str, d: int, value, default: float) -> np.ndarray:
    if value is None:
        value = default
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"parameter {pname!r} must be a real scalar or a list of length "
            f"d={d}, got {value!r}"
        ) from exc
    if arr.ndim == 0:
        arr = np.full(d, float(arr), dtype=np.float64)
    elif arr.ndim != 1 or arr.shape[0] != d:
        raise ValueError(
            f"parameter {pname!r} must be a scalar or a list of length d={d}, "
            f"got {_describe(value)}"
        )
    else:
        arr = arr.astype(np.float64, copy=True)
    if not np.all(np.isfinite(arr)):
        raise ValueError(
            f"parameter {pname!r} must be finite (expected {d} finite "
            f"value(s)), got {arr.tolist()}"
        )
    return arr


def broadcast_params(name: str, d: int, a, u) -> tuple[np.ndarray, np.ndarray]:
    """Broadcast and validate the Genz parameters ``a`` and ``u``.

    Parameters
    ----------
    name : str
        Family name, one of :data:`FAMILIES`.
    d : int
        Dimension (``d >= 1``).
    a : float, sequence of float or None
        Difficulty parameter: a scalar (used for every dimension) or a
        sequence of length ``d``.  ``None`` means the default ``5.0``.
        Must be finite; for ``genz_product_peak`` every ``a_j > 0`` and for
        ``genz_corner_peak`` every ``a_j >= 0``.
    u : float, sequence of float or None
        Offset parameter in ``[0, 1]``: a scalar or a sequence of length
        ``d``.  ``None`` means the default ``0.5``.

    Returns
    -------
    a, u : ndarray
        Two new float64 arrays of shape ``(d,)``.

    Raises
    ------
    ValueError
        If ``name`` is not a known family, ``d`` is not a positive integer,
        a parameter list has the wrong length, a value is not finite, a value
        of ``u`` lies outside ``[0, 1]``, or ``a`` violates the family's sign
        constraint.  The message names the offending parameter.

    References
    ----------
    .. [1] A. Genz, "Testing multidimensional integration routines", 1984.
    .. [2] SFU Virtual Library of Simulation Experiments,
       https://www.sfu.ca/~ssurjano/integration.html
    """
    _check_name(name)
    if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 1:
        raise ValueError(f"dimension d must be a positive integer, got {d!r}")
    d = int(d)
    a_arr = _broadcast_one("a", d, a, _DEFAULT_A)
    u_arr = _broadcast_one("u", d, u, _DEFAULT_U)
    if np.any((u_arr < 0.0) | (u_arr > 1.0)):
        raise ValueError(
            f"parameter 'u' must lie in [0, 1] (expected {d} value(s) in "
            f"[0, 1]), got {u_arr.tolist()}"
        )
    if name == "genz_product_peak" and np.any(a_arr <= 0.0):
        raise ValueError(
            f"parameter 'a' must be > 0 for {name} (expected {d} positive "
            f"value(s)), got {a_arr.tolist()}"
        )
    if name == "genz_corner_peak" and np.any(a_arr < 0.0):
        raise ValueError(
            f"parameter 'a' must be >= 0 for {name} (expected {d} "
            f"non-negative value(s)), got {a_arr.tolist()}"
        )
    return a_arr, u_arr


# ---------------------------------------------------------------------------
# Corner peak helpers
# ---------------------------------------------------------------------------


def _corner_peak_fraction(a: np.ndarray) -> float:
    """Corner-peak integral by exact rational inclusion-exclusion.

    ``I = 1/(d! prod a_j) * sum_{v in {0,1}^d} (-1)^|v| / (1 + a.v)``.

    The float inputs are converted exactly to rationals (all denominators
    are powers of two), terms with equal denominators are merged, the sum is
    formed exactly with a balanced (pairwise) tree of unreduced fractions,
    and the result is rounded to float once (Python's ``int / int`` is
    correctly rounded).  Requires every ``a_j > 0``; cost ``O(2^d)``.
    """
    fr = [Fraction(float(x)) for x in np.asarray(a, dtype=np.float64)]
    d = len(fr)
    if d == 0 or any(f <= 0 for f in fr):
        raise ValueError("_corner_peak_fraction requires every a_j > 0")
    q = max(f.denominator for f in fr)  # common power-of-two denominator
    ints = [f.numerator * (q // f.denominator) for f in fr]  # a_j = A_j / q
    # 1 + a.v = P_v / q with P_v = q + A.v; collect signed counts per P_v.
    coeff: dict[int, int] = {q: 1}
    for aj in ints:
        new = dict(coeff)
        for p, c in coeff.items():
            key = p + aj
            new[key] = new.get(key, 0) - c
        coeff = new
    terms = [(c, p) for p, c in coeff.items() if c != 0]
    # Pairwise exact summation of c/p (no gcd reductions).
    while len(terms) > 1:
        nxt = []
        for i in range(0, len(terms) - 1, 2):
            n1, d1 = terms[i]
            n2, d2 = terms[i + 1]
            nxt.append((n1 * d2 + n2 * d1, d1 * d2))
        if len(terms) % 2:
            nxt.append(terms[-1])
        terms = nxt
    num, den = terms[0]
    # sum_v (-1)^|v| q / P_v = q * num/den ; divide by d! prod(A_j / q).
    num = num * q ** (d + 1)
    den = den * math.factorial(d) * math.prod(ints)
    return num / den


def _corner_peak_quad(a: np.ndarray) -> float:
    """Corner-peak integral via a one-dimensional integral representation.

    Using ``(1+s)^-(d+1) = (1/d!) int_0^inf t^d e^{-t(1+s)} dt`` and
    integrating over the cube,

    ``I = (1/d!) int_0^inf t^d e^{-t} prod_j phi(a_j t) dt``,
    ``phi(z) = (1 - e^{-z})/z = -expm1(-z)/z`` (``phi(0) = 1``).

    The integrand is a gamma(d+1) density damped by ``prod phi <= 1``; it is
    evaluated in log form (shifted by its undamped maximum at ``t = d``) and
    integrated with :func:`scipy.integrate.quad` on a geometric partition
    that resolves both the ``1/a_j`` scales and the bulk near ``t = d``.
    Works for any ``a_j >= 0`` and any ``d``.
    """
    a = np.asarray(a, dtype=np.float64)
    d = a.shape[0]
    if np.any(a < 0) or not np.all(np.isfinite(a)):
        raise ValueError("_corner_peak_quad requires finite a_j >= 0")
    pos = a[a > 0.0]
    fd = float(d)

    def integrand(t: float) -> float:
        # t^d e^{-t} / (d^d e^{-d}) * prod phi(a_j t), in log form.  Near the
        # peak t ~ d the log1p form keeps the absolute error ~ eps |t - d|.
        if t <= 0.0:
            return 0.0
        if t < 0.5 * fd:
            log_g = fd * math.log(t / fd) - (t - fd)
        else:
            log_g = fd * math.log1p((t - fd) / fd) - (t - fd)
        if pos.size:
            z = pos * t
            log_g += float(np.log(-np.expm1(-z) / z).sum())
        return math.exp(log_g)

    amax = float(pos.max()) if pos.size else 1.0
    t_lo = 1e-3 * min(1.0, 1.0 / amax)
    t_hi = d + 1.0 + 60.0 * math.sqrt(d + 1.0) + 60.0
    pts = [0.0]
    t = t_lo
    while t < t_hi:
        pts.append(t)
        t *= 2.0
    pts.append(t_hi)
    from scipy import integrate

    pieces = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        for lo, hi in zip(pts[:-1], pts[1:]):
            val, _ = integrate.quad(
                integrand, lo, hi, epsabs=0.0, epsrel=2e-14, limit=200
            )
            pieces.append(val)
        tail, _ = integrate.quad(
            integrand, t_hi, np.inf, epsabs=0.0, epsrel=1e-10, limit=200
        )
        pieces.append(tail)
    total = math.fsum(pieces)
    # normaliser d^d e^{-d} / d!, correctly rounded ratio of exact integers
    if d <= 700:
        norm = (d**d / math.factorial(d)) * math.exp(-fd)
    else:
        norm = math.exp(fd * math.log(fd) - fd - math.lgamma(fd + 1.0))
    return total * norm


# ---------------------------------------------------------------------------
# Exact integrals
# ---------------------------------------------------------------------------


def exact(name: str, a: np.ndarray, u: np.ndarray) -> float:
    """Closed-form integral of a Genz family over ``[0, 1]^d``.

    Parameters
    ----------
    name : str
        Family name, one of :data:`FAMILIES`.
    a : array_like, shape (d,)
        Difficulty parameters (as returned by :func:`broadcast_params`).
    u : array_like, shape (d,) or scalar
        Offsets in ``[0, 1]``; a scalar is broadcast to length ``d``.

    Returns
    -------
    float
        The integral, to about ``1e-13`` relative accuracy.

    Notes
    -----
    Each formula is written to avoid cancellation:

    * oscillatory: ``prod_j (sin(a_j/2)/(a_j/2)) * cos(2 pi u_1 + sum a_j/2)``
      (factor 1 for ``a_j = 0``; the phase is summed with ``math.fsum``);
    * product peak: ``prod_j a_j (atan(a_j (1-u_j)) + atan(a_j u_j))``;
    * corner peak: exact rational inclusion-exclusion for ``d <= 12`` and all
      ``a_j > 0``; otherwise the 1-D representation
      ``(1/d!) int_0^inf t^d e^{-t} prod_j phi(a_j t) dt`` with
      ``phi(z) = -expm1(-z)/z`` by adaptive quadrature;
    * gaussian: ``prod_j sqrt(pi)/(2 a_j) (erf(a_j (1-u_j)) + erf(a_j u_j))``
      (factor 1 for ``a_j = 0``);
    * continuous: ``prod_j (-expm1(-a_j u_j) - expm1(-a_j (1-u_j))) / a_j``
      (factor 1 for ``a_j = 0``);
    * discontinuous: ``prod_{j<=min(d,2)} expm1(a_j u_j)/a_j`` times
      ``prod_{j>2} expm1(a_j)/a_j`` (``u_j`` resp. ``1`` for ``a_j = 0``).

    References
    ----------
    .. [1] A. Genz, "Testing multidimensional integration routines", in
       *Tools, Methods and Languages for Scientific and Engineering
       Computation*, North-Holland, 1984, pp. 81-94.
    .. [2] SFU Virtual Library of Simulation Experiments,
       https://www.sfu.ca/~ssurjano/integration.html
    """
    _check_name(name)
    a_in = np.atleast_1d(np.asarray(a, dtype=np.float64))
    if a_in.ndim != 1:
        raise ValueError(
            f"parameter 'a' must be one-dimensional, got shape {a_in.shape}"
        )
    a, u = broadcast_params(name, a_in.shape[0], a_in, u)
    d = a.shape[0]

    if name == "genz_oscillatory":
        nz = a != 0.0
        half = 0.5 * a[nz]
        factor = math.prod((np.sin(half) / half).tolist())
        phase = math.fsum([2.0 * math.pi * float(u[0])] + half.tolist())
        return factor * math.cos(phase)

    if name == "genz_product_peak":
        vals = a * (np.arctan(a * (1.0 - u)) + np.arctan(a * u))
        return math.prod(vals.tolist())

    if name == "genz_corner_peak":
        if d <= _CORNER_PEAK_FRACTION_MAX_D and np.all(a > 0.0):
            return _corner_peak_fraction(a)
        return _corner_peak_quad(a)

    if name == "genz_gaussian":
        from scipy import special

        vals = np.ones(d)
        nz = a != 0.0
        an, un = a[nz], u[nz]
        vals[nz] = (
            math.sqrt(math.pi)
            / (2.0 * an)
            * (special.erf(an * (1.0 - un)) + special.erf(an * un))
        )
        return math.prod(vals.tolist())

    if name == "genz_continuous":
        vals = np.ones(d)
        nz = a != 0.0
        an, un = a[nz], u[nz]
        vals[nz] = (-np.expm1(-an * un) - np.expm1(-an * (1.0 - un))) / an
        return math.prod(vals.tolist())

    # genz_discontinuous
    m = min(d, 2)
    upper = np.ones(d)
    upper[:m] = u[:m]  # integration range [0, upper_j] in each coordinate
    vals = upper.copy()
    nz = a != 0.0
    vals[nz] = np.expm1(a[nz] * upper[nz]) / a[nz]
    return math.prod(vals.tolist())


# ---------------------------------------------------------------------------
# Reference evaluation
# ---------------------------------------------------------------------------


def evaluate(name: str, x: np.ndarray, a: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Evaluate a Genz integrand at points in ``[0, 1]^d`` (reference oracle).

    Parameters
    ----------
    name : str
        Family name, one of :data:`FAMILIES`.
    x : ndarray, shape (n, d)
        Evaluation points.
    a, u : ndarray, shape (d,)
        Parameters, as returned by :func:`broadcast_params`.

    Returns
    -------
    ndarray, shape (n,)
        Values ``f(x_i)`` in float64.

    References
    ----------
    .. [1] A. Genz, "Testing multidimensional integration routines", 1984.
    .. [2] SFU Virtual Library of Simulation Experiments,
       https://www.sfu.ca/~ssurjano/integration.html
    """
    _check_name(name)
    x = np.asarray(x, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"x must have shape (n, d), got shape {x.shape}")
    d = x.shape[1]
    if a.shape != (d,) or u.shape != (d,):
        raise ValueError(
            f"a and u must have shape ({d},) to match x of shape {x.shape}, "
            f"got a{a.shape} and u{u.shape}"
        )

    if name == "genz_oscillatory":
        return np.cos(2.0 * np.pi * u[0] + x @ a)
    if name == "genz_product_peak":
        return np.prod(1.0 / (a**-2 + (x - u) ** 2), axis=1)
    if name == "genz_corner_peak":
        return (1.0 + x @ a) ** (-(d + 1.0))
    if name == "genz_gaussian":
        return np.exp(-np.sum(a**2 * (x - u) ** 2, axis=1))
    if name == "genz_continuous":
        return np.exp(-np.sum(a * np.abs(x - u), axis=1))
    # genz_discontinuous
    out = np.exp(x @ a)
    mask = x[:, 0] > u[0]
    if d >= 2:
        mask |= x[:, 1] > u[1]
    out[mask] = 0.0
    return out
