/* mcq_common.h: lane types, integer-to-float conversion, hashing and compensated
 * summation shared by every mcqcl kernel.
 *
 * A work-item handles MCQ_W lanes at once (MCQ_W in 1, 2, 4, 8, 16): every lane walks its
 * own aligned block of indices and all lanes take the same control path, so PoCL emits
 * vector code (see PERF_NOTES: explicit lanes were ~5x faster than scalar work-items).
 * Code is written once over the lane types mcq_real / mcq_ulong / mcq_uint / mcq_long.
 */
#ifndef MCQ_COMMON_H
#define MCQ_COMMON_H

#pragma OPENCL EXTENSION cl_khr_fp64 : enable

#ifndef MCQ_W
#define MCQ_W 1
#endif

#define MCQ_CAT_(a, b) a##b
#define MCQ_CAT(a, b) MCQ_CAT_(a, b)

#if MCQ_W == 1
typedef double mcq_real;
typedef ulong mcq_ulong;
typedef long mcq_long;
typedef uint mcq_uint;
typedef long mcq_mask; /* result type of a comparison of mcq_real: 0 / 1 for scalars */
#define mcq_convert_real_ulong(x) ((double)(x))
#define mcq_convert_real_long(x) ((double)(x))
#define mcq_convert_real_uint(x) ((double)(x))
#define mcq_convert_uint(x) ((uint)(x))
#define mcq_convert_ulong(x) ((ulong)(x))
#define mcq_convert_long(x) ((long)(x))
#define MCQ_ANY(c) (c)
#define MCQ_LANE_IOTA ((ulong)0)
#else
typedef MCQ_CAT(double, MCQ_W) mcq_real;
typedef MCQ_CAT(ulong, MCQ_W) mcq_ulong;
typedef MCQ_CAT(long, MCQ_W) mcq_long;
typedef MCQ_CAT(uint, MCQ_W) mcq_uint;
typedef MCQ_CAT(long, MCQ_W) mcq_mask; /* vector comparisons give -1 / 0 */
#define mcq_convert_real_ulong(x) MCQ_CAT(convert_double, MCQ_W)(x)
#define mcq_convert_real_long(x) MCQ_CAT(convert_double, MCQ_W)(x)
#define mcq_convert_real_uint(x) MCQ_CAT(convert_double, MCQ_W)(x)
#define mcq_convert_uint(x) MCQ_CAT(convert_uint, MCQ_W)(x)
#define mcq_convert_ulong(x) MCQ_CAT(convert_ulong, MCQ_W)(x)
#define mcq_convert_long(x) MCQ_CAT(convert_long, MCQ_W)(x)
#define MCQ_ANY(c) any(c)
#if MCQ_W == 2
#define MCQ_LANE_IOTA ((ulong2)(0, 1))
#elif MCQ_W == 4
#define MCQ_LANE_IOTA ((ulong4)(0, 1, 2, 3))
#elif MCQ_W == 8
#define MCQ_LANE_IOTA ((ulong8)(0, 1, 2, 3, 4, 5, 6, 7))
#elif MCQ_W == 16
#define MCQ_LANE_IOTA ((ulong16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#else
#error "MCQ_W must be 1, 2, 4, 8 or 16"
#endif
#endif

/* Largest double below one: every sampler clamps to it, so no point ever equals 1. */
#define MCQ_ONE_MINUS_EPS 0x1.fffffffffffffp-1

/* The top 53 bits of a 64-bit fixed-point fraction as a double in [0, 1): exact, and
 * below one by construction (at most 1 - 2^-53). */
inline mcq_real mcq_u64_to_unit(mcq_ulong v)
{
    return mcq_convert_real_long(mcq_convert_long(v >> 11)) * 0x1p-53;
}

inline mcq_real mcq_clamp_unit(mcq_real x)
{
    return fmin(x, (mcq_real)MCQ_ONE_MINUS_EPS);
}

/* ---- hashing ---------------------------------------------------------------------- */
/* 64-bit finalizer (splitmix64 / Stafford mix13): derives per-(seed, trial, dimension)
 * randomization parameters. Scalar: parameters are the same in every lane. */
inline ulong mcq_mix64(ulong z)
{
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9UL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebUL;
    return z ^ (z >> 31);
}

/* Independent stream `tag` of the randomization of (seed, trial, dimension j). */
inline ulong mcq_hash4(ulong seed, uint trial, uint j, uint tag)
{
    ulong h = mcq_mix64(seed ^ 0x9e3779b97f4a7c15UL);
    h = mcq_mix64(h ^ ((ulong)trial << 32 | (ulong)tag));
    return mcq_mix64(h ^ (ulong)j * 0xd1b54a32d192ed03UL);
}

/* 32-bit lane-wise hash for values that differ per lane. */
inline mcq_uint mcq_hash32(mcq_uint x)
{
    x ^= x >> 16; x *= 0x21f0aaadu;
    x ^= x >> 15; x *= 0x735a2d97u;
    x ^= x >> 15;
    return x;
}

inline mcq_uint mcq_reverse_bits32(mcq_uint x)
{
    x = ((x >> 1) & 0x55555555u) | ((x & 0x55555555u) << 1);
    x = ((x >> 2) & 0x33333333u) | ((x & 0x33333333u) << 2);
    x = ((x >> 4) & 0x0f0f0f0fu) | ((x & 0x0f0f0f0fu) << 4);
    x = ((x >> 8) & 0x00ff00ffu) | ((x & 0x00ff00ffu) << 8);
    return (x >> 16) | (x << 16);
}

/* ---- compensated summation (Neumaier) ------------------------------------------------ */
/* s + c carries the running sum; c collects the rounding error of every addition.
 * Built without -cl-fast-relaxed-math / -cl-unsafe-math-optimizations, which would
 * re-associate the compensation away. */
inline void mcq_neumaier_add(mcq_real *s, mcq_real *c, mcq_real x)
{
    mcq_real t = *s + x;
    mcq_real big = select(x, *s, (mcq_mask)(fabs(*s) >= fabs(x)) );
    mcq_real small = select(*s, x, (mcq_mask)(fabs(*s) >= fabs(x)) );
    *c += (big - t) + small;
    *s = t;
}


/* ---- what a sampler sees of its launch ------------------------------------------------ */
/* Numbers arrive as kernel arguments; a sampler reads only what it needs. */
typedef struct {
    ulong seed;                   /* study seed */
    uint trial;                   /* which randomization */
    uint d;                       /* dimension (runtime; MCQ_D is the compile-time one) */
    ulong n;                      /* size of the point set (fixed-size designs) */
    ulong k;                      /* strata per axis (jittered) */
    __global const ulong *table;  /* sampler tables: Sobol direction numbers, primes */
} mcq_ctx;

#endif /* MCQ_COMMON_H */
