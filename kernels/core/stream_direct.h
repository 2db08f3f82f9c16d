/* stream_direct.h: the default point stream of a sampler that has no incremental form:
 * every coordinate straight from mcq_sampler_coord(i, j). Include it at the end of such a
 * sampler's header. A sampler with a faster incremental walk (Sobol's Gray code) defines
 * its own mcq_stream instead. */
#ifndef MCQ_STREAM_DIRECT_H
#define MCQ_STREAM_DIRECT_H
#include "mcq_common.h"

typedef struct { int unused; } mcq_stream;

MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx) {}
MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx) {}

#ifdef MCQ_D
MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j)
        x[j] = mcq_sampler_coord(i, j, ctx);
}
#endif
#endif
