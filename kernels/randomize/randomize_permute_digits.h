/* randomize_permute_digits.h: an independent random permutation of the digits 0..b-1 for
 * every dimension and digit position (Owen 2017, "A randomized Halton algorithm in R";
 * hash based, Kensler's permutation of scramble.h, so no host tables). Digits; halton,
 * hammersley. The contract: randomize.h. */
#ifndef MCQ_RAND_HEADER_PERMUTE_DIGITS_H
#define MCQ_RAND_HEADER_PERMUTE_DIGITS_H
#include "randomize.h"
#include "scramble.h"

#define MCQ_RAND_RANDOM 1

/* unit: the digits are the randomization */
inline double mcq_rand_unit_key(const mcq_ctx *ctx, uint j, uint tag) { return 0.0; }
MCQ_INLINE mcq_real mcq_rand_unit(mcq_real x, double key) { return x; }

/* digits */
#define MCQ_RAND_DIGITS MCQ_DIGITS_PERMUTED
#define MCQ_RAND_DIGIT_IDENTITY 0
inline ulong mcq_rand_digits_seed(const mcq_ctx *ctx, uint j) { return mcq_hash4(ctx->seed, ctx->trial, j, 3u); }

/* The permutation of digit position k. */
inline uint mcq_halton_digit_perm(ulong perm_seed, uint k) { return (uint)mcq_mix64(perm_seed + k); }
#define mcq_rand_digit(d, b, seed, k) mcq_permute((d), (b), mcq_halton_digit_perm((seed), (k)))
#define mcq_rand_digit_scalar(d, b, seed, k) mcq_permute_scalar((d), (b), mcq_halton_digit_perm((seed), (k)))

#pragma OPENCL FP_CONTRACT OFF
/* t_k = perm_k(d_k) b^-(k+1) over all mcq_halton_digit_count(b) digits (zero digits of i
 * too: they permute to nonzero digits), summed from the smallest term up,
 * x = t_0 + (t_1 + (... + t_{c-1})): then the digits above an index's own are a constant
 * inner sum, which the stream computes once. */
MCQ_INLINE mcq_real mcq_scrambled_radical_inverse(mcq_ulong i, uint base, ulong perm_seed)
{
    const uint count = mcq_halton_digit_count(base);
    mcq_real t[64];
    double b2r = 1.0 / (double)base;
    mcq_ulong q = i;
    for (uint k = 0; k < count; ++k) {
        const mcq_uint r = mcq_convert_uint(q % (ulong)base);
        t[k] = mcq_convert_real_uint(mcq_rand_digit(r, base, perm_seed, k)) * b2r;
        b2r /= (double)base;
        q /= (ulong)base;
    }
    mcq_real x = (mcq_real)0.0;
    for (uint k = count; k-- > 0;) x = t[k] + x;
    return mcq_clamp_unit(x);
}
#pragma OPENCL FP_CONTRACT ON
#define mcq_rand_radical_inverse(i, b, seed) mcq_scrambled_radical_inverse((i), (b), (seed))
#endif
