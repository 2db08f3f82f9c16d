/* sampler_jittered.h: stratified sampling on the k^d grid, one Philox jitter per stratum.
 * Point i lies in stratum (i_0, ..., i_{d-1}) with i = sum_j i_j k^j; coordinate
 * x_j = (i_j + u_ij) / k, clamped below one. A fixed-size design: N = k^d (ctx->k). */
#ifndef MCQ_SAMPLER_JITTERED_H
#define MCQ_SAMPLER_JITTERED_H
#include "philox.h"

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    mcq_ulong q = i;
    for (uint t = 0; t < j; ++t) q /= ctx->k;
    mcq_ulong stratum = q % ctx->k;
    mcq_real u = mcq_philox_uniform(i, j, ctx->trial, ctx->seed);
    return mcq_clamp_unit((mcq_convert_real_ulong(stratum) + u) / (double)ctx->k);
}

typedef struct { int unused; } mcq_stream;
MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx) {}
MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx) {}

#ifdef MCQ_D
MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    mcq_ulong q = i;
    const double k = (double)ctx->k;
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; j += 2) {
        mcq_real u0, u1;
        mcq_philox_uniform2(i, j >> 1, ctx->trial, ctx->seed, &u0, &u1);
        x[j] = mcq_clamp_unit((mcq_convert_real_ulong(q % ctx->k) + u0) / k);
        q /= ctx->k;
        if (j + 1 < MCQ_D) {
            x[j + 1] = mcq_clamp_unit((mcq_convert_real_ulong(q % ctx->k) + u1) / k);
            q /= ctx->k;
        }
    }
}
#endif
#endif
