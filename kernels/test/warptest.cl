/* warptest.cl: exposes the warps of warps.h to the tests (tests/test_warps.py), which
 * check them against SciPy: each kernel applies one family to arrays of inputs.
 *
 * Arrays are component-major, (components, n): component c of item i is at c * n + i, so
 * a work-item loads its MCQ_W consecutive items of a component with one vloadN. n is a
 * multiple of MCQ_W and the global size is n / MCQ_W. Scalar parameters (which warp, its
 * parameters) are arguments, so one build serves every warp. */

/* The test pdf of the rejection sampler: the symmetric triangle on [0, 1], peak 2 at 1/2. */
#define MCQ_REJECT_PDF(x) (2.0 - 4.0 * mcq_fabs((x) - 0.5))
#include "warps.h"

/* Warp ids of mcq_warp_apply / _invert / _pdf (the tests read them from this file). */
#define MCQ_WARP_EXPONENTIAL 0         /* p0 = rate */
#define MCQ_WARP_AFFINE 1              /* p0, p1 = a, b */
#define MCQ_WARP_NORMAL 2
#define MCQ_WARP_DISK_POLAR 3
#define MCQ_WARP_CONCENTRIC_DISK 4
#define MCQ_WARP_UNIFORM_HEMISPHERE 5
#define MCQ_WARP_COSINE_HEMISPHERE 6
#define MCQ_WARP_UNIFORM_SPHERE 7
#define MCQ_WARP_UNIFORM_CONE 8        /* p0 = cos_theta_max */
#define MCQ_WARP_POWER 9               /* p0 = exponent a */

#if MCQ_W == 1
#define MCQ_LOAD(p, g) ((p)[g])
#define MCQ_STORE(v, p, g) ((p)[g] = (v))
#else
#define MCQ_LOAD(p, g) MCQ_CAT(vload, MCQ_W)(g, p)
#define MCQ_STORE(v, p, g) MCQ_CAT(vstore, MCQ_W)(v, g, p)
#endif

/* The pdf of warp `which` at the point (x, y, z) of its domain: 1-D warps read x, disks
 * (x, y), directions z = cos(theta). */
MCQ_INLINE mcq_real mcq_warptest_pdf_(uint which, double p0, double p1, mcq_vec3 w)
{
    mcq_vec2 d;
    d.x = w.x;
    d.y = w.y;
    switch (which) {
    case MCQ_WARP_EXPONENTIAL: return mcq_exponential_pdf(w.x, p0);
    case MCQ_WARP_AFFINE: return mcq_affine_pdf(w.x, p0, p1);
    case MCQ_WARP_POWER: return mcq_power_pdf(w.x, p0);
    case MCQ_WARP_NORMAL: return mcq_normal_pdf(w.x);
    case MCQ_WARP_DISK_POLAR: return mcq_disk_polar_pdf(d);
    case MCQ_WARP_CONCENTRIC_DISK: return mcq_concentric_disk_pdf(d);
    case MCQ_WARP_UNIFORM_HEMISPHERE: return mcq_uniform_hemisphere_pdf(w.z);
    case MCQ_WARP_COSINE_HEMISPHERE: return mcq_cosine_hemisphere_pdf(w.z);
    case MCQ_WARP_UNIFORM_SPHERE: return mcq_uniform_sphere_pdf();
    case MCQ_WARP_UNIFORM_CONE: return mcq_uniform_cone_pdf(w.z, p0);
    default: return (mcq_real)NAN;
    }
}

MCQ_INLINE mcq_vec3 mcq_vec3_from_disk_(mcq_vec2 d)
{
    mcq_vec3 w;
    w.x = d.x;
    w.y = d.y;
    w.z = (mcq_real)0.0;
    return w;
}

MCQ_INLINE mcq_vec3 mcq_vec3_from_x_(mcq_real x)
{
    mcq_vec3 w;
    w.x = x;
    w.y = (mcq_real)0.0;
    w.z = (mcq_real)0.0;
    return w;
}

/* out = (x, y, z, pdf at the sample) of warp `which` at u. */
__kernel void mcq_warp_apply(const uint which,               /* MCQ_WARP_* */
                             const double p0, const double p1, /* warp parameters */
                             const ulong n,                    /* items */
                             __global const double *u,         /* (2, n) uniforms */
                             __global double *out)             /* (4, n) x, y, z, pdf */
{
    const size_t g = get_global_id(0);
    const mcq_real u0 = MCQ_LOAD(u, g), u1 = MCQ_LOAD(u + n, g);
    mcq_vec3 w;
    switch (which) {
    case MCQ_WARP_EXPONENTIAL: w = mcq_vec3_from_x_(mcq_sample_exponential(u0, p0)); break;
    case MCQ_WARP_AFFINE: w = mcq_vec3_from_x_(mcq_sample_affine(u0, p0, p1)); break;
    case MCQ_WARP_POWER: w = mcq_vec3_from_x_(mcq_sample_power(u0, p0)); break;
    case MCQ_WARP_NORMAL: w = mcq_vec3_from_x_(mcq_sample_normal(u0)); break;
    case MCQ_WARP_DISK_POLAR: w = mcq_vec3_from_disk_(mcq_sample_disk_polar(u0, u1)); break;
    case MCQ_WARP_CONCENTRIC_DISK:
        w = mcq_vec3_from_disk_(mcq_sample_concentric_disk(u0, u1)); break;
    case MCQ_WARP_UNIFORM_HEMISPHERE: w = mcq_sample_uniform_hemisphere(u0, u1); break;
    case MCQ_WARP_COSINE_HEMISPHERE: w = mcq_sample_cosine_hemisphere(u0, u1); break;
    case MCQ_WARP_UNIFORM_SPHERE: w = mcq_sample_uniform_sphere(u0, u1); break;
    case MCQ_WARP_UNIFORM_CONE: w = mcq_sample_uniform_cone(u0, u1, p0); break;
    default: w = mcq_vec3_from_x_((mcq_real)NAN);
    }
    MCQ_STORE(w.x, out, g);
    MCQ_STORE(w.y, out + n, g);
    MCQ_STORE(w.z, out + 2 * n, g);
    MCQ_STORE(mcq_warptest_pdf_(which, p0, p1, w), out + 3 * n, g);
}

/* u = the inverse of warp `which` at the point (x, y, z). */
__kernel void mcq_warp_invert(const uint which, const double p0, const double p1,
                              const ulong n,
                              __global const double *x,   /* (3, n) points */
                              __global double *u)         /* (2, n) uniforms */
{
    const size_t g = get_global_id(0);
    mcq_vec3 w;
    w.x = MCQ_LOAD(x, g);
    w.y = MCQ_LOAD(x + n, g);
    w.z = MCQ_LOAD(x + 2 * n, g);
    mcq_vec2 d;
    d.x = w.x;
    d.y = w.y;
    mcq_vec2 r;
    r.y = (mcq_real)0.0;
    switch (which) {
    case MCQ_WARP_EXPONENTIAL: r.x = mcq_invert_exponential(w.x, p0); break;
    case MCQ_WARP_AFFINE: r.x = mcq_invert_affine(w.x, p0, p1); break;
    case MCQ_WARP_POWER: r.x = mcq_invert_power(w.x, p0); break;
    case MCQ_WARP_NORMAL: r.x = mcq_invert_normal(w.x); break;
    case MCQ_WARP_DISK_POLAR: r = mcq_invert_disk_polar(d); break;
    case MCQ_WARP_CONCENTRIC_DISK: r = mcq_invert_concentric_disk(d); break;
    case MCQ_WARP_UNIFORM_HEMISPHERE: r = mcq_invert_uniform_hemisphere(w); break;
    case MCQ_WARP_COSINE_HEMISPHERE: r = mcq_invert_cosine_hemisphere(w); break;
    case MCQ_WARP_UNIFORM_SPHERE: r = mcq_invert_uniform_sphere(w); break;
    case MCQ_WARP_UNIFORM_CONE: r = mcq_invert_uniform_cone(w, p0); break;
    default: r.x = (mcq_real)NAN;
    }
    MCQ_STORE(r.x, u, g);
    MCQ_STORE(r.y, u + n, g);
}

/* pdf = the density of warp `which` at the point (x, y, z). */
__kernel void mcq_warp_pdf(const uint which, const double p0, const double p1,
                           const ulong n,
                           __global const double *x,   /* (3, n) points */
                           __global double *pdf)       /* (n) densities */
{
    const size_t g = get_global_id(0);
    mcq_vec3 w;
    w.x = MCQ_LOAD(x, g);
    w.y = MCQ_LOAD(x + n, g);
    w.z = MCQ_LOAD(x + 2 * n, g);
    MCQ_STORE(mcq_warptest_pdf_(which, p0, p1, w), pdf, g);
}

/* out = (x, pdf) sampled from the tabulated pdf of k bins at u. */
__kernel void mcq_tabulated_apply(const uint k, const ulong n,
                                  __global const double *cdf,   /* (k + 1) CDF at the edges */
                                  __global const double *u,     /* (n) uniforms */
                                  __global double *out)         /* (2, n) x, pdf */
{
    const size_t g = get_global_id(0);
    mcq_real pdf;
    const mcq_real x = mcq_sample_tabulated(MCQ_LOAD(u, g), cdf, k, &pdf);
    MCQ_STORE(x, out, g);
    MCQ_STORE(pdf, out + n, g);
}

/* out = (pdf, CDF) of the tabulated pdf at x. */
__kernel void mcq_tabulated_eval(const uint k, const ulong n,
                                 __global const double *cdf,    /* (k + 1) */
                                 __global const double *x,      /* (n) points */
                                 __global double *out)          /* (2, n) pdf, CDF */
{
    const size_t g = get_global_id(0);
    const mcq_real xv = MCQ_LOAD(x, g);
    MCQ_STORE(mcq_tabulated_pdf(xv, cdf, k), out, g);
    MCQ_STORE(mcq_invert_tabulated(xv, cdf, k), out + n, g);
}

/* Reads k <= MCQ_REJECT_MAX candidate pairs of item g: pair c is rows 2c, 2c + 1. */
MCQ_INLINE uint mcq_load_candidates_(uint k, ulong n, __global const double *cand, size_t g,
                                     mcq_real *u)
{
    k = k < MCQ_REJECT_MAX ? k : MCQ_REJECT_MAX;
    for (uint c = 0; c < 2 * k; ++c) u[c] = MCQ_LOAD(cand + c * n, g);
    return k;
}

/* out = (x, y, draws) of the disk by rejection from k candidate pairs per item. */
__kernel void mcq_reject_disk_apply(const uint k, const ulong n,
                                    __global const double *cand,   /* (2k, n) candidates */
                                    __global double *out)          /* (3, n) x, y, draws */
{
    const size_t g = get_global_id(0);
    mcq_real u[2 * MCQ_REJECT_MAX];
    const uint kk = mcq_load_candidates_(k, n, cand, g, u);
    mcq_long draws;
    const mcq_vec2 p = mcq_sample_disk_rejection(u, kk, &draws);
    MCQ_STORE(p.x, out, g);
    MCQ_STORE(p.y, out + n, g);
    MCQ_STORE(mcq_convert_real_long(draws), out + 2 * n, g);
}

/* out = (x, draws) of MCQ_REJECT_PDF (the triangle) by rejection under the bound m. */
__kernel void mcq_reject_pdf_apply(const uint k, const double m, const ulong n,
                                   __global const double *cand,    /* (2k, n) candidates */
                                   __global double *out)           /* (2, n) x, draws */
{
    const size_t g = get_global_id(0);
    mcq_real u[2 * MCQ_REJECT_MAX];
    const uint kk = mcq_load_candidates_(k, n, cand, g, u);
    mcq_long draws;
    const mcq_real x = mcq_sample_reject_pdf(u, kk, m, &draws);
    MCQ_STORE(x, out, g);
    MCQ_STORE(mcq_convert_real_long(draws), out + n, g);
}

/* out = (balance, power) weights of strategy f for sample counts nf, ng. */
__kernel void mcq_mis_apply(const int nf, const int ng, const ulong n,
                            __global const double *pdfs,   /* (2, n) f_pdf, g_pdf */
                            __global double *out)          /* (2, n) balance, power */
{
    const size_t g = get_global_id(0);
    const mcq_real f = MCQ_LOAD(pdfs, g), gp = MCQ_LOAD(pdfs + n, g);
    MCQ_STORE(mcq_balance_heuristic(nf, f, ng, gp), out, g);
    MCQ_STORE(mcq_power_heuristic(nf, f, ng, gp), out + n, g);
}
