/* randomize_shift_baker.h: the Cranley-Patterson shift modulo 2^64, then the baker's
 * (tent) transform 1 - |2x - 1| = 2 min(x, 1 - x), exact on the 53-bit value (torus;
 * lattice). The contract: randomize.h. */
#ifndef MCQ_RAND_HEADER_SHIFT_BAKER_H
#define MCQ_RAND_HEADER_SHIFT_BAKER_H
#include "randomize.h"

#define MCQ_RAND_RANDOM 1

/* torus */
inline ulong mcq_rand_torus_key(const mcq_ctx *ctx, uint j, uint tag) { return mcq_hash4(ctx->seed, ctx->trial, j, tag); }

/* 2 min(u, 1 - u): 1 - u is exact for u >= 1/2, doubling is exact; u = 1/2 gives 1,
 * clamped below one like every coordinate. */
MCQ_INLINE mcq_real mcq_rand_torus_unit(mcq_ulong x)
{
    const mcq_real u = mcq_u64_to_unit(x);
    return mcq_clamp_unit(2.0 * mcq_select_real(u, 1.0 - u, (mcq_mask)(u > 0.5)));
}
#endif
