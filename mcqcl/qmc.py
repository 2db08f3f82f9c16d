"""scipy.stats.qmc engines whose points come from mcqcl's device kernels.

:class:`Sobol`, :class:`Halton` and :class:`LatinHypercube` are subclasses of
:class:`scipy.stats.qmc.QMCEngine` with scipy's constructor conventions (``d``,
``scramble=True``, ``seed``/``rng``, ``bits`` for Sobol, ``strength=1`` for
LatinHypercube, ``optimization=None``) and scipy's methods (``random``,
``random_base2`` for Sobol, ``integers``, ``reset``, ``fast_forward``,
``num_generated``), so they drop into code written for scipy, e.g.
:func:`scipy.integrate.qmc_quad` or :class:`scipy.stats.qmc.MultivariateNormalQMC`::

    from scipy.integrate import qmc_quad
    import mcqcl.qmc

    res = qmc_quad(f, a, b, n_estimates=8, n_points=1024,
                   qrng=mcqcl.qmc.Sobol(d, seed=1))

What differs from scipy:

* ``scramble=False`` gives exactly scipy's points (bit for bit, any ``bits``); for
  LatinHypercube, scipy's centered points up to the (random) row order.
* ``scramble=True`` uses mcqcl's default randomization of the sampler, which is *not*
  scipy's: Sobol uses hash-based nested uniform (Owen) scrambling (``"owen"``), Halton
  independent random digit permutations (``"permute_digits"``). The keyword-only
  ``randomize`` picks another one of the sampler's randomizations (``mcqcl list``).
  LatinHypercube permutes its rows with Kensler's hash permutations, not numpy shuffles.
* Points are a pure function of (index, dimension, trial, seed): an engine's state is
  its 64-bit mcqcl seed (:attr:`mcqcl_seed`), its ``trial`` and ``num_generated``.
  ``fast_forward(n)`` costs nothing, and ``random(n)`` is one kernel launch whatever
  ``n`` (the draw is generated on the device, then copied back).
* ``optimization`` accepts ``None`` only (scipy's post-processing optimizers break the
  net and extensibility properties the device points are made for); LatinHypercube
  accepts ``strength=1`` only.
* ``workers`` is accepted and ignored: the device is parallel already.

Seeding follows scipy: ``seed`` (or ``rng``) is turned into the engine's own
:class:`numpy.random.Generator` as scipy does (an int seeds ``default_rng``, ``None``
draws fresh entropy, a Generator passed in is spawned, which advances its
``SeedSequence``, so successive engines built from one Generator differ), and the mcqcl
seed is the first draw ``integers(0, 2**63)`` of that generator.

:class:`LatinHypercube` is not a sequence but, as in scipy, a new independent Latin
hypercube at every ``random(n)`` call: draw ``k`` is trial ``trial + k`` of mcqcl's
``latin_hypercube`` sampler (see its docstring for ``scramble`` and what differs from
scipy).

Adding a sampler is a subclass that names it (see :class:`_DeviceEngine`).
"""
from __future__ import annotations

import numbers
import warnings
from typing import ClassVar

import numpy as np
from scipy.stats import qmc as _scipy_qmc

from . import api
from .catalog import tables
from .errors import McqclError
from .catalog.registry import SAMPLERS

__all__ = ["Sobol", "Halton", "LatinHypercube"]

_SEED_MAX = 2**63


def _nonneg_int(value, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ValueError(f"{what} must be a non-negative integer, got {value!r}")
    return int(value)


def _draw_seed(rng) -> int:
    """The 64-bit mcqcl seed: one draw from a Generator (or a legacy RandomState)."""
    if isinstance(rng, np.random.Generator):
        return int(rng.integers(0, _SEED_MAX, dtype=np.int64))
    return int(rng.randint(0, _SEED_MAX, dtype=np.int64))


class _DeviceEngine(_scipy_qmc.QMCEngine):
    """Base class of the engines: a scipy QMCEngine over :func:`mcqcl.points`.

    A subclass sets :attr:`sampler` (a name in :data:`mcqcl.catalog.registry.SAMPLERS`) and
    :attr:`default_randomize` (what ``scramble=True`` means), calls :meth:`_setup` from
    its ``__init__`` and, if the sampler has limits or warnings of its own, overrides
    :meth:`_random` (calling :meth:`_points` for the values).

    Attributes
    ----------
    d : int
        Dimension.
    scramble : bool
        Whether the points are randomized (``randomize != "none"``).
    randomize : str
        The mcqcl randomization in use.
    mcqcl_seed : int
        The 64-bit seed of the randomization (drawn from ``rng``).
    trial : int
        The trial whose randomization is used.
    device
        The ``device`` argument (resolved to an mcqcl Device on the first draw).
    num_generated : int
        Number of points drawn or skipped so far.
    """

    sampler: ClassVar[str]
    default_randomize: ClassVar[str]
    max_points: ClassVar[int] = 2**64  # mcqcl indices are 64-bit
    # What an ``optimization`` other than None raises, and why it is refused.
    _optimization_error: ClassVar[type[Exception]] = NotImplementedError
    _optimization_reason: ClassVar[str] = (
        "scipy's optimizers reorder or move the points and destroy their net and "
        "extensibility properties")

    def _setup(self, d, *, scramble, rng, seed, optimization, randomize, device,
               trial) -> None:
        if seed is not None and rng is not None:
            raise TypeError(f"{type(self).__name__}() got multiple values for argument "
                            "now known as `rng`. Specify one of `rng` or `seed`.")
        if rng is None:
            rng = seed
        # scipy's validation of d and of the optimization name, and its rng handling
        # (a Generator is spawned, so the caller's SeedSequence advances).
        super()._initialize(d=d, optimization=optimization, rng=rng)
        if optimization is not None:
            raise self._optimization_error(
                f"optimization={optimization!r} is not supported by mcqcl.qmc."
                f"{type(self).__name__}: only optimization=None is "
                f"({self._optimization_reason}); apply scipy.stats.qmc's optimizers to "
                "a drawn sample if you need them")
        self.d = int(d)
        spec = SAMPLERS[self.sampler]
        if randomize is None:
            randomize = self.default_randomize if scramble else "none"
        elif not isinstance(randomize, str) or randomize not in spec.randomizations:
            raise ValueError(f"randomize: {randomize!r} is not available for "
                             f"{self.sampler!r}; choose one of "
                             f"{', '.join(spec.randomizations)}")
        elif not scramble and randomize != "none":
            raise ValueError(f"scramble=False contradicts randomize={randomize!r}; "
                             "pass scramble=True (the default) or randomize='none'")
        self.randomize = randomize
        self.scramble = randomize != "none"
        self.trial = _nonneg_int(trial, "trial")
        if self.trial >= 2**32:
            raise ValueError(f"trial must be < 2**32, got {trial!r}")
        self.mcqcl_seed = _draw_seed(self.rng)
        self.device = device
        self._device = None

    @property
    def _init_quad(self) -> dict:
        # What scipy.integrate.qmc_quad passes to type(self)(seed=..., **_init_quad)
        # to build each further, independently scrambled replicate.
        return {"d": self.d, "scramble": True,
                "randomize": self.randomize if self.scramble else None,
                "device": self._device if self._device is not None else self.device,
                "trial": self.trial}

    def _points(self, start: int, n: int, trial: int | None = None) -> np.ndarray:
        """Points ``start .. start + n - 1`` of this engine's sequence, one launch
        (of trial `trial`, default :attr:`trial`)."""
        if n == 0 or self.d == 0:
            return np.empty((n, self.d), dtype=np.float64)
        if self._device is None:
            from .device import get_device

            try:
                self._device = get_device(self.device)
            except McqclError as exc:
                raise ValueError(f"device: {exc}") from None
        return api.points(self.sampler, n, self.d, randomize=self.randomize,
                          seed=self.mcqcl_seed,
                          trial=self.trial if trial is None else trial, start=start,
                          device=self._device)

    def _check_total(self, n: int) -> None:
        total = self.num_generated + n
        if total > self.max_points:
            raise ValueError(f"At most {self.max_points} points can be generated. "
                             f"{self.num_generated} points have been previously "
                             f"generated, then: n={self.num_generated}+{n}={total}.")

    def _random(self, n=1, *, workers=1) -> np.ndarray:
        """Draw the next `n` points (the hook :meth:`random` calls).

        Parameters
        ----------
        n : int, optional
            Number of points. Default is 1.
        workers : int, optional
            Ignored (the device is parallel).

        Returns
        -------
        sample : numpy.ndarray, shape (n, d), float64
            Points in ``[0, 1)``.
        """
        n = _nonneg_int(n, "n")
        if n == 0:
            return np.empty((0, self.d), dtype=np.float64)
        self._check_total(n)
        return self._points(self.num_generated, n)

    def reset(self):
        """Reset the engine to its base state (``num_generated = 0``).

        Returns
        -------
        engine
            The engine itself, reset: it draws the same points again.
        """
        super().reset()
        return self

    def fast_forward(self, n):
        """Skip the next `n` points of the sequence (free: points are indexed).

        Parameters
        ----------
        n : int
            Number of points to skip.

        Returns
        -------
        engine
            The engine itself, fast-forwarded.
        """
        self.num_generated += _nonneg_int(n, "n")
        return self

    def __repr__(self) -> str:
        return (f"mcqcl.qmc.{type(self).__name__}(d={self.d}, randomize={self.randomize!r}, "
                f"mcqcl_seed={self.mcqcl_seed}, trial={self.trial}, "
                f"num_generated={self.num_generated})")


class Sobol(_DeviceEngine):
    """Sobol' sequence (Joe-Kuo new-joe-kuo-6.21201), generated by mcqcl's device.

    Parameters
    ----------
    d : int
        Dimension, at most :attr:`MAXDIM` = 21201.
    scramble : bool, optional
        If True (default), randomize with mcqcl's default Sobol randomization,
        hash-based nested uniform (Owen) scrambling (``randomize="owen"``); this is not
        scipy's LMS+shift, so scrambled values differ from scipy's. If False, the points
        are exactly scipy's unscrambled ``scipy.stats.qmc.Sobol`` points.
    bits : int, optional
        As in scipy: the generator may produce at most ``2**bits`` points (default 30,
        maximum 64); drawing past that raises ``ValueError``. Unscrambled values equal
        scipy's for every ``bits`` (the first ``2**bits`` unscrambled points are
        multiples of ``2**-bits`` anyway), wherever scipy's own sequence is valid
        (scipy's direction-number set-up breaks when a dimension's polynomial degree
        exceeds ``bits``, e.g. ``bits=2`` with ``d >= 4``; ours stays the true Sobol'
        sequence). Scrambled coordinates keep their full 53-bit precision.
    rng, seed : {None, int, numpy.random.Generator}, optional
        Seeds the randomization, as in scipy (``seed`` is scipy's older name; give at
        most one). The same int gives the same points; ``None`` draws fresh entropy; a
        Generator is spawned (so successive engines from one Generator differ).
    optimization : None, optional
        Only None is supported; scipy's names raise ``NotImplementedError``.
    randomize : {"owen", "shift", "none"}, optional, keyword-only
        mcqcl's randomization; overrides the default chosen by `scramble`.
    device : str, pyopencl.Context, pyopencl.CommandQueue or mcqcl Device, optional
        The OpenCL device (default: MCQCL_DEVICE or PoCL's CPU device).
    trial : int, optional, keyword-only
        Use the randomization of this trial of the seed (as in :func:`mcqcl.points`).

    See Also
    --------
    scipy.stats.qmc.Sobol, mcqcl.points

    Notes
    -----
    Point ``i`` is ``mcqcl.points("sobol", 1, d, randomize=randomize,
    seed=engine.mcqcl_seed, trial=trial, start=i)``. As in scipy, `random` warns when
    the first draw is not a power of two, and `random_base2` raises ``ValueError`` when
    ``num_generated + 2**m`` is not a power of two.

    Examples
    --------
    >>> from mcqcl.qmc import Sobol
    >>> Sobol(d=2, scramble=False).random_base2(m=2)
    array([[0.  , 0.  ],
           [0.5 , 0.5 ],
           [0.75, 0.25],
           [0.25, 0.75]])
    """

    sampler = "sobol"
    default_randomize = "owen"
    MAXDIM: ClassVar[int] = tables.SOBOL_MAX_DIM

    def __init__(self, d, *, scramble=True, bits=None, rng=None, optimization=None,
                 seed=None, randomize=None, device=None, trial=0) -> None:
        self._setup(d, scramble=scramble, rng=rng, seed=seed, optimization=optimization,
                    randomize=randomize, device=device, trial=trial)
        if self.d > self.MAXDIM:
            raise ValueError(f"Maximum supported dimensionality is {self.MAXDIM}.")
        if bits is None:
            bits = 30
        if isinstance(bits, bool) or not isinstance(bits, numbers.Integral) or bits < 1:
            raise ValueError(f"bits must be a positive integer, got {bits!r}")
        if bits > 64:
            raise ValueError("Maximum supported 'bits' is 64")
        self.bits = int(bits)
        self.maxn = 2**self.bits

    @property
    def max_points(self) -> int:  # type: ignore[override]
        return self.maxn

    @property
    def _init_quad(self) -> dict:
        return {**super()._init_quad, "bits": self.bits}

    def _random(self, n=1, *, workers=1) -> np.ndarray:
        """Draw the next `n` Sobol' points, with scipy's checks and warning.

        Parameters
        ----------
        n : int, optional
            Number of points. Default is 1.
        workers : int, optional
            Ignored.

        Returns
        -------
        sample : numpy.ndarray, shape (n, d), float64
        """
        n = _nonneg_int(n, "n")
        if n == 0:
            return np.empty((0, self.d), dtype=np.float64)
        total = self.num_generated + n
        if total > self.maxn:
            msg = (f"At most 2**{self.bits}={self.maxn} distinct points can be "
                   f"generated. {self.num_generated} points have been previously "
                   f"generated, then: n={self.num_generated}+{n}={total}. ")
            if self.bits != 64:
                msg += "Consider increasing `bits`."
            raise ValueError(msg)
        if self.num_generated == 0 and n & (n - 1) != 0:
            warnings.warn("The balance properties of Sobol' points require"
                          " n to be a power of 2.", stacklevel=3)
        return self._points(self.num_generated, n)

    def random_base2(self, m) -> np.ndarray:
        """Draw ``2**m`` points, keeping the balance properties of the sequence.

        Parameters
        ----------
        m : int
            Logarithm in base 2 of the number of points.

        Returns
        -------
        sample : numpy.ndarray, shape (2**m, d), float64

        Raises
        ------
        ValueError
            When ``num_generated + 2**m`` is not a power of two (as scipy).
        """
        m = _nonneg_int(m, "m")
        n = 2**m
        total_n = self.num_generated + n
        if total_n & (total_n - 1) != 0:
            raise ValueError("The balance properties of Sobol' points require "
                             f"n to be a power of 2. {self.num_generated} points "
                             "have been previously generated, then: "
                             f"n={self.num_generated}+2**{m}={total_n}. "
                             "If you still want to do this, the function "
                             "'Sobol.random()' can be used.")
        return self.random(n)


class Halton(_DeviceEngine):
    """Halton sequence in the first `d` primes, generated by mcqcl's device.

    Parameters
    ----------
    d : int
        Dimension.
    scramble : bool, optional
        If True (default), randomize with mcqcl's default Halton randomization,
        independent random digit permutations per dimension and digit
        (``randomize="permute_digits"``, Owen 2017, from a hash so no tables are
        stored); it is not scipy's permutation draw, so values differ from scipy's.
        If False, the points are exactly scipy's unscrambled ``scipy.stats.qmc.Halton``.
    optimization : None, optional
        Only None is supported; scipy's names raise ``NotImplementedError``.
    rng, seed : {None, int, numpy.random.Generator}, optional
        Seeds the randomization, as in scipy (``seed`` is scipy's older name; give at
        most one). The same int gives the same points; ``None`` draws fresh entropy; a
        Generator is spawned (so successive engines from one Generator differ).
    randomize : {"permute_digits", "none"}, optional, keyword-only
        mcqcl's randomization; overrides the default chosen by `scramble`.
    device : str, pyopencl.Context, pyopencl.CommandQueue or mcqcl Device, optional
        The OpenCL device (default: MCQCL_DEVICE or PoCL's CPU device).
    trial : int, optional, keyword-only
        Use the randomization of this trial of the seed (as in :func:`mcqcl.points`).

    See Also
    --------
    scipy.stats.qmc.Halton, mcqcl.points

    Examples
    --------
    >>> from mcqcl.qmc import Halton
    >>> Halton(d=2, scramble=False).random(3)
    array([[0.        , 0.        ],
           [0.5       , 0.33333333],
           [0.25      , 0.66666667]])
    """

    sampler = "halton"
    default_randomize = "permute_digits"

    def __init__(self, d, *, scramble=True, optimization=None, rng=None, seed=None,
                 randomize=None, device=None, trial=0) -> None:
        self._setup(d, scramble=scramble, rng=rng, seed=seed, optimization=optimization,
                    randomize=randomize, device=device, trial=trial)


class LatinHypercube(_DeviceEngine):
    """Latin hypercube sampling (LHS), generated by mcqcl's device.

    As :class:`scipy.stats.qmc.LatinHypercube`: every ``random(n)`` call draws a new,
    independent Latin hypercube of ``n`` points, exactly one point in every row
    ``[i/n, (i+1)/n)`` of every dimension. Draw ``k`` (``k = 0, 1, ...`` since the last
    :meth:`reset`) is trial ``trial + k`` of mcqcl's ``latin_hypercube`` sampler::

        mcqcl.points("latin_hypercube", n, d, seed=engine.mcqcl_seed, trial=trial + k)

    Parameters
    ----------
    d : int
        Dimension.
    scramble : bool, optional
        If True (default), the points are randomly placed in their cells: the classic
        LHS of McKay, Beckman & Conover (1979), ``x_ij = (pi_j(i) + u_ij) / n``, where
        ``pi_j`` is Kensler's (2013) hash permutation of the ``n`` rows, keyed by
        (:attr:`mcqcl_seed`, trial, ``j``) and evaluated from the index (no tables), and
        ``u_ij`` a keyed-hash jitter (51-bit resolution, never on a cell edge). This is
        the same design as scipy's (numpy shuffles and uniforms), not scipy's values.
        If False, the points are centered in their cells, ``(pi_j(i) + 0.5) / n``,
        exactly like scipy: the sorted columns are exactly scipy's ``(i + 0.5) / n``
        (the rows are still randomly permuted, as in scipy).
    strength : {1}, optional
        Only 1 (plain LHS) is supported; scipy's ``strength=2`` (orthogonal-array LHS)
        raises ``ValueError``.
    optimization : None, optional
        Only None is supported; scipy's names raise ``ValueError``.
    rng, seed : {None, int, numpy.random.Generator}, optional
        Seeds the randomization, as in scipy (``seed`` is scipy's older name; give at
        most one). The same int gives the same draws; ``None`` draws fresh entropy; a
        Generator is spawned (so successive engines from one Generator differ).
    device : str, pyopencl.Context, pyopencl.CommandQueue or mcqcl Device, optional
        The OpenCL device (default: MCQCL_DEVICE or PoCL's CPU device).
    trial : int, optional, keyword-only
        The trial of the first draw (draw ``k`` uses trial ``trial + k < 2**32``).

    Attributes
    ----------
    num_draws : int
        Latin hypercubes drawn (or skipped by :meth:`fast_forward`) since the last reset.

    See Also
    --------
    scipy.stats.qmc.LatinHypercube, mcqcl.points

    Notes
    -----
    As scipy's base class does for LHS, ``fast_forward(n)`` is ``random(n)`` with the
    draw discarded: it skips one draw (none when ``n == 0``) and adds ``n`` to
    ``num_generated`` (here without computing the points). ``random(0)`` leaves the
    next draw unchanged, as in scipy. One draw holds at most ``2**32 - 1`` points.

    Examples
    --------
    >>> from mcqcl.qmc import LatinHypercube
    >>> x = LatinHypercube(d=2, scramble=False, seed=1).random(4)
    >>> np.sort(x, axis=0)
    array([[0.125, 0.125],
           [0.375, 0.375],
           [0.625, 0.625],
           [0.875, 0.875]])
    """

    sampler = "latin_hypercube"
    default_randomize = "none"  # the sampler is always random; mcqcl has no randomize
    max_n: ClassVar[int] = 2**32 - 1  # points in one draw (the design's 32-bit indices)
    _optimization_error = ValueError
    _optimization_reason = (
        "scipy's optimizers post-process the sample on the host: random-cd permutes "
        "coordinates within columns, lloyd moves the points off the Latin hypercube")

    def __init__(self, d, *, scramble=True, strength=1, optimization=None, rng=None,
                 seed=None, device=None, trial=0) -> None:
        self._setup(d, scramble=True, rng=rng, seed=seed, optimization=optimization,
                    randomize="none", device=device, trial=trial)
        try:
            strength_ok = strength in {1}
        except TypeError:  # unhashable
            strength_ok = False
        if not strength_ok:
            raise ValueError(f"strength={strength!r} is not supported by mcqcl.qmc."
                             "LatinHypercube: only strength=1 is (scipy's strength=2, "
                             "orthogonal-array LHS, is not implemented)")
        self.strength = 1
        self.scramble = bool(scramble)
        self.num_draws = 0

    @property
    def _init_quad(self) -> dict:
        return {"d": self.d, "scramble": True, "strength": 1, "optimization": None,
                "device": self._device if self._device is not None else self.device,
                "trial": self.trial}

    def _next_trial(self, n: int) -> int:
        """The trial of the next draw of `n` points, after checking that it exists."""
        if n > self.max_n:
            raise ValueError(f"At most {self.max_n} points can be drawn at once (mcqcl's "
                             f"latin_hypercube has 32-bit indices), got n={n}.")
        trial = self.trial + self.num_draws
        if trial >= 2**32:
            raise ValueError(f"At most 2**32 - trial = {2**32 - self.trial} Latin "
                             f"hypercubes can be drawn; {self.num_draws} were drawn "
                             "since the last reset.")
        return trial

    def _random(self, n=1, *, workers=1) -> np.ndarray:
        """Draw a new Latin hypercube of `n` points (the hook :meth:`random` calls).

        Parameters
        ----------
        n : int, optional
            Number of points. Default is 1.
        workers : int, optional
            Ignored (the device is parallel).

        Returns
        -------
        sample : numpy.ndarray, shape (n, d), float64
            Points in ``[0, 1)``, one in every ``1/n`` row of every dimension.
        """
        n = _nonneg_int(n, "n")
        if n == 0:
            return np.empty((0, self.d), dtype=np.float64)
        x = self._points(0, n, trial=self._next_trial(n))
        if not self.scramble:
            # The row of every coordinate, exactly: the device's values are
            # (row + t) / n with t in [2**-51 n, 1 - 2**-51 n], far from the edges
            # compared with the rounding; then scipy's center, (row + 0.5) / n.
            x = (np.floor(x * n) + 0.5) / n
        self.num_draws += 1
        return x

    def reset(self):
        """Reset the engine to its base state: the next draw is the first one again.

        Returns
        -------
        engine
            The engine itself, reset.
        """
        super().reset()
        self.num_draws = 0
        return self

    def fast_forward(self, n):
        """Skip one draw of `n` points, as scipy's ``fast_forward(n)`` (``random(n)``).

        Parameters
        ----------
        n : int
            Number of points of the skipped draw (0 skips nothing).

        Returns
        -------
        engine
            The engine itself, fast-forwarded.
        """
        n = _nonneg_int(n, "n")
        if n:
            self._next_trial(n)
            self.num_draws += 1
            self.num_generated += n
        return self

    def __repr__(self) -> str:
        return (f"mcqcl.qmc.LatinHypercube(d={self.d}, scramble={self.scramble}, "
                f"mcqcl_seed={self.mcqcl_seed}, trial={self.trial}, "
                f"num_draws={self.num_draws}, num_generated={self.num_generated})")
