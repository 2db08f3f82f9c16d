/* sampler_latin_hypercube.h: Latin hypercube sampling (N-rooks), a fixed-size design of
 * any N (ctx->n, N < 2^32): in every dimension j, point i lies in row pi_j(i) of the N
 * rows of width 1/N, x_ij = (pi_j(i) + u_ij) / N. pi_j is Kensler's hash permutation of
 * [0, N) seeded per (seed, trial, j), evaluated from the index (no permutation tables);
 * the jitter u_ij is a keyed hash of (i, j) (stratify.h). Always random. */
#ifndef MCQ_SAMPLER_LATIN_HYPERCUBE_H
#define MCQ_SAMPLER_LATIN_HYPERCUBE_H
#include "stratify.h"

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    const mcq_strata st = mcq_strata_of((uint)ctx->n);
    const mcq_nrooks_dim dim = mcq_nrooks_dim_of(ctx, j);
    return mcq_nrooks_coord(mcq_design_index(i, ctx), &st, &dim.perm, dim.jitter_key);
}

#ifdef MCQ_D
/* The strata and the dimensions' permutations, prepared once per work-item. */
typedef struct {
    mcq_strata st;
    mcq_nrooks_dim dim[MCQ_D];
} mcq_stream;

MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    s->st = mcq_strata_of((uint)ctx->n);
    for (uint j = 0; j < MCQ_D; ++j) s->dim[j] = mcq_nrooks_dim_of(ctx, j);
}

MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx) {}

MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    const mcq_uint i32 = mcq_design_index(i, ctx);
    /* mcq_nrooks_coord, with every dimension's first permutation round and jitter hash
     * before any walk: independent chains of multiplies, side by side */
    mcq_uint y[MCQ_D], h[MCQ_D];
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j) {
        y[j] = mcq_permute_first(i32, &s->dim[j].perm);
        h[j] = mcq_jitter_hi(i32, s->dim[j].jitter_key);
    }
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j)
        x[j] = mcq_strata_point_hi(mcq_permute_rest(y[j], &s->dim[j].perm), &s->st, h[j]);
}
#endif
#endif
