/* mcq_common.h: lane types, integer-to-float conversion, hashing, compensated
 * summation and inline math shared by every mcqcl kernel.
 *
 * A work-item handles MCQ_W lanes at once (MCQ_W in 1, 2, 4, 8, 16): every lane walks its
 * own aligned block of indices and all lanes take the same control path, so PoCL emits
 * vector code (measured: explicit lanes ran ~5x faster than scalar work-items).
 * Code is written once over the lane types mcq_real / mcq_ulong / mcq_uint / mcq_long.
 *
 * Hot loops use operators, as_type() and the helpers below rather than OpenCL builtins
 * (fabs, select, fmin, exp, any, ...). PoCL's builtins live in a kernel library that is
 * linked as separate functions; when LLVM will not inline them (PoCL 3.0 on a host it
 * names "rocketlake" cannot: the library is built for skylake-avx512, whose +clwb the
 * kernel's target lacks) every call spills all vector registers. Operators always
 * compile inline.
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
#define mcq_as_real(x) as_double(x)
#define mcq_as_long(x) as_long(x)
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
#define mcq_as_real(x) MCQ_CAT(as_double, MCQ_W)(x)
#define mcq_as_long(x) MCQ_CAT(as_long, MCQ_W)(x)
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

/* log2 of the summation block: a lane sums 2^MCQ_LOG2_BLOCK consecutive indices, in
 * order (the generated prelude passes mcqcl.codegen.LOG2_BLOCK). Streams size their
 * per-block tables by it. */
#ifndef MCQ_LOG2_BLOCK
#define MCQ_LOG2_BLOCK 12
#endif
#define MCQ_BLOCK (1u << MCQ_LOG2_BLOCK)

/* Functions on the per-sample path are forced inline: PoCL's inliner leaves a function
 * called from more than one place out of line, and then the stream state round-trips
 * through memory at every step. */
#define MCQ_INLINE inline __attribute__((always_inline))

/* Loops over the compile-time dimension are unrolled (PoCL leaves them rolled, with the
 * point on the stack) while the unrolled body stays small. */
#if defined(MCQ_D) && MCQ_D <= 32
#define MCQ_UNROLL_D _Pragma("unroll")
#else
#define MCQ_UNROLL_D
#endif

/* ---- inline replacements for builtins (see the header comment) --------------------- */
/* Lane-wise c ? b : a for a mask from a comparison of mcq_real (select(a, b, c)). */
#define mcq_select_real(a, b, c) ((c) ? (b) : (a))

MCQ_INLINE mcq_real mcq_fabs(mcq_real x)
{
    return mcq_as_real(mcq_as_long(x) & (mcq_long)0x7fffffffffffffffL);
}

/* Reductions of lane masks without the builtins all() / any(): the halves are combined
 * down to one scalar by swizzles, which compile inline. mcq_all_uint_mask / mcq_any_uint_mask
 * take a comparison of mcq_uint values, mcq_any_mask one of mcq_ulong or mcq_real values. */
#if MCQ_W == 1
typedef int mcq_uint_mask;
#define mcq_all_uint_mask(c) ((c) != 0)
#define mcq_any_uint_mask(c) ((c) != 0)
#define mcq_any_mask(c) ((c) != 0)
#else
typedef MCQ_CAT(int, MCQ_W) mcq_uint_mask;
#if MCQ_W == 16
#define MCQ_REDUCE_LANES(T, c, op)                                                      \
    const MCQ_CAT(T, 8) c8 = c.lo op c.hi; const MCQ_CAT(T, 4) c4 = c8.lo op c8.hi;    \
    const MCQ_CAT(T, 2) c2 = c4.lo op c4.hi; return (c2.x op c2.y) != 0;
#elif MCQ_W == 8
#define MCQ_REDUCE_LANES(T, c, op)                                                      \
    const MCQ_CAT(T, 4) c4 = c.lo op c.hi;                                              \
    const MCQ_CAT(T, 2) c2 = c4.lo op c4.hi; return (c2.x op c2.y) != 0;
#elif MCQ_W == 4
#define MCQ_REDUCE_LANES(T, c, op)                                                      \
    const MCQ_CAT(T, 2) c2 = c.lo op c.hi; return (c2.x op c2.y) != 0;
#else
#define MCQ_REDUCE_LANES(T, c, op) return (c.x op c.y) != 0;
#endif
MCQ_INLINE bool mcq_all_uint_mask(mcq_uint_mask c) { MCQ_REDUCE_LANES(int, c, &) }
MCQ_INLINE bool mcq_any_uint_mask(mcq_uint_mask c) { MCQ_REDUCE_LANES(int, c, |) }
MCQ_INLINE bool mcq_any_mask(mcq_mask c) { MCQ_REDUCE_LANES(long, c, |) }
#endif

/* Largest double below one: every sampler clamps to it, so no point ever equals 1. */
#define MCQ_ONE_MINUS_EPS 0x1.fffffffffffffp-1

/* The top 53 bits of a 64-bit fixed-point fraction as a double in [0, 1): exact, and
 * below one by construction (at most 1 - 2^-53). */
MCQ_INLINE mcq_real mcq_u64_to_unit(mcq_ulong v)
{
    return mcq_convert_real_long(mcq_convert_long(v >> 11)) * 0x1p-53;
}

MCQ_INLINE mcq_real mcq_clamp_unit(mcq_real x)
{
    return mcq_select_real((mcq_real)MCQ_ONE_MINUS_EPS, x, (mcq_mask)(x < MCQ_ONE_MINUS_EPS));
}

/* The 64-bit fraction hi:lo (hi the top 32 digits) as mcq_u64_to_unit gives it, from
 * 32-bit halves: hi 2^-32 + (lo >> 11) 2^-53 is exact, so the value is the same. */
MCQ_INLINE mcq_real mcq_u32x2_to_unit(mcq_uint hi, mcq_uint lo)
{
    return mcq_convert_real_uint(hi) * 0x1p-32 + mcq_convert_real_uint(lo >> 11) * 0x1p-53;
}

/* Cranley-Patterson rotation: frac(x + u) for x, u in [0, 1), clamped below one. The sum
 * rounds once; subtracting one from a sum in [1, 2) is exact. */
MCQ_INLINE mcq_real mcq_cp_shift(mcq_real x, double u)
{
    const mcq_real y = x + u;
    return mcq_clamp_unit(mcq_select_real(y, y - 1.0, (mcq_mask)(y >= 1.0)));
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

/* 32-bit hash, for lanes (values that differ per lane) and for scalars: one body. */
#define MCQ_HASH32_BODY(x)                                                      \
    x ^= x >> 16; x *= 0x21f0aaadu;                                             \
    x ^= x >> 15; x *= 0x735a2d97u;                                             \
    x ^= x >> 15;                                                               \
    return x;

MCQ_INLINE mcq_uint mcq_hash32(mcq_uint x) { MCQ_HASH32_BODY(x) }
inline uint mcq_hash32_scalar(uint x) { MCQ_HASH32_BODY(x) }

/* Bit reversal of 32-bit words, for lanes and for scalars (LLVM turns both into its
 * bitreverse, a few instructions with GFNI). */
#define MCQ_REVERSE_BITS32_BODY(x)                                              \
    x = ((x >> 1) & 0x55555555u) | ((x & 0x55555555u) << 1);                    \
    x = ((x >> 2) & 0x33333333u) | ((x & 0x33333333u) << 2);                    \
    x = ((x >> 4) & 0x0f0f0f0fu) | ((x & 0x0f0f0f0fu) << 4);                    \
    x = ((x >> 8) & 0x00ff00ffu) | ((x & 0x00ff00ffu) << 8);                    \
    return (x >> 16) | (x << 16);

MCQ_INLINE mcq_uint mcq_reverse_bits32(mcq_uint x) { MCQ_REVERSE_BITS32_BODY(x) }
inline uint mcq_reverse_bits32_scalar(uint x) { MCQ_REVERSE_BITS32_BODY(x) }

MCQ_INLINE mcq_ulong mcq_reverse_bits64(mcq_ulong x)
{
    x = ((x >> 1) & 0x5555555555555555UL) | ((x & 0x5555555555555555UL) << 1);
    x = ((x >> 2) & 0x3333333333333333UL) | ((x & 0x3333333333333333UL) << 2);
    x = ((x >> 4) & 0x0f0f0f0f0f0f0f0fUL) | ((x & 0x0f0f0f0f0f0f0f0fUL) << 4);
    x = ((x >> 8) & 0x00ff00ff00ff00ffUL) | ((x & 0x00ff00ff00ff00ffUL) << 8);
    x = ((x >> 16) & 0x0000ffff0000ffffUL) | ((x & 0x0000ffff0000ffffUL) << 16);
    return (x >> 32) | (x << 32);
}

/* ---- compensated summation (Neumaier) ------------------------------------------------ */
/* s + c carries the running sum; c collects the rounding error of every addition.
 * Built without -cl-fast-relaxed-math / -cl-unsafe-math-optimizations, which would
 * re-associate the compensation away. */
MCQ_INLINE void mcq_neumaier_add(mcq_real *s, mcq_real *c, mcq_real x)
{
    const mcq_real t = *s + x;
    const mcq_mask s_big = (mcq_mask)(mcq_fabs(*s) >= mcq_fabs(x));
    const mcq_real big = mcq_select_real(x, *s, s_big);
    const mcq_real small = mcq_select_real(*s, x, s_big);
    *c += (big - t) + small;
    *s = t;
}

/* ---- exp ---------------------------------------------------------------------------- */
/* e^x in double over lanes, inline, within 1 ulp (tests/test_math.py checks <= 2 ulp
 * against NumPy, and the limits): x = n ln2 + r with |r| <= ln2/2 (Cody & Waite: ln2 in
 * two parts, the first with 32 significant bits so n * MCQ_LN2_HI is exact), e^r by a
 * degree-11 polynomial (Chebyshev interpolation of (e^r - 1 - r) / r^2, error < 0.15
 * ulp), then times 2^n as two powers of two so that results in the subnormal range round
 * once. x < -746 gives 0, x > 710 gives +inf, NaN stays NaN. No float-to-int conversion:
 * n comes from the low bits of x log2(e) + 1.5 2^52, which rounds to an integer. */
#define MCQ_LOG2E 0x1.71547652b82fep0
#define MCQ_LN2_HI 0x1.62e42fee00000p-1
#define MCQ_LN2_LO 0x1.a39ef35793c76p-33
#define MCQ_ROUND_SHIFTER 0x1.8p52

MCQ_INLINE mcq_real mcq_exp(mcq_real x)
{
    /* Beyond the clamps e^x is 0 or +inf already; they keep n in range. NaN passes. */
    x = mcq_select_real(x, (mcq_real)-746.0, (mcq_mask)(x < -746.0));
    x = mcq_select_real(x, (mcq_real)710.0, (mcq_mask)(x > 710.0));
    const mcq_real kd = x * MCQ_LOG2E + MCQ_ROUND_SHIFTER;
    const mcq_long n = mcq_as_long(kd) - mcq_as_long((mcq_real)MCQ_ROUND_SHIFTER);
    const mcq_real nd = kd - MCQ_ROUND_SHIFTER;
    const mcq_real r = (x - nd * MCQ_LN2_HI) - nd * MCQ_LN2_LO;
    /* Estrin's scheme: a shorter dependency chain than Horner's, which lets more samples
     * overlap in the out-of-order window. */
    const mcq_real r2 = r * r, r4 = r2 * r2;
    const mcq_real q01 = 0x1.5555555555556p-3 * r + 0x1.0000000000001p-1;
    const mcq_real q23 = 0x1.11111111109afp-7 * r + 0x1.5555555553d56p-5;
    const mcq_real q45 = 0x1.a01a01a7c73c0p-13 * r + 0x1.6c16c17890eb4p-10;
    const mcq_real q67 = 0x1.71de0da24602dp-19 * r + 0x1.a019b8f9792eep-16;
    const mcq_real q89 = 0x1.af38c67fbb53fp-26 * r + 0x1.28919ccaf9211p-22;
    const mcq_real q = (q23 * r2 + q01) + r4 * ((q67 * r2 + q45) + r4 * q89);
    const mcq_real p = 1.0 + (r2 * q + r);
    /* 2^n = 2^n1 2^n2 with n1 = floor(n / 2): both factors normal for |n| <= 1077. */
    const mcq_long n1 = n >> 1;
    const mcq_real two_n1 = mcq_as_real((n1 + 1023) << 52);
    const mcq_real two_n2 = mcq_as_real((n - n1 + 1023) << 52);
    return (p * two_n1) * two_n2;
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

/* pow and powr over lanes. PoCL 3.0's vector pow and powr (this CPU) return wrong
 * values in OTHER lanes when some lane's base is +-0 (e.g. a zero in lane 4 or 5 of a
 * double16 corrupts lane 2, up to inf): 38 builtins were probed and only these two do it.
 * mcq_pow computes them with the zero bases replaced by 1 and then sets those lanes as
 * C99 does: pow(0, y) = 0 for y > 0, 1 for y = 0, inf for y < 0, NaN for a NaN y (the
 * sign of -0 is not kept). User expressions and generated code see pow and powr as
 * these (MCQ_SAFE_POW, below). Scalar builds call the builtins. */
#if MCQ_W == 1
MCQ_INLINE mcq_real mcq_pow(mcq_real x, mcq_real y) { return pow(x, y); }
MCQ_INLINE mcq_real mcq_powr(mcq_real x, mcq_real y) { return powr(x, y); }
#else
MCQ_INLINE mcq_real mcq_pow_zero_(mcq_real y)
{
    mcq_real r = mcq_select_real((mcq_real)NAN, (mcq_real)1.0, (mcq_mask)(y == 0.0));
    r = mcq_select_real(r, (mcq_real)0.0, (mcq_mask)(y > 0.0));
    return mcq_select_real(r, (mcq_real)INFINITY, (mcq_mask)(y < 0.0));
}

MCQ_INLINE mcq_real mcq_pow(mcq_real x, mcq_real y)
{
    const mcq_mask zero = (mcq_mask)(x == 0.0);
    const mcq_real r = pow(mcq_select_real(x, (mcq_real)1.0, zero), y);
    return mcq_select_real(r, mcq_pow_zero_(y), zero);
}

MCQ_INLINE mcq_real mcq_powr(mcq_real x, mcq_real y)
{
    const mcq_mask zero = (mcq_mask)(x == 0.0);
    const mcq_real r = powr(mcq_select_real(x, (mcq_real)1.0, zero), y);
    return mcq_select_real(r, mcq_pow_zero_(y), zero);
}
#endif
/* For user expressions (integrand_expr.h, estimators' generated code), between
 * MCQ_SAFE_POW_BEGIN and MCQ_SAFE_POW_END (PoCL's own pow and powr are macros, saved and
 * restored): pow(a, b) is mcq_pow, arguments may be scalars. */
#define MCQ_SAFE_POW_BEGIN                                                               \
    _Pragma("push_macro(\"pow\")") _Pragma("push_macro(\"powr\")")
#define MCQ_SAFE_POW_END _Pragma("pop_macro(\"pow\")") _Pragma("pop_macro(\"powr\")")
#define mcq_user_pow(a, b) mcq_pow((mcq_real)(a), (mcq_real)(b))
#define mcq_user_powr(a, b) mcq_powr((mcq_real)(a), (mcq_real)(b))

#endif /* MCQ_COMMON_H */
