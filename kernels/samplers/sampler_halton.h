/* sampler_halton.h: the Halton sequence, radical inverses of i in the first d primes
 * (dimension j in base p_j), in index order from 0 (the origin), as
 * scipy.stats.qmc.Halton. The arithmetic, the randomizations (none, shift, faure,
 * permute_digits, owen) and the estimator's stream are radical_inverse.h's. */
#ifndef MCQ_SAMPLER_HALTON_H
#define MCQ_SAMPLER_HALTON_H
#include "radical_inverse.h"

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    return mcq_halton_coord(i, j, ctx);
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
    mcq_halton_stream_point(s, i, x, ctx);
}
#else
#include "stream_direct.h"
#endif
#endif
