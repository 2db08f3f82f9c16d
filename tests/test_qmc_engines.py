"""mcqcl.qmc: scipy.stats.qmc engines on the device.

scipy's own generic engine tests (``QMCEngineTests`` from the test_qmc.py that ships in
the scipy wheel) run against mcqcl.qmc.Sobol and mcqcl.qmc.Halton; the Sobol- and
Halton-specific scipy tests that hard-code ``qmc.Sobol`` are repeated here on our
classes; then equality with scipy's unscrambled points, seeding, edge cases, and
scipy.integrate.qmc_quad on a Genz integrand.
"""
import warnings
from collections import Counter

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal, assert_equal
from scipy.integrate import qmc_quad
from scipy.stats import qmc

import mcqcl
import mcqcl.engine
import mcqcl.qmc as mq
from mcqcl.catalog import genz

scipy_test_qmc = pytest.importorskip("scipy.stats.tests.test_qmc")
QMCEngineTests = scipy_test_qmc.QMCEngineTests

SCRAMBLE = [True, False]
IDS = ["Scrambled", "Unscrambled"]


@pytest.fixture(autouse=True)
def _device(dev):
    """Every test here draws points: skip cleanly without an fp64 OpenCL device."""


class _McqclEngineTests(QMCEngineTests):
    @pytest.mark.parametrize("scramble", SCRAMBLE, ids=IDS)
    def test_sample(self, scramble):
        if scramble:
            pytest.skip("scramble_nd holds scipy's own scrambled values (LMS+shift / "
                        "scipy's digit permutations); mcqcl's randomizations differ by "
                        "design")
        super().test_sample(scramble)

    @pytest.mark.parametrize("optimization,metric", [("random-CD", None), ("lloyd", None)])
    def test_optimizers(self, optimization, metric):
        pytest.skip("scipy's optimizers are not supported: optimization must be None "
                    "(checked in test_optimization_not_implemented)")

    def test_optimization_not_implemented(self):
        for name in ("random-cd", "lloyd", "Random-CD"):
            with pytest.raises(NotImplementedError, match="only optimization=None"):
                self.qmce(2, optimization=name)


class TestMcqclSobol(_McqclEngineTests):
    qmce = mq.Sobol
    can_scramble = True
    unscramble_nd = scipy_test_qmc.TestSobol.unscramble_nd
    scramble_nd = scipy_test_qmc.TestSobol.scramble_nd

    # scipy's TestSobol methods, on our class (scipy's hard-code qmc.Sobol).
    def test_warning(self):
        with pytest.warns(UserWarning, match=r"The balance properties of "
                                             r"Sobol' points"):
            engine = mq.Sobol(1)
            engine.random(10)

    def test_random_base2(self):
        engine = mq.Sobol(2, scramble=False)
        sample = engine.random_base2(2)
        assert_array_equal(self.unscramble_nd[:4], sample)
        sample = engine.random_base2(2)
        assert_array_equal(self.unscramble_nd[4:8], sample)
        with pytest.raises(ValueError, match=r"The balance properties of "
                                             r"Sobol' points"):
            engine.random_base2(2)

    def test_raise(self):
        with pytest.raises(ValueError, match=r"Maximum supported dimensionality"):
            mq.Sobol(mq.Sobol.MAXDIM + 1)
        with pytest.raises(ValueError, match=r"Maximum supported 'bits' is 64"):
            mq.Sobol(1, bits=65)

    def test_high_dim(self):
        engine = mq.Sobol(1111, scramble=False)
        count1 = Counter(engine.random().flatten().tolist())
        count2 = Counter(engine.random().flatten().tolist())
        assert_equal(count1, Counter({0.0: 1111}))
        assert_equal(count2, Counter({0.5: 1111}))

    @pytest.mark.parametrize("bits", [2, 3])
    def test_bits(self, bits):
        engine = mq.Sobol(2, scramble=False, bits=bits)
        ns = 2**bits
        sample = engine.random(ns)
        assert_array_equal(self.unscramble_nd[:ns], sample)
        with pytest.raises(ValueError, match="increasing `bits`"):
            engine.random()

    def test_64bits(self):
        engine = mq.Sobol(2, scramble=False, bits=64)
        sample = engine.random(8)
        assert_array_equal(self.unscramble_nd, sample)

    def test_max_dim_ok(self):
        assert mq.Sobol.MAXDIM == qmc.Sobol.MAXDIM == 21201
        x = mq.Sobol(mq.Sobol.MAXDIM, scramble=False).random(2)
        assert_array_equal(x, qmc.Sobol(qmc.Sobol.MAXDIM, scramble=False).random(2))


class TestMcqclHalton(_McqclEngineTests):
    qmce = mq.Halton
    can_scramble = True
    unscramble_nd = scipy_test_qmc.TestHalton.unscramble_nd
    scramble_nd = scipy_test_qmc.TestHalton.scramble_nd

    def test_workers(self):
        # scipy's version compares with scipy's scrambled reference values; the same
        # check against our own draw: workers changes nothing.
        engine = self.engine(d=2, scramble=True)
        ref_sample = engine.random(8)
        engine.reset()
        assert_array_equal(engine.random(n=8, workers=8), ref_sample)
        engine.reset()
        ref_sample = engine.integers(10)
        engine.reset()
        assert_equal(engine.integers(10, workers=8), ref_sample)


# -- scramble=False is scipy's sequence, bit for bit --------------------------------

def _draw_in_chunks(engine, chunks):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return np.concatenate([engine.random(c) for c in chunks])


@pytest.mark.parametrize("bits,dims", [(None, (1, 7, 40)), (2, (1, 3)), (3, (1, 4)),
                                       (30, (1, 7, 40)), (32, (1, 40)), (53, (1, 40)),
                                       (64, (1, 7, 40))])
def test_sobol_unscrambled_equals_scipy(bits, dims):
    # scipy's direction-number set-up breaks (garbage points, an ignored Cython error)
    # when a dimension's polynomial degree exceeds bits (e.g. bits=2, d >= 4): only
    # the dimensions where scipy's own sequence is valid are compared.
    n = min(2**(bits or 30), 1024)
    chunks = [1, 3, 4, n - 8] if n > 8 else [1, n - 1]
    for d in dims:
        ours = _draw_in_chunks(mq.Sobol(d, scramble=False, bits=bits), chunks)
        theirs = _draw_in_chunks(qmc.Sobol(d, scramble=False, bits=bits), chunks)
        assert ours.dtype == theirs.dtype == np.float64
        assert_array_equal(ours, theirs)


@pytest.mark.parametrize("skip", [0, 1, 3, 100])
def test_sobol_fast_forward_equals_scipy(skip):
    ours = mq.Sobol(5, scramble=False).fast_forward(skip)
    theirs = qmc.Sobol(5, scramble=False)
    if skip:  # scipy's Sobol.fast_forward(0) raises OverflowError (a scipy bug)
        theirs.fast_forward(skip)
    assert ours.num_generated == theirs.num_generated == skip
    assert_array_equal(_draw_in_chunks(ours, [2, 30]), _draw_in_chunks(theirs, [2, 30]))


def test_sobol_warnings_and_limits_match_scipy():
    def outcome(engine, call):
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            try:
                call(engine)
            except ValueError as exc:
                return "ValueError", str(exc)[:40]
        return [str(x.message) for x in w]

    calls = [lambda e: e.random(3), lambda e: e.random(5), lambda e: e.random(8),
             lambda e: e.random_base2(3), lambda e: e.random(0), lambda e: e.random(1),
             lambda e: e.random_base2(0)]
    for bits in (3, 30):
        ours, theirs = mq.Sobol(2, scramble=False, bits=bits), qmc.Sobol(2, scramble=False,
                                                                         bits=bits)
        for call in calls * 2:
            assert outcome(ours, call) == outcome(theirs, call)
            assert ours.num_generated == theirs.num_generated
    # scipy's exact messages
    with pytest.raises(ValueError, match=r"At most 2\*\*2=4 distinct points"):
        mq.Sobol(1, bits=2).fast_forward(3).random(2)
    with pytest.warns(UserWarning, match="require n to be a power of 2"):
        mq.Sobol(2).random(3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        e = mq.Sobol(2)
        e.random(4)
        e.random(3)   # scipy only warns on the first draw
        mq.Sobol(2).fast_forward(3)


def test_halton_unscrambled_equals_scipy():
    for d in (1, 2, 13):
        ours, theirs = mq.Halton(d, scramble=False), qmc.Halton(d, scramble=False)
        assert_array_equal(_draw_in_chunks(ours, [1, 6, 100]),
                           _draw_in_chunks(theirs, [1, 6, 100]))
        ours.fast_forward(1000), theirs.fast_forward(1000)
        assert_array_equal(ours.random(17), theirs.random(17))


def test_points_match_mcqcl_points():
    e = mq.Sobol(3, seed=11)
    x = e.random(64)
    assert e.randomize == "owen" and e.scramble
    assert_array_equal(x, mcqcl.points("sobol", 64, 3, randomize="owen",
                                       seed=e.mcqcl_seed, trial=0))
    h = mq.Halton(4, seed=11, trial=2).fast_forward(10)
    assert h.randomize == "permute_digits"
    assert_array_equal(h.random(5), mcqcl.points("halton", 5, 4, randomize="permute_digits",
                                                 seed=h.mcqcl_seed, trial=2, start=10))
    s = mq.Sobol(2, seed=1, randomize="shift")
    assert s.randomize == "shift" and s.scramble
    assert_array_equal(s.random(4), mcqcl.points("sobol", 4, 2, randomize="shift",
                                                 seed=s.mcqcl_seed))
    assert mq.Sobol(2, randomize="none").scramble is False


def test_large_draw_is_one_launch(monkeypatch):
    calls = []
    real = mcqcl.engine.generate_points

    def counting(*args, **kwargs):
        calls.append(args[3])
        return real(*args, **kwargs)

    monkeypatch.setattr(mcqcl.engine, "generate_points", counting)
    e = mq.Sobol(6, seed=3)
    x = e.random_base2(17)
    assert calls == [2**17] and x.shape == (2**17, 6)
    assert 0.0 <= x.min() and x.max() < 1.0
    assert_allclose(x.mean(axis=0), 0.5, atol=1e-3)


# -- seeding ------------------------------------------------------------------------

@pytest.mark.parametrize("cls", [mq.Sobol, mq.Halton])
def test_seeding(cls):
    a = cls(3, seed=123).random(16)
    assert_array_equal(a, cls(3, seed=123).random(16))
    assert_array_equal(a, cls(3, rng=123).random(16))
    assert not np.array_equal(a, cls(3, seed=124).random(16))
    # a Generator is consumed: successive engines from one Generator differ
    rng = np.random.default_rng(7)
    xs = [cls(3, seed=rng).random(16) for _ in range(3)]
    assert not np.array_equal(xs[0], xs[1]) and not np.array_equal(xs[1], xs[2])
    # ... but two equal Generators give the same engines
    assert_array_equal(cls(3, rng=np.random.default_rng(7)).random(16), xs[0])
    # None draws fresh entropy
    assert not np.array_equal(cls(3).random(16), cls(3).random(16))
    # unscrambled points do not depend on the seed
    assert_array_equal(cls(3, scramble=False, seed=1).random(8),
                       cls(3, scramble=False, seed=2).random(8))
    with pytest.raises(TypeError, match="multiple values"):
        cls(2, seed=1, rng=2)


@pytest.mark.parametrize("cls", [mq.Sobol, mq.Halton])
def test_arguments(cls):
    assert isinstance(cls(2), qmc.QMCEngine)
    with pytest.raises(ValueError, match="not available"):
        cls(2, randomize="shift_baker")
    with pytest.raises(ValueError, match="contradicts"):
        cls(2, scramble=False, randomize=cls.default_randomize)
    with pytest.raises(ValueError, match="non-negative integer"):
        cls(-1)
    with pytest.raises(ValueError, match="non-negative integer"):
        cls(2).random(-1)
    with pytest.raises(ValueError, match="non-negative integer"):
        cls(2).fast_forward(-1)
    with pytest.raises(ValueError, match="not a valid optimization"):
        cls(2, optimization="toto")


# -- small draws behave as scipy's --------------------------------------------------

@pytest.mark.parametrize("name", ["Sobol", "Halton"])
@pytest.mark.parametrize("scramble", SCRAMBLE, ids=IDS)
def test_small_draws_like_scipy(name, scramble):
    ours_cls, theirs_cls = getattr(mq, name), getattr(qmc, name)
    for d, n in [(0, 0), (0, 1), (0, 4), (2, 0), (2, 1), (3, 2)]:
        ours, theirs = ours_cls(d, scramble=scramble, seed=1), theirs_cls(d, scramble=scramble,
                                                                         seed=1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            x, y = ours.random(n), theirs.random(n)
        assert x.shape == y.shape == (n, d) and x.dtype == y.dtype
        assert ours.num_generated == theirs.num_generated == n
        if not scramble:
            assert_array_equal(x, y)
    e = ours_cls(2, scramble=False)
    assert_array_equal(e.random(), theirs_cls(2, scramble=False).random())
    assert e.num_generated == 1


def test_integers_and_scale():
    x = mq.Sobol(2, scramble=False).integers([0, 10], u_bounds=[4, 20], n=8)
    y = qmc.Sobol(2, scramble=False).integers([0, 10], u_bounds=[4, 20], n=8)
    assert_array_equal(x, y)


# -- scipy.integrate.qmc_quad --------------------------------------------------------

@pytest.mark.parametrize("cls", [mq.Sobol, mq.Halton])
def test_qmc_quad_genz_gaussian(cls):
    d = 4
    a, u = genz.broadcast_params("genz_gaussian", d, 3.0, 0.4)
    exact = genz.exact("genz_gaussian", a, u)

    def f(x):  # qmc_quad passes x of shape (d, n_points), or (d,) for one point
        return genz.evaluate("genz_gaussian", np.atleast_2d(np.asarray(x).T), a, u)

    qrng = cls(d, seed=2026)
    res = qmc_quad(f, np.zeros(d), np.ones(d), n_estimates=8, n_points=1024, qrng=qrng)
    assert 0 < res.standard_error < 0.01 * exact
    assert abs(res.integral - exact) < 4 * res.standard_error
    # the same seed reproduces the estimate; the replicates are built like ours
    res2 = qmc_quad(f, np.zeros(d), np.ones(d), n_estimates=8, n_points=1024,
                    qrng=cls(d, seed=2026))
    assert res2.integral == res.integral and res2.standard_error == res.standard_error
    rebuilt = cls(seed=np.random.default_rng(0), **qrng._init_quad)
    assert type(rebuilt) is cls and rebuilt.randomize == qrng.randomize


# -- LatinHypercube -----------------------------------------------------------------

class TestMcqclLatinHypercube(_McqclEngineTests):
    qmce = mq.LatinHypercube
    can_scramble = True

    # As scipy's TestLHS: LHS is not a sequence, and its reference values are
    # implementation dependent (our own draw-by-draw semantics are tested below).
    def test_continuing(self, *args):
        pytest.skip("Not applicable: not a sequence (each random(n) is a new Latin "
                    "hypercube); see test_lhs_fast_forward_like_scipy")

    def test_fast_forward(self, *args):
        pytest.skip("Not applicable: not a sequence (fast_forward(n) skips one draw, as "
                    "scipy's LatinHypercube); see test_lhs_fast_forward_like_scipy")

    def test_sample(self, *args):
        pytest.skip("Not applicable: scipy's TestLHS has no reference sample (the values "
                    "are implementation dependent); see test_lhs_unscrambled_equals_scipy")

    def test_optimization_not_implemented(self):
        for name in ("random-cd", "lloyd", "Random-CD"):
            with pytest.raises(ValueError, match=r"optimization=.* only optimization=None"):
                self.qmce(2, optimization=name)

    # scipy's TestLHS methods, on our class (scipy's hard-code qmc.LatinHypercube),
    # for what we support: strength=1, optimization=None.
    @pytest.mark.parametrize("scramble", [False, True])
    def test_sample_stratified(self, scramble):
        rng = np.random.default_rng(37511836202578819870665127532742111260)
        n, d = 25, 6
        engine = mq.LatinHypercube(d=d, scramble=scramble, strength=1, rng=rng)
        sample = engine.random(n=n)
        assert sample.shape == (n, d)
        assert engine.num_generated == n
        expected1d = (np.arange(n) + 0.5) / n
        expected = np.broadcast_to(expected1d, (d, n)).T
        assert np.any(sample != expected)
        sorted_sample = np.sort(sample, axis=0)
        tol = 0.5 / n if scramble else 0
        assert_allclose(sorted_sample, expected, atol=tol)
        assert np.any(sample - expected > tol)

    def test_raises(self):
        with pytest.raises(ValueError, match=r"strength=3 is not supported.*only "
                                             r"strength=1"):
            mq.LatinHypercube(1, strength=3)
        with pytest.raises(ValueError, match=r"strength=2 is not supported.*only "
                                             r"strength=1"):
            mq.LatinHypercube(2, strength=2)
        with pytest.raises(ValueError, match=r"strength=\[1\] is not supported"):
            mq.LatinHypercube(2, strength=[1])
        assert mq.LatinHypercube(2, strength=1).strength == 1


def _rows(x):
    n = len(x)
    return np.floor(x * n).astype(np.int64)


def _assert_latin(x):
    """Exactly one point in every 1/n row of every dimension."""
    n, d = x.shape
    assert x.dtype == np.float64
    assert np.all(x >= 0) and np.all(x < 1)
    rows = _rows(x)
    assert_array_equal(np.sort(rows, axis=0),
                       np.broadcast_to(np.arange(n)[:, None], (n, d)))


@pytest.mark.parametrize("scramble", SCRAMBLE, ids=IDS)
def test_lhs_every_draw_is_latin_and_new(scramble):
    for n, d in [(1, 3), (2, 1), (7, 5), (64, 2), (997, 20), (4096, 3)]:
        e = mq.LatinHypercube(d, scramble=scramble, seed=n)
        draws = [e.random(n) for _ in range(3)]
        assert e.num_generated == 3 * n and e.num_draws == 3
        for x in draws:
            assert x.shape == (n, d)
            _assert_latin(x)
        if n > 2:  # successive draws are new, independent Latin hypercubes
            assert not np.array_equal(draws[0], draws[1])
            assert not np.array_equal(draws[1], draws[2])
            assert not np.array_equal(_rows(draws[0]), _rows(draws[1]))
        # reset returns to the first draw, and reproduces every following one
        e.reset()
        assert e.num_generated == 0 and e.num_draws == 0
        for x in draws:
            assert_array_equal(e.random(n), x)
    # draws of different sizes are Latin hypercubes of their own size
    e = mq.LatinHypercube(4, scramble=scramble, seed=5)
    for n in (3, 10, 1, 50):
        _assert_latin(e.random(n))


@pytest.mark.parametrize("n,d", [(1, 1), (2, 3), (10, 4), (25, 6), (1000, 7), (1 << 14, 2)])
def test_lhs_unscrambled_equals_scipy(n, d):
    ours = mq.LatinHypercube(d, scramble=False, seed=3).random(n)
    theirs = qmc.LatinHypercube(d, scramble=False, seed=3).random(n)
    assert ours.shape == theirs.shape and ours.dtype == theirs.dtype
    # equal up to the row permutation: the sorted columns are scipy's, bit for bit,
    # and exactly (i + 0.5) / n
    assert_array_equal(np.sort(ours, axis=0), np.sort(theirs, axis=0))
    assert_array_equal(np.sort(ours, axis=0),
                       np.broadcast_to(((np.arange(n) + 0.5) / n)[:, None], (n, d)))


def test_lhs_points_match_mcqcl_points():
    n, d = 37, 5
    e = mq.LatinHypercube(d, seed=11, trial=4)
    assert e.scramble and e.randomize == "none"
    u = mq.LatinHypercube(d, scramble=False, seed=11, trial=4)
    assert not u.scramble and u.mcqcl_seed == e.mcqcl_seed
    for k in range(3):
        ref = mcqcl.points("latin_hypercube", n, d, seed=e.mcqcl_seed, trial=4 + k)
        assert_array_equal(e.random(n), ref)
        # unscrambled: the same rows (the same permutations), centered
        c = u.random(n)
        assert_array_equal(_rows(c), _rows(ref))
        assert_array_equal(c, (np.floor(ref * n) + 0.5) / n)


def test_lhs_fast_forward_like_scipy():
    # scipy's base fast_forward(n) is random(n): one draw skipped, n points counted
    ref = mq.LatinHypercube(3, seed=8)
    draws = [ref.random(6) for _ in range(3)]
    e = mq.LatinHypercube(3, seed=8)
    assert e.fast_forward(6) is e
    assert e.num_generated == 6 and e.num_draws == 1
    assert_array_equal(e.random(6), draws[1])
    e.fast_forward(0)  # skips nothing, as scipy's random(0)
    e.random(0)
    assert_array_equal(e.random(6), draws[2])
    # the counters follow scipy's for any mix of calls
    ours, theirs = mq.LatinHypercube(2, seed=1), qmc.LatinHypercube(2, seed=1)
    for call in [lambda e: e.random(3), lambda e: e.fast_forward(5), lambda e: e.random(0),
                 lambda e: e.fast_forward(0), lambda e: e.random(),
                 lambda e: e.integers(4, n=7), lambda e: e.reset()] * 2:
        call(ours), call(theirs)
        assert ours.num_generated == theirs.num_generated
    # and scipy's own check: random(n) after fast_forward(n) is the second draw
    for cls in (mq.LatinHypercube, qmc.LatinHypercube):
        a = cls(2, seed=2)
        a.random(4)
        second = a.random(4)
        b = cls(2, seed=2).fast_forward(4)
        assert_array_equal(b.random(4), second)


def test_lhs_small_draws_like_scipy():
    for scramble in SCRAMBLE:
        for d, n in [(0, 0), (0, 1), (0, 4), (2, 0), (2, 1), (3, 2)]:
            ours = mq.LatinHypercube(d, scramble=scramble, seed=1)
            theirs = qmc.LatinHypercube(d, scramble=scramble, seed=1)
            x, y = ours.random(n), theirs.random(n)
            assert x.shape == y.shape == (n, d) and x.dtype == y.dtype
            assert ours.num_generated == theirs.num_generated == n
            if not scramble:
                assert_array_equal(np.sort(x, axis=0), np.sort(y, axis=0))
        x = mq.LatinHypercube(2, scramble=scramble).random()
        assert x.shape == (1, 2)
        if not scramble:
            assert_array_equal(x, [[0.5, 0.5]])


def test_lhs_seeding_and_arguments():
    cls = mq.LatinHypercube
    a = cls(3, seed=123).random(16)
    assert_array_equal(a, cls(3, seed=123).random(16))
    assert_array_equal(a, cls(3, rng=123).random(16))
    assert not np.array_equal(a, cls(3, seed=124).random(16))
    rng = np.random.default_rng(7)
    xs = [cls(3, seed=rng).random(16) for _ in range(3)]
    assert not np.array_equal(xs[0], xs[1]) and not np.array_equal(xs[1], xs[2])
    assert_array_equal(cls(3, rng=np.random.default_rng(7)).random(16), xs[0])
    assert not np.array_equal(cls(3).random(16), cls(3).random(16))
    # unscrambled LHS still permutes its rows at random, as scipy's: it follows the seed
    assert_array_equal(cls(3, scramble=False, seed=1).random(8),
                       cls(3, scramble=False, seed=1).random(8))
    assert not np.array_equal(cls(3, scramble=False, seed=1).random(64),
                              cls(3, scramble=False, seed=2).random(64))
    with pytest.raises(TypeError, match="multiple values"):
        cls(2, seed=1, rng=2)
    with pytest.raises(ValueError, match="non-negative integer"):
        cls(-1)
    with pytest.raises(ValueError, match="non-negative integer"):
        cls(2).random(-1)
    with pytest.raises(ValueError, match="non-negative integer"):
        cls(2).fast_forward(-1)
    with pytest.raises(ValueError, match="not a valid optimization"):
        cls(2, optimization="toto")
    with pytest.raises(ValueError, match="At most 4294967295 points"):
        cls(2).random(2**32)
    last = cls(2, seed=1, trial=2**32 - 1)
    last.random(3)
    with pytest.raises(ValueError, match="Latin hypercubes can be drawn"):
        last.random(3)
    with pytest.raises(ValueError, match="Latin hypercubes can be drawn"):
        last.fast_forward(3)
    assert last.num_generated == 3
    assert isinstance(cls(2), qmc.QMCEngine)
    assert "LatinHypercube" in mq.__all__ and "num_draws=0" in repr(cls(2))


@pytest.mark.parametrize("scramble", SCRAMBLE, ids=IDS)
def test_lhs_qmc_quad_genz(scramble):
    d = 4
    for name, difficulty in [("genz_gaussian", 3.0), ("genz_oscillatory", 1.0)]:
        a, u = genz.broadcast_params(name, d, difficulty, 0.4)
        exact = genz.exact(name, a, u)

        def f(x):  # qmc_quad passes x of shape (d, n_points), or (d,) for one point
            return genz.evaluate(name, np.atleast_2d(np.asarray(x).T), a, u)

        qrng = mq.LatinHypercube(d, scramble=scramble, seed=2026)
        res = qmc_quad(f, np.zeros(d), np.ones(d), n_estimates=16, n_points=1024,
                       qrng=qrng)
        assert 0 < res.standard_error < 0.01 * abs(exact)
        assert abs(res.integral - exact) < 4 * res.standard_error
        res2 = qmc_quad(f, np.zeros(d), np.ones(d), n_estimates=16, n_points=1024,
                        qrng=mq.LatinHypercube(d, scramble=scramble, seed=2026))
        assert res2.integral == res.integral
        # the replicates qmc_quad builds, as scipy's: scrambled, same trial and device
        rebuilt = mq.LatinHypercube(seed=np.random.default_rng(0), **qrng._init_quad)
        assert rebuilt.scramble and rebuilt.trial == qrng.trial
