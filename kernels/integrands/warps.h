/* warps.h: sampling transforms from [0,1)^k to a domain with a known density, in pbrt-v4's
 * triplets: mcq_sample_X(u, ...) maps uniforms to the domain, mcq_X_pdf(...) is the
 * density of what mcq_sample_X returns and mcq_invert_X(...) maps a point of the domain
 * back to the uniforms that produce it (pbrt-v4, util/sampling.h). Written once over the
 * lane types of mcq_common.h, so one source serves MCQ_W = 1 and vector lanes: every
 * branch that depends on a lane's value is a select, and lanes stay in lockstep.
 *
 * Densities are with respect to: length (1-D warps), area (disks), solid angle
 * (directions). A pdf returns 0 outside the support, so that it can weight samples that
 * another strategy drew (MIS), and points that rounding puts within MCQ_WARP_SLACK
 * outside a disk or a cone still count as inside (a sample never gets pdf 0).
 *
 * Families:
 *  - inversion: exponential, affine (the simplest change of variables), normal (Wichura
 *    1988, AS241), power (a x^(a-1) family on [0, 1)), tabulated piecewise-constant 1-D pdf;
 *  - transformation: disk_polar, concentric_disk (Shirley & Chiu 1997), uniform and
 *    cosine hemisphere, uniform sphere, uniform cone;
 *  - rejection: disk_rejection (the unit disk from candidates in the square) and
 *    MCQ_DEFINE_REJECT_SAMPLER / MCQ_REJECT_PDF (a bounded pdf on [0, 1]);
 *  - MIS weights: mcq_balance_heuristic, mcq_power_heuristic (Veach 1997, ch. 9).
 *
 * Rejection and QMC. A rejection sampler consumes a variable number of candidates, so
 * the accepted points are a data-dependent subsequence of the candidate sequence: a
 * (t,m,s)-net or lattice of candidates does not give a net or lattice of accepted points,
 * and the stratification (and the QMC convergence rate) is lost beyond that of plain
 * Monte Carlo in general. What is kept is determinism: candidate k of point i is a pure
 * function of (i, dimension), supplied by the caller (e.g. from dimensions beyond those
 * the integrand uses), so results stay bit-identical across chunking, lanes and devices.
 * Prefer the transformation warps with QMC; rejection is here as a baseline to study.
 *
 * Trigonometry uses sinpi/cospi/atanpi/atan2pi so that angles 2 pi u need no rounded
 * multiple of pi; those, sqrt, log, log1p, expm1 and erfc are OpenCL builtins (on PoCL
 * out-of-line calls, see mcq_common.h): this header has no inline replacements for them
 * yet, and a variant pays for them only where it compiles a warp in.
 *
 * References: P. Shirley and K. Chiu, "A Low Distortion Map Between Disk and Square",
 * J. Graphics Tools 2(3), 1997. M. J. Wichura, "Algorithm AS 241: The Percentage Points
 * of the Normal Distribution", Applied Statistics 37(3), 477-484, 1988. E. Veach, "Robust
 * Monte Carlo Methods for Light Transport Simulation", PhD thesis, Stanford, 1997, ch. 9.
 * M. Pharr, W. Jakob and G. Humphreys, "Physically Based Rendering", 4th ed. (pbrt-v4),
 * 2023, ch. 2 and A.5.
 */
#ifndef MCQ_WARPS_H
#define MCQ_WARPS_H
#include "mcq_common.h"

#define MCQ_PI 0x1.921fb54442d18p+1
#define MCQ_INV_PI 0x1.45f306dc9c883p-2
#define MCQ_INV_2PI 0x1.45f306dc9c883p-3
#define MCQ_INV_4PI 0x1.45f306dc9c883p-4
#define MCQ_INV_SQRT_2PI 0x1.9884533d43651p-2   /* 1 / sqrt(2 pi) */
#define MCQ_SQRT1_2 0x1.6a09e667f3bcdp-1        /* 1 / sqrt(2) */
#define MCQ_DBL_MAX 0x1.fffffffffffffp+1023
/* Rounding puts warped points up to a few ulp outside a disk or below a cone's edge. */
#define MCQ_WARP_SLACK 0x1p-40

typedef struct { mcq_real x, y; } mcq_vec2;
typedef struct { mcq_real x, y, z; } mcq_vec3;

/* All lanes of a mask from a comparison of mcq_real set. Lets a lane-wise loop stop, or a
 * rare branch be skipped, when no lane needs it; a plain test for one lane. */
#if MCQ_W == 1
#define mcq_all_mask(m) ((m) != 0)
#else
#define mcq_all_mask(m) mcq_all_uint_mask(MCQ_CAT(convert_int, MCQ_W)(m))
#endif

/* t[i] for an index per lane: OpenCL has no gather, so lanes are read one by one. */
MCQ_INLINE mcq_real mcq_gather_real(__global const double *t, mcq_long i)
{
#if MCQ_W == 1
    return t[i];
#else
    union { mcq_long v; long s[MCQ_W]; } idx;
    union { mcq_real v; double s[MCQ_W]; } out;
    idx.v = i;
    for (int k = 0; k < MCQ_W; ++k) out.s[k] = t[idx.s[k]];
    return out.v;
#endif
}

/* ======================================================================================
 * Inversion
 * ====================================================================================== */

/* ---- exponential with rate a on [0, inf) ---------------------------------------------
 * log1p(-u) rather than log(1 - u): exact for small u, where 1 - u would round away the
 * low digits (and log(1 - u) would give 0 for u < 2^-53). u = 0 gives 0; the largest
 * uniform, u = 1 - 2^-53 (MCQ_ONE_MINUS_EPS), gives 53 ln 2 / a = 36.7368005696771 / a,
 * because 1 - u = 2^-53 is then exact: no sample is infinite. */
MCQ_INLINE mcq_real mcq_sample_exponential(mcq_real u, double a)
{
    return -log1p(-u) / a;
}

MCQ_INLINE mcq_real mcq_exponential_pdf(mcq_real x, double a)
{
    return mcq_select_real(a * mcq_exp(-a * x), (mcq_real)0.0, (mcq_mask)(x < 0.0));
}

/* expm1 for the same reason as log1p: small x keep their digits. */
MCQ_INLINE mcq_real mcq_invert_exponential(mcq_real x, double a)
{
    return -expm1(-a * x);
}

/* ---- affine: [0, 1) onto [a, b) --------------------------------------------------------
 * The simplest change of variables: x = a + (b - a) u has Jacobian dx/du = b - a, so the
 * density is 1 / (b - a) and int_a^b f(x) dx = (b - a) E[f(a + (b - a) U)]. With rounding
 * x can equal b when |a| is much larger than b - a. */
MCQ_INLINE mcq_real mcq_sample_affine(mcq_real u, double a, double b)
{
    return a + (b - a) * u;
}

MCQ_INLINE mcq_real mcq_affine_pdf(mcq_real x, double a, double b)
{
    const mcq_mask inside = (mcq_mask)(x >= a) & (mcq_mask)(x <= b);
    return mcq_select_real((mcq_real)0.0, (mcq_real)(1.0 / (b - a)), inside);
}

MCQ_INLINE mcq_real mcq_invert_affine(mcq_real x, double a, double b)
{
    return (x - a) / (b - a);
}

/* ---- standard normal by the inverse CDF (Wichura's AS241, PPND16) ----------------------
 * Three rational approximations of degree 7, each good to about 1e-16 relative: one for
 * |u - 1/2| <= 0.425, and two in r = sqrt(-log(min(u, 1 - u))) for the tails (r <= 5 and
 * r > 5, i.e. min(u, 1 - u) below about 1.4e-11). min(u, 1 - u) is exact (1 - u is
 * exact for u >= 1/2), so both tails keep full relative accuracy down to the smallest
 * subnormal.
 * Clamp: the inverse CDF is -inf at u = 0 and +inf at u = 1. Here min(u, 1 - u) is clamped
 * to at least 2^-1074 (the smallest positive double), so u = 0 returns the value at
 * u = 2^-1074, -38.4674056171443 (and u = 1, which no sampler produces, +38.4674...):
 * every sample is finite. The largest uniform, 1 - 2^-53, gives +8.20953615.
 * Coefficients from the PPND16 listing of Wichura (1988). */
#define MCQ_HORNER8(r, c0, c1, c2, c3, c4, c5, c6, c7) \
    (((((((c7 * (r) + c6) * (r) + c5) * (r) + c4) * (r) + c3) * (r) + c2) * (r) + c1) * (r) + c0)

MCQ_INLINE mcq_real mcq_sample_normal(mcq_real u)
{
    const mcq_real q = u - 0.5;
    const mcq_real rc = 0.180625 - q * q;
    const mcq_real central = q
        * MCQ_HORNER8(rc, 3.3871328727963666080e0, 1.3314166789178437745e+2,
                      1.9715909503065514427e+3, 1.3731693765509461125e+4,
                      4.5921953931549871457e+4, 6.7265770927008700853e+4,
                      3.3430575583588128105e+4, 2.5090809287301226727e+3)
        / MCQ_HORNER8(rc, 1.0, 4.2313330701600911252e+1,
                      6.8718700749205790830e+2, 5.3941960214247511077e+3,
                      2.1213794301586595867e+4, 3.9307895800092710610e+4,
                      2.8729085735721942674e+4, 5.2264952788528545610e+3);
    const mcq_mask is_central = (mcq_mask)(mcq_fabs(q) <= 0.425);
    /* Most uniforms are central (85%); the log is skipped when every lane is. */
    if (mcq_all_mask(is_central)) return central;

    const mcq_mask lower = (mcq_mask)(q < 0.0);
    mcq_real s = mcq_select_real(1.0 - u, u, lower);
    s = mcq_select_real(s, (mcq_real)0x1p-1074, (mcq_mask)(s < 0x1p-1074));
    const mcq_real r = sqrt(-log(s));
    const mcq_real rn = r - 1.6, rf = r - 5.0;
    const mcq_real near = MCQ_HORNER8(rn, 1.42343711074968357734e0, 4.63033784615654529590e0,
                                      5.76949722146069140550e0, 3.64784832476320460504e0,
                                      1.27045825245236838258e0, 2.41780725177450611770e-1,
                                      2.27238449892691845833e-2, 7.74545014278341407640e-4)
        / MCQ_HORNER8(rn, 1.0, 2.05319162663775882187e0,
                      1.67638483018380384940e0, 6.89767334985100004550e-1,
                      1.48103976427480074590e-1, 1.51986665636164571966e-2,
                      5.47593808499534494600e-4, 1.05075007164441684324e-9);
    const mcq_real far = MCQ_HORNER8(rf, 6.65790464350110377720e0, 5.46378491116411436990e0,
                                     1.78482653991729133580e0, 2.96560571828504891230e-1,
                                     2.65321895265761230930e-2, 1.24266094738807843860e-3,
                                     2.71155556874348757815e-5, 2.01033439929228813265e-7)
        / MCQ_HORNER8(rf, 1.0, 5.99832206555887937690e-1,
                      1.36929880922735805310e-1, 1.48753612908506148525e-2,
                      7.86869131145613259100e-4, 1.84631831751005468180e-5,
                      1.42151175831644588870e-7, 2.04426310338993978564e-15);
    mcq_real tail = mcq_select_real(far, near, (mcq_mask)(r <= 5.0));
    tail = mcq_select_real(tail, -tail, lower);
    return mcq_select_real(tail, central, is_central);
}

MCQ_INLINE mcq_real mcq_normal_pdf(mcq_real x)
{
    return MCQ_INV_SQRT_2PI * mcq_exp(-0.5 * x * x);
}

/* Phi(x) = erfc(-x / sqrt 2) / 2: erfc keeps relative accuracy in the lower tail, where
 * 1 + erf would cancel. Phi rounds to 1 for x > 8.3; the result is clamped below one
 * like every uniform. */
MCQ_INLINE mcq_real mcq_invert_normal(mcq_real x)
{
    return mcq_clamp_unit(0.5 * erfc(-x * MCQ_SQRT1_2));
}

/* ---- power: density (a + 1) x^a on [0, 1), a > -1 ------------------------------------
 * The CDF is x^(a+1), so x = u^(1/(a+1)) (clamped below one: for u near one the root can
 * round up to 1). a < 0 puts mass near 0 (the pdf is infinite at x = 0, reached only
 * by u = 0 exactly), a > 0 near 1. A proposal of this family for f(x) = x^b on [0, 1]
 * has finite variance iff 2b - a > -1: the lecture's "a bad pdf makes it infinite". */
/* log x for x >= 0, lane-exact (no vector log builtin, whose lanes differ from the scalar
 * log by an ulp on PoCL): x = m 2^e with m in [1/2, 1), log x = e ln 2 + log1p(m - 1),
 * m - 1 exact (Sterbenz). Subnormals are scaled by 2^100 first. 0 gives -inf. */
MCQ_INLINE mcq_real mcq_log_(mcq_real x)
{
    const mcq_mask tiny = (mcq_mask)(x < 0x1p-1000);
    const mcq_real xs = mcq_select_real(x, x * 0x1p+100, tiny);
    const mcq_long bits = mcq_as_long(xs);
    const mcq_long e = ((bits >> 52) & (mcq_long)0x7ffL) - (mcq_long)1022L;
    const mcq_real m = mcq_as_real((bits & (mcq_long)0x800fffffffffffffL)
                                   | (mcq_long)0x3fe0000000000000L);
    const mcq_real k = mcq_convert_real_long(e) - mcq_select_real((mcq_real)0.0,
                                                                  (mcq_real)100.0, tiny);
    const mcq_real r = k * MCQ_LN2_HI + (log1p(m - 1.0) + k * MCQ_LN2_LO);
    return mcq_select_real(r, (mcq_real)(-INFINITY), (mcq_mask)(x == 0.0));
}

/* x^e for x >= 0 as exp(e log x): x = 0 gives 0 (e > 0) or inf (e < 0), e = 0 gives 1.
 * Inline exp and log (mcq_exp, mcq_log_): PoCL's vector pow gave wrong lanes here. */
MCQ_INLINE mcq_real mcq_pow_(mcq_real x, double e)
{
    const mcq_real v = mcq_exp(e * mcq_log_(x));
    return e == 0.0 ? (mcq_real)1.0 : v;
}

MCQ_INLINE mcq_real mcq_sample_power(mcq_real u, double a)
{
    return mcq_clamp_unit(mcq_pow_(u, 1.0 / (a + 1.0)));
}

MCQ_INLINE mcq_real mcq_power_pdf(mcq_real x, double a)
{
    const mcq_mask inside = (mcq_mask)(x >= 0.0) & (mcq_mask)(x < 1.0);
    return mcq_select_real((mcq_real)0.0, (a + 1.0) * mcq_pow_(x, a), inside);
}

MCQ_INLINE mcq_real mcq_invert_power(mcq_real x, double a)
{
    return mcq_clamp_unit(mcq_pow_(x, a + 1.0));
}

/* ---- tabulated piecewise-constant pdf on [0, 1) --------------------------------------
 * k bins of width 1/k, given by their CDF: cdf[0] = 0 <= cdf[1] <= ... <= cdf[k] = 1
 * (k + 1 values). Sampling finds the bin b with cdf[b] <= u < cdf[b + 1] by a binary
 * search of ceil(log2 k) steps, the same count for every lane, so lanes stay in lockstep
 * (the bins differ per lane, read by a gather). The search returns the last b with
 * cdf[b] <= u, which skips empty bins: a sample never lands in a bin of mass zero. Inside
 * the bin the CDF is linear, so it is inverted exactly.
 * The pdf of the sample is returned through *pdf as well: recomputing it from x could
 * pick the neighbouring bin when (b + f) / k rounds onto the bin's upper edge, and that
 * neighbour may be empty. */
MCQ_INLINE mcq_real mcq_sample_tabulated(mcq_real u, __global const double *cdf, uint k,
                                         mcq_real *pdf)
{
    uint step = 1;
    while (step < k) step <<= 1;
    mcq_long b = (mcq_long)0;
    for (step >>= 1; step > 0; step >>= 1) {
        mcq_long probe = b + (long)step;
        /* Probes past the last bin read cdf[k] = 1 > u and are refused. */
        probe = (probe > (long)k) ? (mcq_long)(long)k : probe;
        const mcq_mask take = (mcq_mask)(mcq_gather_real(cdf, probe) <= u);
        b = take ? probe : b;
    }
    const mcq_real c0 = mcq_gather_real(cdf, b), c1 = mcq_gather_real(cdf, b + 1);
    const mcq_real f = mcq_clamp_unit((u - c0) / (c1 - c0));
    *pdf = (c1 - c0) * (double)k;
    return mcq_clamp_unit((mcq_convert_real_long(b) + f) / (double)k);
}

/* The bin of x, clamped into [0, k - 1] (x outside [0, 1) falls in an end bin), and the
 * position t = x k clamped into [0, k]. */
MCQ_INLINE mcq_long mcq_tabulated_bin_(mcq_real x, uint k, mcq_real *t)
{
    mcq_real tk = x * (double)k;
    tk = mcq_select_real(tk, (mcq_real)0.0, (mcq_mask)(tk < 0.0));
    tk = mcq_select_real(tk, (mcq_real)(double)k, (mcq_mask)(tk > (double)k));
    *t = tk;
    const mcq_long b = mcq_convert_long(tk);   /* truncation = floor for tk >= 0 */
    return (b > (long)(k - 1)) ? (mcq_long)(long)(k - 1) : b;
}

MCQ_INLINE mcq_real mcq_tabulated_pdf(mcq_real x, __global const double *cdf, uint k)
{
    mcq_real t;
    const mcq_long b = mcq_tabulated_bin_(x, k, &t);
    const mcq_real p = (mcq_gather_real(cdf, b + 1) - mcq_gather_real(cdf, b)) * (double)k;
    const mcq_mask inside = (mcq_mask)(x >= 0.0) & (mcq_mask)(x < 1.0);
    return mcq_select_real((mcq_real)0.0, p, inside);
}

/* The CDF at x: 0 below the support, 1 above it. */
MCQ_INLINE mcq_real mcq_invert_tabulated(mcq_real x, __global const double *cdf, uint k)
{
    mcq_real t;
    const mcq_long b = mcq_tabulated_bin_(x, k, &t);
    const mcq_real c0 = mcq_gather_real(cdf, b), c1 = mcq_gather_real(cdf, b + 1);
    return c0 + (t - mcq_convert_real_long(b)) * (c1 - c0);
}

/* ======================================================================================
 * Transformation: disks and directions
 * ====================================================================================== */

/* The unit vector at angle 2 pi u, and back: u in [0, 1) from atan2, clamped below one
 * because a tiny negative angle plus one rounds to 1. */
MCQ_INLINE mcq_vec2 mcq_unit_circle_(mcq_real u)
{
    mcq_vec2 c;
    c.x = cospi(2.0 * u);
    c.y = sinpi(2.0 * u);
    return c;
}

MCQ_INLINE mcq_real mcq_azimuth_unit_(mcq_real x, mcq_real y)
{
    const mcq_real t = 0.5 * atan2pi(y, x);
    return mcq_clamp_unit(mcq_select_real(t, t + 1.0, (mcq_mask)(t < 0.0)));
}

/* The direction with cos(theta) = z and azimuth 2 pi u. sin(theta) from (1 - z)(1 + z),
 * not 1 - z^2, which loses the digits of directions near the poles. */
MCQ_INLINE mcq_vec3 mcq_direction_(mcq_real z, mcq_real u)
{
    mcq_real s2 = (1.0 - z) * (1.0 + z);
    s2 = mcq_select_real(s2, (mcq_real)0.0, (mcq_mask)(s2 < 0.0));
    const mcq_real s = sqrt(s2);
    const mcq_vec2 c = mcq_unit_circle_(u);
    mcq_vec3 w;
    w.x = s * c.x;
    w.y = s * c.y;
    w.z = z;
    return w;
}

/* Shared by both disk maps: uniform on the unit disk, density 1 / pi with respect to area. */
MCQ_INLINE mcq_real mcq_unit_disk_pdf_(mcq_vec2 p)
{
    const mcq_mask inside = (mcq_mask)(p.x * p.x + p.y * p.y <= 1.0 + MCQ_WARP_SLACK);
    return mcq_select_real((mcq_real)0.0, (mcq_real)MCQ_INV_PI, inside);
}

/* ---- disk_polar: r = sqrt(u0), phi = 2 pi u1 -----------------------------------------
 * Area-preserving but it squeezes the square's strata into thin wedges near the centre;
 * concentric_disk distorts less (what matters to stratified and QMC points). */
MCQ_INLINE mcq_vec2 mcq_sample_disk_polar(mcq_real u0, mcq_real u1)
{
    const mcq_real r = sqrt(u0);
    mcq_vec2 p = mcq_unit_circle_(u1);
    p.x *= r;
    p.y *= r;
    return p;
}

MCQ_INLINE mcq_real mcq_disk_polar_pdf(mcq_vec2 p) { return mcq_unit_disk_pdf_(p); }

MCQ_INLINE mcq_vec2 mcq_invert_disk_polar(mcq_vec2 p)
{
    mcq_vec2 u;
    u.x = mcq_clamp_unit(p.x * p.x + p.y * p.y);
    u.y = mcq_azimuth_unit_(p.x, p.y);
    return u;
}

/* ---- concentric_disk (Shirley & Chiu 1997) ---------------------------------------------
 * Concentric squares of [-1, 1]^2 go to concentric circles, so strata keep their aspect
 * ratio. In the x-major wedges (|a| > |b|) the radius is a and the angle pi/4 b/a; in the
 * y-major ones the radius is b and the angle pi/2 - pi/4 a/b. Only the centre has a zero
 * radius, and there the ratio is taken as 0 (dividing by 1), so u = (1/2, 1/2) maps to
 * (0, 0) rather than to 0/0. */
MCQ_INLINE mcq_vec2 mcq_sample_concentric_disk(mcq_real u0, mcq_real u1)
{
    const mcq_real a = 2.0 * u0 - 1.0, b = 2.0 * u1 - 1.0;
    const mcq_mask x_major = (mcq_mask)(mcq_fabs(a) > mcq_fabs(b));
    const mcq_real r = mcq_select_real(b, a, x_major);
    const mcq_real other = mcq_select_real(a, b, x_major);
    const mcq_real ratio = other / mcq_select_real(r, (mcq_real)1.0, (mcq_mask)(r == 0.0));
    /* angle in units of pi */
    const mcq_real t = mcq_select_real(0.5 - 0.25 * ratio, 0.25 * ratio, x_major);
    mcq_vec2 p;
    p.x = r * cospi(t);
    p.y = r * sinpi(t);
    return p;
}

MCQ_INLINE mcq_real mcq_concentric_disk_pdf(mcq_vec2 p) { return mcq_unit_disk_pdf_(p); }

/* In both wedges the ratio is 4/pi atan(minor / major) (for y-major wedges
 * x / y = tan(pi/4 a/b)) and the signed radius carries the sign of the major coordinate. */
MCQ_INLINE mcq_vec2 mcq_invert_concentric_disk(mcq_vec2 p)
{
    const mcq_real rho = sqrt(p.x * p.x + p.y * p.y);
    const mcq_mask x_major = (mcq_mask)(mcq_fabs(p.x) > mcq_fabs(p.y));
    const mcq_real major = mcq_select_real(p.y, p.x, x_major);
    const mcq_real minor = mcq_select_real(p.x, p.y, x_major);
    const mcq_real r = mcq_select_real(rho, -rho, (mcq_mask)(major < 0.0));
    const mcq_real ratio =
        4.0 * atanpi(minor / mcq_select_real(major, (mcq_real)1.0, (mcq_mask)(major == 0.0)));
    const mcq_real other = r * ratio;
    mcq_vec2 u;
    u.x = mcq_clamp_unit(0.5 * (mcq_select_real(other, r, x_major) + 1.0));
    u.y = mcq_clamp_unit(0.5 * (mcq_select_real(r, other, x_major) + 1.0));
    return u;
}

/* ---- uniform_hemisphere (z >= 0): z = u0 ----------------------------------------------
 * Archimedes: z is uniform on a sphere's zone, so the inverse is u0 = z. */
MCQ_INLINE mcq_vec3 mcq_sample_uniform_hemisphere(mcq_real u0, mcq_real u1)
{
    return mcq_direction_(u0, u1);
}

MCQ_INLINE mcq_real mcq_uniform_hemisphere_pdf(mcq_real cos_theta)
{
    return mcq_select_real((mcq_real)0.0, (mcq_real)MCQ_INV_2PI, (mcq_mask)(cos_theta >= 0.0));
}

MCQ_INLINE mcq_vec2 mcq_invert_uniform_hemisphere(mcq_vec3 w)
{
    mcq_vec2 u;
    u.x = mcq_clamp_unit(w.z);
    u.y = mcq_azimuth_unit_(w.x, w.y);
    return u;
}

/* ---- cosine_hemisphere: the concentric disk lifted onto the hemisphere (Malley) --------
 * Projecting uniform disk points up gives density cos(theta) / pi in solid angle, and
 * the concentric map keeps strata compact. max(0, .) because x^2 + y^2 may round above 1. */
MCQ_INLINE mcq_vec3 mcq_sample_cosine_hemisphere(mcq_real u0, mcq_real u1)
{
    const mcq_vec2 d = mcq_sample_concentric_disk(u0, u1);
    const mcq_real z2 = 1.0 - d.x * d.x - d.y * d.y;
    mcq_vec3 w;
    w.x = d.x;
    w.y = d.y;
    w.z = sqrt(mcq_select_real(z2, (mcq_real)0.0, (mcq_mask)(z2 < 0.0)));
    return w;
}

MCQ_INLINE mcq_real mcq_cosine_hemisphere_pdf(mcq_real cos_theta)
{
    return mcq_select_real(cos_theta * MCQ_INV_PI, (mcq_real)0.0, (mcq_mask)(cos_theta < 0.0));
}

MCQ_INLINE mcq_vec2 mcq_invert_cosine_hemisphere(mcq_vec3 w)
{
    mcq_vec2 d;
    d.x = w.x;
    d.y = w.y;
    return mcq_invert_concentric_disk(d);
}

/* ---- uniform_sphere: z = 1 - 2 u0 ------------------------------------------------------ */
MCQ_INLINE mcq_vec3 mcq_sample_uniform_sphere(mcq_real u0, mcq_real u1)
{
    return mcq_direction_(1.0 - 2.0 * u0, u1);
}

MCQ_INLINE mcq_real mcq_uniform_sphere_pdf(void) { return (mcq_real)MCQ_INV_4PI; }

MCQ_INLINE mcq_vec2 mcq_invert_uniform_sphere(mcq_vec3 w)
{
    mcq_vec2 u;
    u.x = mcq_clamp_unit(0.5 * (1.0 - w.z));
    u.y = mcq_azimuth_unit_(w.x, w.y);
    return u;
}

/* ---- uniform_cone around +z with cos(theta) >= cos_theta_max ---------------------------
 * cos(theta) uniform on [cos_theta_max, 1] (pbrt-v4's form, exact at both ends); the
 * solid angle is 2 pi (1 - cos_theta_max). cos_theta_max = 1 (an empty cone) has an
 * infinite pdf: the caller treats it as a delta. */
MCQ_INLINE mcq_vec3 mcq_sample_uniform_cone(mcq_real u0, mcq_real u1, double cos_theta_max)
{
    return mcq_direction_((1.0 - u0) + u0 * cos_theta_max, u1);
}

MCQ_INLINE mcq_real mcq_uniform_cone_pdf(mcq_real cos_theta, double cos_theta_max)
{
    const mcq_mask inside = (mcq_mask)(cos_theta >= cos_theta_max - MCQ_WARP_SLACK);
    return mcq_select_real((mcq_real)0.0,
                           (mcq_real)(MCQ_INV_2PI / (1.0 - cos_theta_max)), inside);
}

MCQ_INLINE mcq_vec2 mcq_invert_uniform_cone(mcq_vec3 w, double cos_theta_max)
{
    mcq_vec2 u;
    u.x = mcq_clamp_unit((1.0 - w.z) / (1.0 - cos_theta_max));
    u.y = mcq_azimuth_unit_(w.x, w.y);
    return u;
}

/* ======================================================================================
 * Rejection
 * ====================================================================================== */

/* Most candidates a rejection sampler reads per point (a compile-time bound, so the loop
 * over candidates has a fixed trip count and lanes stay in lockstep). */
#ifndef MCQ_REJECT_MAX
#define MCQ_REJECT_MAX 32
#endif

/* ---- disk_rejection: the unit disk from candidates in [-1, 1)^2 -------------------------
 * u holds n candidate pairs (u[2k], u[2k + 1]), n <= MCQ_REJECT_MAX (more are ignored);
 * candidate k maps to (2 u[2k] - 1, 2 u[2k + 1] - 1) and the first inside the disk is
 * returned, with *draws = its index + 1 (lane-wise). A candidate is accepted with
 * probability pi/4, so E[draws] = 4/pi ~ 1.27.
 * Fallback: when all n candidates miss (probability q = (1 - pi/4)^n: 0.21 for n = 1,
 * 2.0e-11 for n = 16, 4.1e-22 for n = 32), the concentric map of the last candidate is
 * returned and *draws = n. Conditioned on missing, that candidate lies in the corners and
 * its image is not uniform, so the output law is (1 - q) uniform + q (something else):
 * its total variation distance from uniform is at most q, and the bias of E[f] for
 * |f| <= B is at most 2 q B (below double rounding for n = 32).
 * The pdf is the uniform disk's; the inverse gives the candidate that is accepted at the
 * first draw, one of the many preimages. */
MCQ_INLINE mcq_vec2 mcq_sample_disk_rejection(const mcq_real *u, uint n, mcq_long *draws)
{
    n = n < MCQ_REJECT_MAX ? n : MCQ_REJECT_MAX;
    mcq_mask accepted = (mcq_mask)0;
    mcq_vec2 p;
    p.x = (mcq_real)0.0;
    p.y = (mcq_real)0.0;
    mcq_long used = (mcq_long)(long)n;
    for (uint k = 0; k < n; ++k) {
        const mcq_real x = 2.0 * u[2 * k] - 1.0, y = 2.0 * u[2 * k + 1] - 1.0;
        const mcq_mask take = (mcq_mask)(x * x + y * y < 1.0) & (mcq_mask)(accepted == 0);
        p.x = mcq_select_real(p.x, x, take);
        p.y = mcq_select_real(p.y, y, take);
        used = take ? (mcq_long)(long)(k + 1) : used;
        accepted |= take;
        if (mcq_all_mask(accepted)) break;
    }
    if (n > 0 && !mcq_all_mask(accepted)) {
        const mcq_vec2 c = mcq_sample_concentric_disk(u[2 * n - 2], u[2 * n - 1]);
        p.x = mcq_select_real(c.x, p.x, accepted);
        p.y = mcq_select_real(c.y, p.y, accepted);
    }
    *draws = used;
    return p;
}

MCQ_INLINE mcq_real mcq_disk_rejection_pdf(mcq_vec2 p) { return mcq_unit_disk_pdf_(p); }

MCQ_INLINE mcq_vec2 mcq_invert_disk_rejection(mcq_vec2 p)
{
    mcq_vec2 u;
    u.x = mcq_clamp_unit(0.5 * (p.x + 1.0));
    u.y = mcq_clamp_unit(0.5 * (p.y + 1.0));
    return u;
}

/* ---- a bounded pdf on [0, 1] by rejection ----------------------------------------------
 * MCQ_DEFINE_REJECT_SAMPLER(NAME, PDF) defines
 *     mcq_real NAME(const mcq_real *u, uint n, double m, mcq_long *draws)
 * for a function-like macro or function PDF(x) over mcq_real with 0 <= PDF(x) <= m on
 * [0, 1]. PDF need not be normalised: the samples have density PDF / int_0^1 PDF, and a
 * candidate pair (x, v) = (u[2k], u[2k + 1]) is accepted when v m < PDF(x), with
 * probability int PDF / m. As for the disk, the first accepted x is returned with
 * *draws = its index + 1; when none of the n <= MCQ_REJECT_MAX candidates is accepted the
 * last x is returned with *draws = n, a fallback of probability
 * q = (1 - int PDF / m)^n whose total variation distance from the target is at most q.
 * There is no inverse (rejection is many-to-one) and the pdf is the caller's PDF,
 * normalised.
 * Defining MCQ_REJECT_PDF(x) before including this header instantiates
 * mcq_sample_reject_pdf with it. */
#define MCQ_DEFINE_REJECT_SAMPLER(NAME, PDF)                                              \
    MCQ_INLINE mcq_real NAME(const mcq_real *u, uint n, double m, mcq_long *draws)         \
    {                                                                                      \
        n = n < MCQ_REJECT_MAX ? n : MCQ_REJECT_MAX;                                       \
        mcq_mask accepted = (mcq_mask)0;                                                   \
        mcq_real x = (mcq_real)0.0;                                                        \
        mcq_long used = (mcq_long)(long)n;                                                 \
        for (uint k = 0; k < n; ++k) {                                                     \
            const mcq_real xk = u[2 * k];                                                  \
            const mcq_mask take =                                                          \
                (mcq_mask)(u[2 * k + 1] * m < PDF(xk)) & (mcq_mask)(accepted == 0);        \
            x = mcq_select_real(x, xk, take);                                              \
            used = take ? (mcq_long)(long)(k + 1) : used;                                  \
            accepted |= take;                                                              \
            if (mcq_all_mask(accepted)) break;                                             \
        }                                                                                  \
        if (n > 0) x = mcq_select_real(u[2 * n - 2], x, accepted);                         \
        *draws = used;                                                                     \
        return x;                                                                          \
    }

#ifdef MCQ_REJECT_PDF
MCQ_DEFINE_REJECT_SAMPLER(mcq_sample_reject_pdf, MCQ_REJECT_PDF)
#endif

/* ======================================================================================
 * Multiple importance sampling (Veach 1997, ch. 9)
 * ====================================================================================== */

/* The weight of strategy f against g for the weighted densities f = nf f_pdf and
 * g = ng g_pdf, beta = 1 (balance) or 2 (power): w = f^b / (f^b + g^b), computed through
 * the ratio t = min / max in [0, 1] as 1 / (1 + t^b) or t^b / (1 + t^b), so no power can
 * overflow (pdfs of near-deltas reach 1e200) and:
 *   both zero -> 0 (not 0/0: nothing can sample the point, the sample contributes 0);
 *   f infinite (a delta) and g finite -> 1, and g infinite -> 0;
 *   both infinite -> 1/2, so the two weights still sum to one. */
MCQ_INLINE mcq_real mcq_mis_weight_(int nf, mcq_real f_pdf, int ng, mcq_real g_pdf, int beta)
{
    const mcq_real f = (double)nf * f_pdf, g = (double)ng * g_pdf;
    const mcq_mask f_major = (mcq_mask)(f >= g);
    const mcq_real hi = mcq_select_real(g, f, f_major);
    const mcq_real lo = mcq_select_real(f, g, f_major);
    const mcq_mask none = (mcq_mask)(hi == 0.0);
    mcq_real t = lo / mcq_select_real(hi, (mcq_real)1.0, none);
    t = mcq_select_real(t, (mcq_real)1.0, (mcq_mask)(lo > MCQ_DBL_MAX));
    const mcq_real tb = beta == 2 ? t * t : t;
    const mcq_real w = mcq_select_real(tb / (1.0 + tb), 1.0 / (1.0 + tb), f_major);
    return mcq_select_real(w, (mcq_real)0.0, none);
}

MCQ_INLINE mcq_real mcq_balance_heuristic(int nf, mcq_real f_pdf, int ng, mcq_real g_pdf)
{
    return mcq_mis_weight_(nf, f_pdf, ng, g_pdf, 1);
}

MCQ_INLINE mcq_real mcq_power_heuristic(int nf, mcq_real f_pdf, int ng, mcq_real g_pdf)
{
    return mcq_mis_weight_(nf, f_pdf, ng, g_pdf, 2);
}

#endif /* MCQ_WARPS_H */
