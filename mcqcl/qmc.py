"""scipy.stats.qmc engines whose points come from mcqcl's device kernels.

:class:`Sobol` and :class:`Halton` are subclasses of :class:`scipy.stats.qmc.QMCEngine`
with scipy's constructor conventions (``d``, ``scramble=True``, ``seed``/``rng``,
``bits`` for Sobol, ``optimization=None``) and scipy's methods (``random``,
``random_base2`` for Sobol, ``integers``, ``reset``, ``fast_forward``,
``num_generated``), so they drop into code written for scipy, e.g.
:func:`scipy.integrate.qmc_quad` or :class:`scipy.stats.qmc.MultivariateNormalQMC`::

    from scipy.integrate import qmc_quad
    import mcqcl.qmc

    res = qmc_quad(f, a, b, n_estimates=8, n_points=1024,
                   qrng=mcqcl.qmc.Sobol(d, seed=1))

What differs from scipy:

* ``scramble=False`` gives exactly scipy's points (bit for bit, any ``bits``).
* ``scramble=True`` uses mcqcl's default randomization of the sampler, which is *not*
  scipy's: Sobol uses hash-based nested uniform (Owen) scrambling (``"owen"``), Halton
  independent random digit permutations (``"permute_digits"``). The keyword-only
  ``randomize`` picks another one of the sampler's randomizations (``mcqcl list``).
* Points are a pure function of (index, dimension, trial, seed): an engine's state is
  its 64-bit mcqcl seed (:attr:`mcqcl_seed`), its ``trial`` and ``num_generated``.
  ``fast_forward(n)`` costs nothing, and ``random(n)`` is one kernel launch whatever
  ``n`` (the draw is generated on the device, then copied back).
* ``optimization`` accepts ``None`` only (scipy's post-processing optimizers break the
  net and extensibility properties the device points are made for).
* ``workers`` is accepted and ignored: the device is parallel already.

Seeding follows scipy: ``seed`` (or ``rng``) is turned into the engine's own
:class:`numpy.random.Generator` as scipy does (an int seeds ``default_rng``, ``None``
draws fresh entropy, a Generator passed in is spawned, which advances its
``SeedSequence``, so successive engines built from one Generator differ), and the mcqcl
seed is the first draw ``integers(0, 2**63)`` of that generator.

Adding a sampler is a subclass that names it (see :class:`_DeviceEngine`).
"""
from __future__ import annotations

import numbers
import warnings
from typing import ClassVar

import numpy as np
from scipy.stats import qmc as _scipy_qmc

from . import api, tables
from .registry import SAMPLERS, McqclError

__all__ = ["Sobol", "Halton"]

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

    A subclass sets :attr:`sampler` (a name in :data:`mcqcl.registry.SAMPLERS`) and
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
            raise NotImplementedError(
                f"optimization={optimization!r} is not supported by mcqcl.qmc."
                f"{type(self).__name__}: only optimization=None is (scipy's optimizers "
                "reorder or move the points and destroy their net and extensibility "
                "properties); apply scipy.stats.qmc's optimizers to a drawn sample if "
                "you need them")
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

    def _points(self, start: int, n: int) -> np.ndarray:
        """Points ``start .. start + n - 1`` of this engine's sequence, one launch."""
        if n == 0 or self.d == 0:
            return np.empty((n, self.d), dtype=np.float64)
        if self._device is None:
            from .device import get_device

            try:
                self._device = get_device(self.device)
            except McqclError as exc:
                raise ValueError(f"device: {exc}") from None
        return api.points(self.sampler, n, self.d, randomize=self.randomize,
                          seed=self.mcqcl_seed, trial=self.trial, start=start,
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
