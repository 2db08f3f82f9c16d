"""The warps of kernels/integrands/warps.h (through the test kernels of kernels/test/warptest.cl) against
SciPy: every pdf integrates to one, warped uniforms follow the target law (KS and
chi-square tests at a fixed seed), sample/invert round trips, the normal inverse CDF
against scipy.special.ndtri, the documented limits and clamps, the rejection samplers
(acceptance rates, exact agreement with a NumPy oracle of the same candidates) and the MIS
weights; lane vectors (MCQ_W = 8) give the scalar results."""
import math
import re

import numpy as np
import pyopencl as cl
import pytest
from scipy import integrate, special, stats

from mcqcl import codegen

WARPS = {m[1].lower(): int(m[2]) for m in re.finditer(
    r"#define MCQ_WARP_(\w+) (\d+)", codegen.kernel_path("warptest.cl").read_text())}
PARAMS = {"exponential": (1.7, 0.0), "affine": (-2.0, 3.0), "uniform_cone": (0.6, 0.0),
          "power": (-0.4, 0.0)}
ONE_D = ("exponential", "affine", "normal", "power")
DISKS = ("disk_polar", "concentric_disk")
DIRECTIONS = ("uniform_hemisphere", "cosine_hemisphere", "uniform_sphere", "uniform_cone")
REJECT_MAX = 32                     # MCQ_REJECT_MAX
SEED = 20240601


def _program(dev, lanes):
    src = f"#define MCQ_W {lanes}\n" + codegen.expand("warptest.cl")
    return dev.program(("warptest", lanes, codegen.kernels_version()), src,
                       codegen.BUILD_OPTIONS)


def _call(dev, kernel, scalars, rows, n_out, *, tables=(), lanes=1):
    """Runs ``kernel(*scalars, n, *tables, in, out)`` over the component-major inputs
    ``rows`` (c, n): n is padded to a multiple of ``lanes``; returns out as (n_out, n)."""
    rows = np.atleast_2d(np.asarray(rows, dtype=np.float64))
    n = rows.shape[1]
    npad = n + (-n) % lanes
    inp = np.full((rows.shape[0], npad), 0.25)
    inp[:, :n] = rows
    mf = cl.mem_flags
    ctx = dev.context
    bufs = [cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(t))
            for t in tables]
    ib = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=inp)
    ob = cl.Buffer(ctx, mf.WRITE_ONLY, size=n_out * npad * 8)
    cl.Kernel(_program(dev, lanes), kernel)(dev.queue, (npad // lanes,), None, *scalars,
                                            np.uint64(npad), *bufs, ib, ob)
    out = np.empty((n_out, npad))
    cl.enqueue_copy(dev.queue, out, ob)
    return out[:, :n]


def _warp_scalars(warp):
    p0, p1 = PARAMS.get(warp, (0.0, 0.0))
    return [np.uint32(WARPS[warp]), np.float64(p0), np.float64(p1)]


def apply(dev, warp, u, lanes=1):
    """(x, y, z, pdf) of ``warp`` at the uniforms u (2, n)."""
    u = np.atleast_2d(u)
    if u.shape[0] == 1:
        u = np.vstack([u, np.zeros_like(u)])
    return _call(dev, "mcq_warp_apply", _warp_scalars(warp), u, 4, lanes=lanes)


def invert(dev, warp, x, lanes=1):
    return _call(dev, "mcq_warp_invert", _warp_scalars(warp), _rows3(x), 2, lanes=lanes)


def pdf(dev, warp, x, lanes=1):
    return _call(dev, "mcq_warp_pdf", _warp_scalars(warp), _rows3(x), 1, lanes=lanes)[0]


def _rows3(x):
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    return np.vstack([x, np.zeros((3 - x.shape[0], x.shape[1]))])


def _uniforms(n, rows=2, seed=SEED):
    return np.random.default_rng(seed).random((rows, n))


# A tabulated pdf of 7 bins with an empty bin (index 2).
MASSES = np.array([0.05, 0.2, 0.0, 0.3, 0.1, 0.25, 0.1])
CDF = np.concatenate([[0.0], np.cumsum(MASSES)])
CDF[-1] = 1.0
K = len(MASSES)
EDGES = np.linspace(0.0, 1.0, K + 1)


def tabulated_sample(dev, u, lanes=1):
    return _call(dev, "mcq_tabulated_apply", [np.uint32(K)], u, 2, tables=[CDF], lanes=lanes)


def tabulated_eval(dev, x, lanes=1):
    return _call(dev, "mcq_tabulated_eval", [np.uint32(K)], x, 2, tables=[CDF], lanes=lanes)


def reject_disk(dev, cand, lanes=1):
    return _call(dev, "mcq_reject_disk_apply", [np.uint32(cand.shape[0] // 2)], cand, 3,
                 lanes=lanes)


def reject_triangle(dev, cand, m=2.0, lanes=1):
    return _call(dev, "mcq_reject_pdf_apply",
                 [np.uint32(cand.shape[0] // 2), np.float64(m)], cand, 2, lanes=lanes)


def mis(dev, f_pdf, g_pdf, nf=1, ng=1, lanes=1):
    return _call(dev, "mcq_mis_apply", [np.int32(nf), np.int32(ng)],
                 np.vstack([f_pdf, g_pdf]), 2, lanes=lanes)


# ---- pdfs integrate to one ----------------------------------------------------------------

def _quad_pieces(f, edges):
    return sum(integrate.quad(f, a, b, limit=200, epsabs=1e-13, epsrel=1e-12)[0]
               for a, b in zip(edges[:-1], edges[1:]))


@pytest.mark.parametrize("warp", ONE_D)
def test_one_dimensional_pdf_integrates_to_one(dev, warp):
    edges = {"exponential": [-1.0, 0.0, np.inf], "affine": [-3.0, -2.0, 3.0, 4.0],
             "normal": [-np.inf, 0.0, np.inf], "power": [-1.0, 0.0, 1.0, 2.0]}[warp]
    total = _quad_pieces(lambda x: pdf(dev, warp, [[x]])[0], edges)
    assert total == pytest.approx(1.0, abs=1e-9)
    if warp == "exponential":
        assert pdf(dev, warp, [[-1e-300, -1.0]]).tolist() == [0.0, 0.0]


def _phi_rule(n=32):
    x, w = special.roots_legendre(n)
    return np.pi * (x + 1.0), np.pi * w


@pytest.mark.parametrize("warp", DISKS)
def test_disk_pdf_integrates_to_one(dev, warp):
    """int_0^1.5 r dr int_0^2pi pdf(r cos phi, r sin phi) dphi, split at the rim."""
    phi, w = _phi_rule()

    def ring(r):
        return r * w @ pdf(dev, warp, [r * np.cos(phi), r * np.sin(phi)])
    assert _quad_pieces(ring, [0.0, 1.0, 1.5]) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("warp", DIRECTIONS)
def test_direction_pdf_integrates_to_one_over_the_sphere(dev, warp):
    """Solid angle: int_0^pi sin(theta) dtheta int_0^2pi pdf(w) dphi, split where the
    support ends."""
    phi, w = _phi_rule()
    split = {"uniform_cone": math.acos(PARAMS["uniform_cone"][0]),
             "uniform_sphere": np.pi / 2}.get(warp, np.pi / 2)

    def band(theta):
        s = np.sin(theta)
        d = [s * np.cos(phi), s * np.sin(phi), np.full_like(phi, np.cos(theta))]
        return s * w @ pdf(dev, warp, d)
    assert _quad_pieces(band, [0.0, split, np.pi]) == pytest.approx(1.0, abs=1e-9)


def test_tabulated_pdf_integrates_to_one(dev):
    def f(x):
        return tabulated_eval(dev, [[x]])[0, 0]
    edges = np.concatenate([[-0.5], EDGES, [1.5]])
    assert _quad_pieces(f, edges) == pytest.approx(1.0, abs=1e-12)


# ---- warped uniforms follow the target law ------------------------------------------------

N = 20000
P_MIN = 1e-3        # fixed seed: the tests are deterministic; this only sizes the margin


def _ks(sample, cdf):
    p = stats.kstest(sample, cdf).pvalue
    assert p > P_MIN, p


def _chi2_square(s, t, bins=8):
    """(s, t) uniform on the unit square: chi-square over a bins x bins grid."""
    h, _, _ = np.histogram2d(s, t, bins=bins, range=[[0, 1], [0, 1]])
    p = stats.chisquare(h.ravel()).pvalue
    assert p > P_MIN, p


@pytest.mark.parametrize("warp", ONE_D)
def test_one_dimensional_samples_follow_their_law(dev, warp):
    x, _, _, p = apply(dev, warp, _uniforms(N))
    rate, (a, b) = PARAMS["exponential"][0], PARAMS["affine"]
    law = {"exponential": stats.expon(scale=1 / rate), "affine": stats.uniform(a, b - a),
           "normal": stats.norm(),
           "power": stats.beta(PARAMS["power"][0] + 1.0, 1.0)}[warp]
    _ks(x, law.cdf)
    np.testing.assert_allclose(p, law.pdf(x), rtol=1e-13)


def _radial_and_azimuth(warp, x, y, z):
    """The radial coordinate mapped through its exact CDF, and the azimuth / 2 pi: both
    uniform and independent under the target law."""
    ctm = PARAMS["uniform_cone"][0]
    s = {"disk_polar": x * x + y * y, "concentric_disk": x * x + y * y,
         "uniform_hemisphere": z, "cosine_hemisphere": z * z,
         "uniform_sphere": (1 - z) / 2, "uniform_cone": (1 - z) / (1 - ctm)}[warp]
    return s, np.mod(np.arctan2(y, x) / (2 * np.pi), 1.0)


@pytest.mark.parametrize("warp", DISKS + DIRECTIONS)
def test_two_dimensional_samples_follow_their_law(dev, warp):
    x, y, z, p = apply(dev, warp, _uniforms(N))
    s, t = _radial_and_azimuth(warp, x, y, z)
    _ks(s, stats.uniform.cdf)
    _ks(t, stats.uniform.cdf)
    _chi2_square(s, t)
    if warp in DISKS:
        assert (x * x + y * y < 1 + 1e-15).all()
        np.testing.assert_array_equal(p, 1 / np.pi)
    else:
        np.testing.assert_allclose(x * x + y * y + z * z, 1.0, atol=1e-15)
        ctm = PARAMS["uniform_cone"][0]
        expect = {"uniform_hemisphere": np.full(N, 1 / (2 * np.pi)),
                  "cosine_hemisphere": z / np.pi, "uniform_sphere": np.full(N, 1 / (4 * np.pi)),
                  "uniform_cone": np.full(N, 1 / (2 * np.pi * (1 - ctm)))}[warp]
        np.testing.assert_allclose(p, expect, rtol=1e-15)
        assert (z >= {"uniform_sphere": -1.0, "uniform_cone": ctm}.get(warp, 0.0)).all()


def test_tabulated_samples_follow_the_table(dev):
    u = _uniforms(N, rows=1)
    x, p = tabulated_sample(dev, u)
    counts = np.histogram(x, bins=EDGES)[0]
    assert counts[2] == 0                                   # the empty bin is never hit
    full = MASSES > 0
    assert stats.chisquare(counts[full], N * MASSES[full]).pvalue > P_MIN
    _ks(x, lambda v: np.interp(v, EDGES, CDF))              # linear inside each bin
    np.testing.assert_array_equal(p, np.diff(CDF)[np.minimum((x * K).astype(int), K - 1)] * K)


# ---- sample / invert round trips ----------------------------------------------------------

def _circular(d):
    d = np.abs(d)
    return np.minimum(d, 1 - d)


@pytest.mark.parametrize("warp", ONE_D + DISKS + DIRECTIONS)
def test_sample_invert_round_trip(dev, warp):
    u = _uniforms(5000, seed=SEED + 1)
    u[:, :4] = [[0.0, 0.5, 0.25, 0.999], [0.0, 0.5, 0.75, 1e-9]]
    if warp == "normal":
        u[0, 0] = 1e-300                       # u = 0 is clamped, tested below
    w = apply(dev, warp, u)[:3]
    back = invert(dev, warp, w)
    np.testing.assert_allclose(back[0], u[0], rtol=0, atol=1e-12)
    if warp not in ONE_D:
        # the azimuth is undefined at a pole or the centre of the disk
        defined = np.hypot(w[0], w[1]) > 1e-6
        assert _circular(back[1] - u[1])[defined].max() < 1e-12


def test_tabulated_round_trip(dev):
    u = _uniforms(5000, rows=1, seed=SEED + 2)
    u[0, :5] = [0.0, CDF[1], CDF[3], 0.5, 1 - 2**-53]
    x, _ = tabulated_sample(dev, u)
    _, back = tabulated_eval(dev, x[None])
    np.testing.assert_allclose(back, u[0], rtol=0, atol=1e-12)
    _, outside = tabulated_eval(dev, [[-0.5, 1.0, 2.0]])
    assert outside.tolist() == [0.0, 1.0, 1.0]


# ---- the normal inverse CDF -----------------------------------------------------------------

def test_normal_inverse_cdf_matches_ndtri(dev):
    rng = np.random.default_rng(SEED + 3)
    u = np.concatenate([10.0 ** rng.uniform(-300, -1, 4000), rng.uniform(0.0, 1.0, 4000),
                        1 - 10.0 ** rng.uniform(-16, -1, 4000),
                        [1e-300, 0.075, 0.5 - 0.425, 0.5, 0.5 + 0.425, 1 - 1e-16,
                         math.exp(-25.0)]])
    ours, ref = apply(dev, "normal", u)[0], special.ndtri(u)
    central = u == 0.5
    assert (ours[central] == 0).all()
    rel = np.abs(ours - ref)[~central] / np.abs(ref[~central])
    assert rel.max() <= 1e-15, (rel.max(), u[~central][rel.argmax()])


def test_normal_clamps_at_zero_and_stays_finite(dev):
    x = apply(dev, "normal", [[0.0, 2.0**-1074, 1 - 2.0**-53, 1.0]])[0]
    assert x[0] == x[1]                       # u = 0 is the value at u = 2^-1074
    assert x[0] == pytest.approx(-38.4674056171443, rel=1e-13)
    assert x[0] == pytest.approx(special.ndtri(2.0**-1074), rel=1e-13)
    assert x[2] == pytest.approx(special.ndtri(1 - 2.0**-53), rel=1e-15)
    assert x[3] == -x[0]                      # u = 1 (never sampled) clamps symmetrically
    assert invert(dev, "normal", [[40.0]])[0, 0] == 1 - 2.0**-53


# ---- limits ----------------------------------------------------------------------------------

def test_exponential_limits(dev):
    a = PARAMS["exponential"][0]
    x = apply(dev, "exponential", [[0.0, 1 - 2.0**-53, 1e-300]])[0]
    assert x[0] == 0.0 and not np.signbit(x[0])
    assert x[1] == pytest.approx(53 * math.log(2) / a, rel=1e-15)
    assert x[2] == pytest.approx(1e-300 / a, rel=1e-15)       # log1p keeps small u


def test_concentric_disk_centre_is_finite(dev):
    x, y, _, p = apply(dev, "concentric_disk", [[0.5], [0.5]])[:, 0]
    assert (x, y) == (0.0, 0.0) and p == pytest.approx(1 / np.pi)
    x, y, z, p = apply(dev, "cosine_hemisphere", [[0.5], [0.5]])[:, 0]
    assert (x, y, z) == (0.0, 0.0, 1.0) and p == pytest.approx(1 / np.pi)
    assert invert(dev, "concentric_disk", [[0.0], [0.0]])[:, 0].tolist() == [0.5, 0.5]
    # the square's edge goes to the circle, its corners included
    x, y, _, _ = apply(dev, "concentric_disk", [[0.0, 0.0, 0.5, 1 - 2**-53],
                                                 [0.0, 0.5, 0.0, 1 - 2**-53]])
    np.testing.assert_allclose(np.hypot(x, y), 1.0, atol=1e-15)


def test_pdfs_vanish_outside_the_support(dev):
    assert pdf(dev, "disk_polar", [[0.8], [0.7]])[0] == 0.0
    assert pdf(dev, "uniform_hemisphere", [[0.0], [0.0], [-1e-3]])[0] == 0.0
    assert pdf(dev, "cosine_hemisphere", [[0.0], [0.0], [-0.5]])[0] == 0.0
    assert pdf(dev, "uniform_cone", [[0.0], [0.0], [0.59]])[0] == 0.0
    assert pdf(dev, "affine", [[-2.5, 3.5]]).tolist() == [0.0, 0.0]


# ---- MIS ---------------------------------------------------------------------------------------

def test_mis_heuristics(dev):
    inf = np.inf
    f = np.array([0.0, inf, 2.0, inf, 1.0, 0.0, 5.0, 1e200, 1e200, 3.0])
    g = np.array([0.0, 2.0, inf, inf, 3.0, 5.0, 0.0, 1e200, 1e190, 1e-300])
    bal, pw = mis(dev, f, g)
    np.testing.assert_array_equal(bal[:4], [0.0, 1.0, 0.0, 0.5])
    np.testing.assert_array_equal(pw[:4], [0.0, 1.0, 0.0, 0.5])
    np.testing.assert_allclose(bal[4:], [0.25, 0.0, 1.0, 0.5, 1 / (1 + 1e-10), 1.0], rtol=1e-15)
    np.testing.assert_allclose(pw[4:], [0.1, 0.0, 1.0, 0.5, 1.0, 1.0], rtol=1e-15)
    assert np.isfinite(bal).all() and np.isfinite(pw).all()

    rng = np.random.default_rng(SEED + 4)
    f, g = rng.exponential(size=(2, 1000))
    bal, pw = mis(dev, f, g, nf=2, ng=3)
    np.testing.assert_allclose(bal, 2 * f / (2 * f + 3 * g), rtol=1e-14)
    np.testing.assert_allclose(pw, (2 * f) ** 2 / ((2 * f) ** 2 + (3 * g) ** 2), rtol=1e-14)
    bal_g, pw_g = mis(dev, g, f, nf=3, ng=2)
    np.testing.assert_allclose(bal + bal_g, 1.0, rtol=1e-15)
    np.testing.assert_allclose(pw + pw_g, 1.0, rtol=1e-15)


# ---- rejection ---------------------------------------------------------------------------------

def _first_accepted(accept):
    """Index of the first accepted candidate per item (accept: (k, n)), or k - 1."""
    first = np.argmax(accept, axis=0)
    return np.where(accept.any(axis=0), first, accept.shape[0] - 1), accept.any(axis=0)


def test_disk_rejection_accepts_pi_over_4_uniformly(dev):
    cand = _uniforms(N, rows=2 * REJECT_MAX, seed=SEED + 5)
    x, y, draws = reject_disk(dev, cand)
    px, py = 2 * cand[0::2] - 1, 2 * cand[1::2] - 1
    first, ok = _first_accepted(px * px + py * py < 1)
    assert ok.all()
    cols = np.arange(N)
    np.testing.assert_array_equal(draws, first + 1)
    np.testing.assert_array_equal(x, px[first, cols])
    np.testing.assert_array_equal(y, py[first, cols])
    p = np.pi / 4
    sigma = math.sqrt((1 - p) / p**2 / N)                 # of the mean of geometric draws
    assert abs(draws.mean() - 1 / p) < 4 * sigma
    assert N / draws.sum() == pytest.approx(p, abs=4 * sigma * p * p)
    s, t = _radial_and_azimuth("disk_polar", x, y, 0 * x)
    _ks(s, stats.uniform.cdf)
    _ks(t, stats.uniform.cdf)
    _chi2_square(s, t)


def test_disk_rejection_falls_back_to_the_concentric_map(dev):
    # every candidate in a corner: the last one goes through the concentric map
    cand = np.array([[0.02, 0.97, 0.01], [0.03, 0.01, 0.99], [0.98, 0.02, 0.5],
                     [0.97, 0.99, 0.5]])
    x, y, draws = reject_disk(dev, cand)
    cx, cy = apply(dev, "concentric_disk", cand[2:])[:2]
    np.testing.assert_array_equal(draws, [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(x[:2], cx[:2])
    np.testing.assert_array_equal(y[:2], cy[:2])
    assert (x[2], y[2]) == (0.0, 0.0)                       # the second candidate, accepted


def test_bounded_pdf_rejection_gives_the_triangle(dev):
    cand = _uniforms(N, rows=2 * REJECT_MAX, seed=SEED + 6)
    x, draws = reject_triangle(dev, cand, m=2.0)
    xs, vs = cand[0::2], cand[1::2]
    first, ok = _first_accepted(vs * 2.0 < 2.0 - 4.0 * np.abs(xs - 0.5))
    assert ok.all()
    np.testing.assert_array_equal(draws, first + 1)
    np.testing.assert_array_equal(x, xs[first, np.arange(N)])
    _ks(x, stats.triang(c=0.5).cdf)
    p = 0.5                                                 # int pdf / m
    assert abs(draws.mean() - 1 / p) < 4 * math.sqrt((1 - p) / p**2 / N)


# ---- lanes ---------------------------------------------------------------------------------------

def test_lane_vectors_give_the_scalar_results(dev):
    """MCQ_W = 8 (with n not a multiple of 8, and a mix of central and tail normals in one
    vector) reproduces MCQ_W = 1."""
    n = 1003
    u = _uniforms(n, seed=SEED + 7)
    u[0, :16] = [0.5, 1e-20, 0.3, 0.999999, 0.0, 0.7, 0.1, 1 - 2**-53] * 2
    for warp in WARPS:
        a1, a8 = apply(dev, warp, u), apply(dev, warp, u, lanes=8)
        np.testing.assert_array_equal(a8, a1, err_msg=warp)
        np.testing.assert_array_equal(invert(dev, warp, a1[:3], lanes=8),
                                      invert(dev, warp, a1[:3]), err_msg=warp)
        np.testing.assert_array_equal(pdf(dev, warp, a1[:3], lanes=8),
                                      pdf(dev, warp, a1[:3]), err_msg=warp)
    for lanes_out in zip(tabulated_sample(dev, u[:1]), tabulated_sample(dev, u[:1], lanes=8)):
        np.testing.assert_array_equal(*lanes_out)
    np.testing.assert_array_equal(tabulated_eval(dev, u[:1], lanes=8), tabulated_eval(dev, u[:1]))
    cand = _uniforms(n, rows=2 * REJECT_MAX, seed=SEED + 8)
    np.testing.assert_array_equal(reject_disk(dev, cand[:6], lanes=8), reject_disk(dev, cand[:6]))
    np.testing.assert_array_equal(reject_triangle(dev, cand, lanes=8), reject_triangle(dev, cand))
    f = np.concatenate([u[0], [0.0, np.inf, np.inf]])
    g = np.concatenate([u[1], [0.0, 1.0, np.inf]])
    np.testing.assert_array_equal(mis(dev, f, g, 2, 1, lanes=8), mis(dev, f, g, 2, 1))
