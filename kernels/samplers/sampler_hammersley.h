/* sampler_hammersley.h: the Hammersley point set of fixed size N = ctx->n: point i is
 * (i / N, phi_2(i), phi_3(i), ..., phi_{p_{d-1}}(i)), the radical inverses in the first
 * d - 1 primes (radical_inverse.h: dimension j >= 1 is Halton dimension j - 1, with its
 * randomization and stream). i / N is one correctly rounded division, so points equal
 * the formula bit for bit. randomize: a deterministic one (none, faure; MCQ_RAND_RANDOM
 * 0) leaves i / N as it is; a random one (shift, permute_digits, owen) rotates it, frac(i / N + U_0) with U_0 per trial (a random
 * coordinate 0 keeps every point uniform, hence the estimate unbiased), and randomize
 * the radical inverses as Halton's. */
#ifndef MCQ_SAMPLER_HAMMERSLEY_H
#define MCQ_SAMPLER_HAMMERSLEY_H
#ifdef MCQ_D
#define MCQ_HALTON_D (MCQ_D - 1)
#endif
#define MCQ_HALTON_X0 1
#include "radical_inverse.h"

inline double mcq_hammersley_shift(const mcq_ctx *ctx) { return (double)(mcq_hash4(ctx->seed, ctx->trial, 0, 15u) >> 11) * 0x1p-53; }

MCQ_INLINE mcq_real mcq_hammersley_first(mcq_ulong i, const mcq_ctx *ctx)
{
    const mcq_real x = mcq_clamp_unit(mcq_convert_real_ulong(i) / (double)ctx->n);
    return MCQ_RAND_RANDOM ? mcq_cp_shift(x, mcq_hammersley_shift(ctx)) : x;
}

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    return j == 0 ? mcq_hammersley_first(i, ctx) : mcq_halton_coord(i, j - 1, ctx);
}

#ifdef MCQ_HALTON_STREAM
typedef mcq_halton_stream mcq_stream;

MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    mcq_halton_stream_begin(s, i0, ctx);
}

MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx)
{
    mcq_halton_stream_next(s, k_next, ctx);
}

MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    x[0] = mcq_hammersley_first(i, ctx);
    mcq_halton_stream_point(s, i, x, ctx);
}
#else
#include "stream_direct.h"
#endif
#endif
