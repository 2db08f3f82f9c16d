"""Pareto-smoothed importance sampling (``smooth: psis``, mcqcl/catalog/weights.py): the estimate
against a NumPy implementation of PSIS written from the paper (log weights, as ArviZ's
psislw) on the same weights, the issue-21 case (finite, and near 2 sqrt(pi) at
N = 2^20), one-signed samples, the keys' errors."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import ndtri

import mcqcl
from mcqcl import engine
from mcqcl.catalog import weights
from mcqcl.errors import McqclError
from mcqcl.catalog.integrands import resolve_integrand

SEED = 29
GAUSS = {"expr": "exp(-0.25*x[0]*x[0])", "exact": 2 * math.sqrt(math.pi),
         "domain": "real_line"}
PSIS = {"type": "is", "warp": "normal", "smooth": "psis"}


# ---- a reference PSIS from Vehtari et al. (2024) and Zhang & Stephens (2009) -----------
def reference_gpd(x: np.ndarray) -> tuple[float, float]:
    """(k, sigma) of the GPD fitted to the sorted exceedances x by Zhang & Stephens'
    posterior mean over m = 30 + floor(sqrt n) grid points, in their parametrization
    (theta = -k / sigma), with PSIS's prior k -> (n k + 5) / (n + 10) on k only."""
    n = len(x)
    m = 30 + int(math.floor(math.sqrt(n)))
    quart = x[int(math.floor(n / 4 + 0.5)) - 1]
    thetas, logl = [], []
    for j in range(1, m + 1):
        theta = 1.0 / x[-1] + (1.0 - math.sqrt(m / (j - 0.5))) / (3.0 * quart)
        kzs = -float(np.mean(np.log(1.0 - theta * x)))
        thetas.append(theta)
        logl.append(n * (math.log(theta / kzs) + kzs - 1.0))
    # a term beyond the double range makes the weight 0 (as NumPy's inf does)
    post = np.array([1.0 / sum(math.exp(li - lj) if li - lj < 709 else math.inf
                               for li in logl) for lj in logl])
    keep = post >= 10 * np.finfo(float).eps
    post = post[keep] / post[keep].sum()
    theta = float(np.dot(np.array(thetas)[keep], post))
    k = float(np.mean(np.log(1.0 - theta * x)))
    return (n * k + 5.0) / (n + 10.0), -k / theta


def reference_psis_mean(w: np.ndarray) -> float:
    """mean of the Pareto-smoothed weights: on the log weights, the M = ceil(min(N / 5,
    3 sqrt N)) largest above the next one (the cutoff) are replaced by log(cutoff + the
    GPD quantiles at (z - 1/2) / M) and capped at the largest raw log weight."""
    N = len(w)
    lw = np.log(w)
    top = lw.max()
    x = lw - top
    order = np.argsort(x)
    m_tail = math.ceil(min(0.2 * N, 3 * math.sqrt(N)))
    cut = max(x[order[-m_tail - 1]], math.log(np.finfo(float).tiny))
    idx = np.flatnonzero(x > cut)
    idx = idx[np.argsort(x[idx])]
    if len(idx) > 4:
        k, sigma = reference_gpd(np.exp(x[idx]) - math.exp(cut))
        p = (np.arange(len(idx)) + 0.5) / len(idx)
        q = sigma * (np.expm1(-k * np.log1p(-p)) / k)
        x[idx] = np.minimum(np.log(q + math.exp(cut)), 0.0)
    return float(np.exp(x + top).sum() / N)


def normal_weights(u: np.ndarray) -> np.ndarray:
    t = ndtri(u)
    return math.sqrt(2 * math.pi) * np.exp(0.25 * t * t)


# ---- against the reference ---------------------------------------------------------------
@pytest.mark.parametrize("n", [4096, 1 << 15])
def test_psis_equals_the_reference_on_the_same_weights(dev, n):
    df = mcqcl.estimate(GAUSS, "random", d=1, n=[n], trials=6, seed=SEED, estimator=PSIS,
                        device=dev)
    raw = mcqcl.estimate(GAUSS, "random", d=1, n=[n], trials=6, seed=SEED,
                         estimator={"type": "is", "warp": "normal"}, device=dev)
    assert (df.estimator == "is:normal+psis").all()
    changed = 0
    for t, row in df.iterrows():
        u = mcqcl.points("random", n, 1, seed=SEED, trial=t)[:, 0]
        w = normal_weights(u)
        assert raw.estimate[t] == pytest.approx(w.mean(), rel=1e-12)
        assert row.estimate == pytest.approx(reference_psis_mean(w), rel=1e-9)
        assert row.weight_khat == raw.weight_khat[t]       # the same diagnostics
        changed += row.estimate != raw.estimate[t]
    assert changed == len(df)                              # smoothing did something


def test_psis_of_pareto_weights_equals_the_reference(dev):
    """w = (1 - u)^-0.6 under the uniform proposal: a Pareto tail of k = 0.6."""
    f = {"expr": "pow(1.0 - x[0], -0.6)", "exact": 2.5}
    n = 1 << 14
    df = mcqcl.estimate(f, "sobol", d=1, n=[n], trials=4, randomize="owen", seed=SEED,
                        estimator={"type": "is", "warp": "uniform", "smooth": "psis"},
                        device=dev)
    for t, row in df.iterrows():
        u = mcqcl.points("sobol", n, 1, randomize="owen", seed=SEED, trial=t)[:, 0]
        assert row.estimate == pytest.approx(reference_psis_mean((1.0 - u) ** -0.6),
                                             rel=1e-9)


def test_psis_tames_the_issue_case(dev):
    """Sobol's u = 0 maps to t = -38.47: one weight of 1.2e161 among weights of at most
    ~1e3. The raw estimate is 1.1357e158 at N = 1024; PSIS replaces the tail by the GPD
    fitted to it (k-hat 5.5: the fit follows the outlier, so the top smoothed weights
    are still large) and is finite; by N = 2^20 it is within 5% of 2 sqrt(pi) while the
    raw estimate is 1e155. The same as the reference on the same weights (point 0's
    weight from the device: Wichura's inverse CDF is finite at 0, ndtri is not)."""
    ns = [1024, 1 << 16, 1 << 20]
    with pytest.warns(mcqcl.WeightWarning, match=r"is:normal\+psis.*k-hat"):   # still
        df = mcqcl.estimate(GAUSS, "sobol", d=1, n=ns, estimator=PSIS, device=dev)
    with pytest.warns(mcqcl.WeightWarning):
        raw = mcqcl.estimate(GAUSS, "sobol", d=1, n=ns,
                             estimator={"type": "is", "warp": "normal"}, device=dev)
    assert list(df.n) == ns and list(raw.n) == ns
    assert raw.estimate[0] == pytest.approx(1.1357e158, rel=1e-4)   # the issue's number
    f = resolve_integrand(dict(GAUSS, estimator=PSIS), 1)
    w_corner = engine.run_pass(dev, "sobol", "none", f, 1, 1024, 1, 0).tails[1024][0][0]
    assert w_corner > 1e160
    for i, n in enumerate(ns):
        u = mcqcl.points("sobol", n, 1)[:, 0]
        assert u[0] == 0.0
        w = normal_weights(np.where(u == 0, 0.5, u))
        w[0] = w_corner
        assert df.estimate[i] == pytest.approx(reference_psis_mean(w), rel=1e-9)
        assert math.isfinite(df.estimate[i]) and df.estimate[i] < 1e-140 * raw.estimate[i]
        assert df.weight_khat[i] > weights.KHAT_UNRELIABLE          # still reported
    assert abs(df.estimate[2] / GAUSS["exact"] - 1) < 0.05


# ---- one sign --------------------------------------------------------------------------
def test_negative_samples_are_smoothed_by_magnitude_and_mixed_signs_refused(dev):
    neg = dict(GAUSS, expr="-exp(-0.25*x[0]*x[0])", exact=-GAUSS["exact"])
    kw = dict(d=1, n=[4096], trials=3, seed=SEED, estimator=PSIS, device=dev)
    pos = mcqcl.estimate(GAUSS, "random", **kw)
    assert (mcqcl.estimate(neg, "random", **kw).estimate == -pos.estimate).all()
    mixed = dict(GAUSS, expr="x[0] * exp(-0.25*x[0]*x[0])", exact=0.0)
    with pytest.raises(McqclError, match=r"smooth: psis needs samples f/p of one sign"):
        mcqcl.estimate(mixed, "random", **kw)


# ---- keys ------------------------------------------------------------------------------
def test_smooth_key_is_checked():
    with pytest.raises(McqclError, match=r"estimator\.smooth: expected one of psis"):
        resolve_integrand(dict(GAUSS, estimator=dict(PSIS, smooth="truncate")), 1)
    with pytest.raises(McqclError, match="diagnostics: false"):
        resolve_integrand(dict(GAUSS, estimator=dict(PSIS, diagnostics=False)), 1)
    f = resolve_integrand(dict(GAUSS, estimator=dict(PSIS, name="smoothed")), 1)
    assert f.estimator == "smoothed" and f.smooth == "psis"
    mis = {"type": "mis", "strategies": [{"warp": "normal"}, {"warp": "normal", "std": 3.0}],
           "smooth": "psis"}
    assert resolve_integrand(dict(GAUSS, estimator=mis), 1).estimator.endswith("+psis")
    with pytest.raises(McqclError, match="smooth: psis needs the largest weights"):
        f.estimates(np.ones((1, 1 + weights.CHANNELS)), 1)
