"""Numerical hazards under test on the device: each case would fail on naive code.

The heaviest case (2^30 samples) is marked ``slow``; it still runs in CI (~2 s here).
"""
from fractions import Fraction

import numpy as np
import pytest
from scipy.stats import qmc

import mcqcl
from mcqcl.registry import SAMPLERS, McqclError


# ---- accumulation ---------------------------------------------------------------------
@pytest.mark.slow
def test_2_30_samples_compensated(dev):
    """A plain double running sum of 2^30 terms ~0.1 loses ~1e-8 relative; the block
    Neumaier sums and the double-double tree keep the constant exact and a smooth
    estimate at its QMC accuracy."""
    n = 2**30
    df = mcqcl.estimate({"expr": "0.1", "exact": 0.1}, "sobol", d=1, n=[2**20, n],
                        device=dev)
    assert (df.estimate == 0.1).all()
    df = mcqcl.estimate({"expr": "x[0]", "exact": 0.5}, "sobol", d=1, n=n, device=dev)
    # Sobol in 1-D at N = 2^30: the points are exactly i / 2^30, so the mean is exactly
    # 1/2 - 2^-31 and the error must be that, to the last bit.
    assert df.error.item() == -(2.0**-31)


@pytest.mark.parametrize("n", [1, 3, 4095, 4096, 4097, 12289, 2**17 + 1])
def test_constant_integrand_exact_for_every_sampler(dev, n):
    for name, s in SAMPLERS.items():
        if s.grid:
            continue
        rnd = s.randomizations[-1]
        df = mcqcl.estimate({"expr": "0.3", "exact": 0.3}, name, d=3, n=n, trials=2,
                            randomize=rnd, device=dev)
        assert (df.estimate == 0.3).all(), (name, rnd, df.estimate.tolist())


# ---- conversion to [0, 1) -----------------------------------------------------------------
@pytest.mark.parametrize("name", [n for n, s in SAMPLERS.items() if not s.weighted])
def test_no_sampler_returns_one(dev, name):
    s = SAMPLERS[name]
    for rnd in s.randomizations:
        n = s.design(4096, 2).n if s.grid else 4096
        for trial in range(4):
            for start in ([0] if s.grid else [0, 2**32 - 7, 2**53 - 1000, 2**62]):
                pts = mcqcl.points(name, n, 2, randomize=rnd, seed=trial, trial=trial,
                                   start=start, device=dev)
                assert pts.max() < 1.0 and pts.min() >= 0.0, (name, rnd, start)


def test_sobol_top_digits_clamp_below_one(dev):
    """Digits all ones (shift/scramble can produce them) map to 1 - 2^-53, not 1."""
    pts = mcqcl.points("sobol", 1 << 14, 8, randomize="owen", seed=123, device=dev)
    assert pts.max() <= 1 - 2.0**-53


# ---- index width ----------------------------------------------------------------------
def test_sobol_beyond_2_32_matches_scipy_64_bits(dev):
    """scipy cannot fast-forward past 2^32 (an OverflowError in its Cython), so the
    oracle is scipy's own 64-bit direction numbers (``bits=64``) XOR-ed by the Gray code
    in Python integers; the first 53 of 64 digits must agree exactly."""
    d, start, n = 4, 2**33 + 5, 64
    sv = qmc.Sobol(d, scramble=False, bits=64)._sv
    ref = np.empty((n, d))
    for r, i in enumerate(range(start, start + n)):
        g = i ^ (i >> 1)
        for j in range(d):
            x = 0
            for k in range(64):
                if g >> k & 1:
                    x ^= int(sv[j, k])
            ref[r, j] = (x >> 11) * 2.0**-53
    ours = mcqcl.points("sobol", n, d, start=start, device=dev)
    np.testing.assert_array_equal(ours, ref)
    assert len(np.unique(ours[:, 0])) == n
    # 32-bit digits would make these collide with the points 2^33 earlier:
    assert not np.array_equal(ours, mcqcl.points("sobol", n, d, start=5, device=dev))


def test_sobol_index_2_40_estimate_block_alignment(dev):
    """Blocks far from zero: the stream's start at a 64-bit index is the direct formula."""
    a = mcqcl.points("sobol", 8, 3, start=2**40, randomize="shift", seed=1, device=dev)
    b = np.stack([mcqcl.points("sobol", 1, 3, start=2**40 + i, randomize="shift", seed=1,
                               device=dev)[0] for i in range(8)])
    np.testing.assert_array_equal(a, b)


def test_grid_sizes_refuse_overflow():
    with pytest.raises(McqclError, match="overflows 64-bit"):
        SAMPLERS["jittered"].design(2**70, 2)
    with pytest.raises(McqclError, match="overflows 64-bit"):
        SAMPLERS["trapezoid"].design(10**30, 3)


# ---- radical inverse ------------------------------------------------------------------
def _radical_inverse_exact(i: int, b: int) -> Fraction:
    x, f = Fraction(0), Fraction(1, b)
    while i:
        i, r = divmod(i, b)
        x += r * f
        f /= b
    return x


@pytest.mark.parametrize("start", [2**62 - 3, 2**53 + 1, 2**32 - 2])
def test_radical_inverse_large_index_and_bases(dev, start):
    d = 1000  # bases up to 7919
    pts = mcqcl.points("halton", 3, d, start=start, device=dev)
    from mcqcl.tables import first_primes

    bases = first_primes(d)
    for row, i in zip(pts, range(start, start + 3)):
        for j in [0, 1, 2, 10, 500, 999]:
            exact = _radical_inverse_exact(i, int(bases[j]))
            assert row[j] < 1.0
            # scipy's arithmetic (repeated division of 1/b) errs by a few ulps per digit.
            assert abs(Fraction(row[j]) - exact) < Fraction(1, 2**48), (i, j)


# ---- boundary points ------------------------------------------------------------------
def test_singular_integrand_at_the_origin_point(dev):
    """Unrandomized Sobol and Halton start at the origin: 1/sqrt(x) is +inf there.
    Documented: the estimate is then inf (no silent clamping); randomized sets never
    hit 0 exactly in practice and give finite estimates."""
    df = mcqcl.estimate({"expr": "rsqrt(x[0])", "exact": 2.0}, "sobol", d=1, n=1024,
                        device=dev)
    assert np.isinf(df.estimate.item())
    df = mcqcl.estimate({"expr": "rsqrt(x[0])", "exact": 2.0}, "sobol", d=1, n=2**16,
                        trials=16, randomize="owen", device=dev)
    assert np.isfinite(df.estimate).all()
    assert abs(df.estimate.mean() - 2.0) < 0.05


# ---- statistics -------------------------------------------------------------------------
def test_variance_without_cancellation():
    import pandas as pd

    from mcqcl.analysis import summarize

    base = 1e8
    rng = np.random.default_rng(0)
    est = base + rng.standard_normal(64) * 1e-4
    df = pd.DataFrame({"sampler": "random", "randomize": "none", "integrand": "f", "d": 1,
                       "n": 16, "trial": range(64), "estimate": est, "exact": base,
                       "error": est - base, "seconds": 1.0})
    std = summarize(df).iloc[0]["std"]
    assert std == pytest.approx(np.std(est - base, ddof=1), rel=1e-6)
    naive = np.sqrt((np.mean(est**2) - np.mean(est) ** 2) * 64 / 63)
    assert abs(naive - std) / std > 1e-2  # the formula we avoid would be wrong here
