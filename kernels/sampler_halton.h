/* sampler_halton.h: the Halton sequence, radical inverses of i in the first d primes.
 *
 * randomize (one -D): MCQ_RANDOMIZE_NONE, or MCQ_RANDOMIZE_PERMUTE_DIGITS (an independent
 * random permutation of the digits 0..b-1 for every dimension and digit position, Owen
 * 2017 "A randomized Halton algorithm in R"; hash based, so no tables).
 * The unrandomized arithmetic is scipy.stats.qmc.Halton's, operation for operation
 * (digit times b^-k with b^-k built by repeated division), so points equal it bit for bit.
 * Bases: ctx->table holds the primes; a build for fixed MCQ_D may define
 * MCQ_HALTON_BASES so the divisions are by constants.
 */
#ifndef MCQ_SAMPLER_HALTON_H
#define MCQ_SAMPLER_HALTON_H
#include "mcq_common.h"
#include "scramble.h"

#pragma OPENCL FP_CONTRACT OFF

#ifdef MCQ_HALTON_BASES
__constant uint mcq_halton_bases[] = { MCQ_HALTON_BASES };
#define MCQ_HALTON_BASE(j, ctx) mcq_halton_bases[(j)]
#else
#define MCQ_HALTON_BASE(j, ctx) ((uint)(ctx)->table[(j)])
#endif

inline mcq_real mcq_radical_inverse(mcq_ulong i, uint base)
{
    mcq_real x = (mcq_real)0.0;
    double b2r = 1.0 / (double)base;
    mcq_ulong q = i;
    while (MCQ_ANY(q != (mcq_ulong)0)) {
        mcq_ulong r = q % (ulong)base;
        mcq_real t = mcq_convert_real_ulong(r) * b2r;
        x += t;
        b2r /= (double)base;
        q /= (ulong)base;
    }
    return mcq_clamp_unit(x);
}

/* Digits that still change a double: base^-k > 2^-54 (scipy's count). */
inline uint mcq_halton_digit_count(uint base)
{
    uint count = 0;
    double b2r = 1.0;
    while (b2r > 0x1p-54) { b2r /= (double)base; ++count; }
    return count - 1;
}

inline mcq_real mcq_scrambled_radical_inverse(mcq_ulong i, uint base, ulong perm_seed)
{
    mcq_real x = (mcq_real)0.0;
    double b2r = 1.0 / (double)base;
    mcq_ulong q = i;
    const uint count = mcq_halton_digit_count(base);
    for (uint k = 0; k < count; ++k) {
        mcq_uint r = mcq_convert_uint(q % (ulong)base);
        uint p = (uint)mcq_mix64(perm_seed + k);
        mcq_real t = mcq_convert_real_uint(mcq_permute(r, base, p)) * b2r;
        x += t;
        b2r /= (double)base;
        q /= (ulong)base;
    }
    return mcq_clamp_unit(x);
}

inline mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    const uint base = MCQ_HALTON_BASE(j, ctx);
#if defined(MCQ_RANDOMIZE_PERMUTE_DIGITS)
    return mcq_scrambled_radical_inverse(i, base, mcq_hash4(ctx->seed, ctx->trial, j, 3u));
#else
    return mcq_radical_inverse(i, base);
#endif
}

#pragma OPENCL FP_CONTRACT ON
#include "stream_direct.h"
#endif
