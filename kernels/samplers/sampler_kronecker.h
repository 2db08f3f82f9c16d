/* sampler_kronecker.h: the Kronecker (Weyl) sequence x_ij = frac(i alpha_j) with
 * alpha_j = frac(sqrt(p_j)), p_j the (j+1)-th prime (Richtmyer 1951): alpha is badly
 * approximable in every coordinate and its coordinates are rationally independent, so
 * the sequence is uniformly distributed with discrepancy O(N^-1 log^d N)-like in practice
 * (no proven rate for d > 1 without number-theoretic conditions). Any N; every prefix is
 * a point set of the sequence, so one pass serves a whole N ladder.
 * Arithmetic is exact in 64-bit fixed point: ctx->table[j] = floor(alpha_j 2^64)
 * (tables.kronecker_alphas, from an integer square root), and frac(i alpha_j) is the
 * product i table[j] modulo 2^64, rounded down to 53 bits at the end.
 * randomize: the torus hooks (randomize.h, tag 16): none; shift, the Cranley-Patterson
 * rotation frac(x + Delta_j), Delta_j a random 64-bit fraction per trial and dimension,
 * added modulo 2^64 (exact). The stream adds alpha_j per index.
 */
#ifndef MCQ_SAMPLER_KRONECKER_H
#define MCQ_SAMPLER_KRONECKER_H
#include "mcq_common.h"
#ifndef MCQ_RAND_RANDOM
#error "sampler_kronecker.h: include the variant's randomize_<name>.h first (mcqcl.codegen does)"
#endif

inline ulong mcq_kronecker_shift(const mcq_ctx *ctx, uint j) { return mcq_rand_torus_key(ctx, j, 16u); }

/* frac(i alpha_j + Delta_j) as a 64-bit fraction. */
MCQ_INLINE mcq_ulong mcq_kronecker_fixed(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    return i * (mcq_ulong)ctx->table[j] + (mcq_ulong)mcq_kronecker_shift(ctx, j);
}

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    return mcq_rand_torus_unit(mcq_kronecker_fixed(i, j, ctx));
}

#ifdef MCQ_D
typedef struct {
    mcq_ulong x[MCQ_D];
} mcq_stream;

MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    for (uint j = 0; j < MCQ_D; ++j)
        s->x[j] = mcq_kronecker_fixed(i0, j, ctx);
}

/* From i to i + 1: add alpha_j modulo 2^64 (the same step at every index). */
MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j)
        s->x[j] += (mcq_ulong)ctx->table[j];
}

MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j)
        x[j] = mcq_rand_torus_unit(s->x[j]);
}
#endif
#endif
