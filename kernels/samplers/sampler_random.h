/* sampler_random.h: iid uniform points, u_ij from Philox4x32-10 keyed by the seed and
 * counting (i, j / 2, trial). Extensible: prefixes of one run give every N. */
#ifndef MCQ_SAMPLER_RANDOM_H
#define MCQ_SAMPLER_RANDOM_H
#include "philox.h"

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    return mcq_philox_uniform(i, j, ctx->trial, ctx->seed);
}

typedef struct { int unused; } mcq_stream;
MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx) {}
MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx) {}

#ifdef MCQ_D
/* One Philox call serves two dimensions. */
MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; j += 2) {
        mcq_real u0, u1;
        mcq_philox_uniform2(i, j >> 1, ctx->trial, ctx->seed, &u0, &u1);
        x[j] = u0;
        if (j + 1 < MCQ_D) x[j + 1] = u1;
    }
}
#endif
#endif
