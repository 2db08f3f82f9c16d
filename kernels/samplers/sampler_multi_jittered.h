/* sampler_multi_jittered.h: correlated multi-jittered sampling (Kensler 2013, see
 * stratify.h), a fixed-size design of any N = ctx->n < 2^31 on the m x n grid with
 * m = ctx->k the largest divisor of N not above sqrt(N) and n = N / m (so m n = N exactly
 * and every sample keeps its cell; a prime N gives m = 1, a 2-D Latin hypercube).
 * Dimensions (0, 1), (2, 3), ... are independent CMJ patterns, each seeded per (seed,
 * trial, pair); an odd last dimension is a 1-D Latin hypercube coordinate. Every pair is
 * jittered (one sample per m x n cell) and N-rooks in each of its axes. Always random. */
#ifndef MCQ_SAMPLER_MULTI_JITTERED_H
#define MCQ_SAMPLER_MULTI_JITTERED_H
#include "stratify.h"

inline mcq_cmj_seeds mcq_cmj_seeds_of(const mcq_ctx *ctx, const mcq_cmj_grid *g, uint q)
{
    mcq_cmj_seeds p;
    const ulong h = mcq_hash4(ctx->seed, ctx->trial, q, 9u);
    p.index = mcq_perm_of(g->st.n, (uint)h);
    p.x = mcq_perm_of(g->m, (uint)(h >> 32));
    p.y = mcq_perm_of(g->n, (uint)mcq_hash4(ctx->seed, ctx->trial, q, 10u));
    p.key_x = mcq_hash4(ctx->seed, ctx->trial, q, 11u);
    p.key_y = mcq_hash4(ctx->seed, ctx->trial, q, 12u);
    return p;
}

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    const mcq_uint i32 = mcq_design_index(i, ctx);
    const mcq_cmj_grid g = mcq_cmj_grid_of((uint)ctx->n, (uint)ctx->k);
    if ((j | 1u) >= ctx->d) {
        /* the odd last dimension */
        const mcq_nrooks_dim dim = mcq_nrooks_dim_of(ctx, j);
        return mcq_nrooks_coord(i32, &g.st, &dim.perm, dim.jitter_key);
    }
    const mcq_cmj_seeds p = mcq_cmj_seeds_of(ctx, &g, j >> 1);
    mcq_real x, y;
    mcq_cmj_pair(i32, &g, &p, &x, &y);
    return (j & 1u) ? y : x;
}

#ifdef MCQ_D
typedef struct {
    mcq_cmj_grid g;
    mcq_cmj_seeds p[MCQ_D / 2 > 0 ? MCQ_D / 2 : 1];
    mcq_nrooks_dim last;
} mcq_stream;

MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    s->g = mcq_cmj_grid_of((uint)ctx->n, (uint)ctx->k);
    for (uint q = 0; q < MCQ_D / 2; ++q) s->p[q] = mcq_cmj_seeds_of(ctx, &s->g, q);
    s->last = mcq_nrooks_dim_of(ctx, MCQ_D - 1);
}

MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx) {}

MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    const mcq_uint i32 = mcq_design_index(i, ctx);
    MCQ_UNROLL_D
    for (uint q = 0; q < MCQ_D / 2; ++q)
        mcq_cmj_pair(i32, &s->g, &s->p[q], &x[2 * q], &x[2 * q + 1]);
#if MCQ_D % 2
    x[MCQ_D - 1] = mcq_nrooks_coord(i32, &s->g.st, &s->last.perm, s->last.jitter_key);
#endif
}
#endif
#endif
