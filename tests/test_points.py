"""Point generators against their oracles: scipy.stats.qmc bit for bit where the points
are deterministic, properties (nets, strata, uniformity) where they are randomized."""
import numpy as np
import pytest
from scipy import stats
from scipy.stats import qmc

import mcqcl


@pytest.mark.parametrize("d,n", [(1, 4096), (2, 4096), (8, 4096), (64, 4096),
                                 (1111, 1024), (21201, 64)])
def test_sobol_equals_scipy(dev, d, n):
    ours = mcqcl.points("sobol", n, d, device=dev)
    ref = qmc.Sobol(d, scramble=False).random(n)
    np.testing.assert_array_equal(ours, ref)


@pytest.mark.parametrize("d,n", [(1, 4096), (2, 4096), (8, 4096), (64, 2048), (1000, 128)])
def test_halton_equals_scipy(dev, d, n):
    ours = mcqcl.points("halton", n, d, device=dev)
    ref = qmc.Halton(d, scramble=False).random(n)
    np.testing.assert_array_equal(ours, ref)


def test_sobol_far_indices_match_scipy_fast_forward(dev):
    start = 2**29 + 12345
    ours = mcqcl.points("sobol", 64, 3, start=start, device=dev)
    eng = qmc.Sobol(3, scramble=False)
    eng.fast_forward(start)
    np.testing.assert_array_equal(ours, eng.random(64))


def test_sobol_indices_beyond_2_32_are_distinct(dev):
    pts = mcqcl.points("sobol", 256, 2, start=2**33, device=dev)
    assert len(np.unique(pts, axis=0)) == 256
    assert np.all(pts < 1.0) and np.all(pts >= 0.0)


def _is_net(points: np.ndarray, m: int) -> bool:
    """One point in every elementary interval of area 2^-m of [0,1)^2, all shapes."""
    n = 1 << m
    for a in range(m + 1):
        bx, by = 1 << a, 1 << (m - a)
        cells = np.floor(points[:, 0] * bx).astype(np.int64) * by + np.floor(
            points[:, 1] * by).astype(np.int64)
        if np.bincount(cells, minlength=n).max() != 1:
            return False
    return True


@pytest.mark.parametrize("randomize", ["owen", "shift", "none"])
def test_sobol_prefixes_are_0_m_2_nets(dev, randomize):
    for trial in range(4):
        pts = mcqcl.points("sobol", 1 << 12, 2, randomize=randomize, seed=11, trial=trial,
                           device=dev)
        for m in range(13):
            assert _is_net(pts[: 1 << m], m), (randomize, trial, m)


def test_halton_permute_digits_keeps_van_der_corput_strata(dev):
    pts = mcqcl.points("halton", 5**4, 3, randomize="permute_digits", seed=3, trial=2,
                       device=dev)
    for j, b in enumerate([2, 3, 5]):
        k = int(np.floor(np.log(len(pts)) / np.log(b)))
        n = b**k
        cells = np.floor(pts[:n, j] * n).astype(int)
        assert np.bincount(cells, minlength=n).max() == 1, (j, b)
    other = mcqcl.points("halton", 64, 3, randomize="permute_digits", seed=3, trial=3,
                         device=dev)
    assert not np.array_equal(pts[:64], other)


def test_jittered_one_point_per_stratum(dev):
    k, d = 5, 3
    pts = mcqcl.points("jittered", k**d, d, seed=2, trial=1, device=dev)
    cells = np.floor(pts * k).astype(int)
    flat = cells @ (k ** np.arange(d))
    np.testing.assert_array_equal(np.sort(flat), np.arange(k**d))


def test_jittered_rejects_non_grid_n(dev):
    with pytest.raises(mcqcl.McqclError, match="nearest design has n = 125"):
        mcqcl.points("jittered", 120, 3, device=dev)


def test_random_is_uniform_and_independent(dev):
    pts = mcqcl.points("random", 20000, 3, seed=9, trial=0, device=dev)
    for j in range(3):
        assert stats.kstest(pts[:, j], "uniform").pvalue > 1e-3
    c = np.corrcoef(pts.T)
    assert np.abs(c - np.eye(3)).max() < 0.05
    other = mcqcl.points("random", 10, 3, seed=9, trial=1, device=dev)
    assert not np.array_equal(pts[:10], other)


def test_empty_and_invalid_requests(dev):
    assert mcqcl.points("sobol", 0, 3, device=dev).shape == (0, 3)
    with pytest.raises(mcqcl.McqclError, match="choose one of none, shift, owen"):
        mcqcl.points("sobol", 4, 2, randomize="permute_digits", device=dev)
    with pytest.raises(mcqcl.McqclError, match="unknown sampler 'sobel'"):
        mcqcl.points("sobel", 4, 2, device=dev)
    with pytest.raises(mcqcl.McqclError, match="d <= 21201"):
        mcqcl.points("sobol", 4, 21202, device=dev)
