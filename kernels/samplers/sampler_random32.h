/* sampler_random32.h: iid uniform points from Philox4x32-10 using all four 32-bit words
 * of a call: coordinates 4q .. 4q + 3 of point i are the words of the call with counter
 * (i_lo, i_hi, 2^31 + q, trial) and key = seed, each as the midpoint of its cell of the
 * 2^-32 grid, u = (w + 1/2) 2^-32 (exact in double, strictly inside (0, 1)). Half the
 * Philox calls of `random` (whose uniforms carry 53 bits from two words each): the same
 * generator (Random123's default, passing TestU01's BigCrush on its 32-bit outputs) with a
 * coarser grid; midpoints keep the mean exactly 1/2, and a smooth integrand's bias from
 * the grid is of order 2^-64 per coordinate. Counter word 2 carries bit 31, so no call
 * coincides with one of `random` (whose word 2 is j / 2 < 2^31). Extensible. */
#ifndef MCQ_SAMPLER_RANDOM32_H
#define MCQ_SAMPLER_RANDOM32_H
#include "philox.h"

#define MCQ_RANDOM32_TAG 0x80000000u

/* The four words of the call for (i, q) as 64-bit lanes (low 32 bits valid). */
MCQ_INLINE mcq_philox4x32_wide mcq_random32_words(mcq_ulong i, uint q, uint trial, ulong seed)
{
    mcq_philox4x32_wide c;
    c.v0 = i;
    c.v1 = i >> 32;
    c.v2 = (mcq_ulong)(q | MCQ_RANDOM32_TAG);
    c.v3 = (mcq_ulong)trial;
    return mcq_philox4x32_10_wide(c, (uint)seed, (uint)(seed >> 32));
}

MCQ_INLINE mcq_real mcq_random32_unit(mcq_ulong w)
{
    return mcq_convert_real_ulong(w & (mcq_ulong)0xffffffffUL) * 0x1p-32 + 0x1p-33;
}

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    const mcq_philox4x32_wide c = mcq_random32_words(i, j >> 2, ctx->trial, ctx->seed);
    const uint r = j & 3u;
    return mcq_random32_unit(r == 0 ? c.v0 : r == 1 ? c.v1 : r == 2 ? c.v2 : c.v3);
}

typedef struct { int unused; } mcq_stream;
MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx) {}
MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx) {}

#ifdef MCQ_D
/* One Philox call serves four dimensions. */
MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; j += 4) {
        const mcq_philox4x32_wide c = mcq_random32_words(i, j >> 2, ctx->trial, ctx->seed);
        x[j] = mcq_random32_unit(c.v0);
        if (j + 1 < MCQ_D) x[j + 1] = mcq_random32_unit(c.v1);
        if (j + 2 < MCQ_D) x[j + 2] = mcq_random32_unit(c.v2);
        if (j + 3 < MCQ_D) x[j + 3] = mcq_random32_unit(c.v3);
    }
}
#endif
#endif
