/* sampler_tensor.h: tensor-product quadrature, a deterministic sampler with weights.
 *
 * Point i has the multi-index (i_0, ..., i_{d-1}) in base k = ctx->k (dimension 0
 * fastest); coordinate j is node[i_j] of a 1-D rule on [0, 1] and its weight is the
 * product of the 1-D weights. ctx->table holds the rule as double bits: node[0..k) then
 * k * weight[0..k), so the product of the scaled weights over d dimensions is N * w_i
 * (N = k^d) and the estimator's plain division by N gives sum_i w_i f(x_i).
 * randomize: the unit hook (randomize.h, tag 4): shift adds one uniform shift per trial
 * and dimension modulo one (offered for the midpoint rule, where the shifted grid stays an
 * unbiased design).
 */
#ifndef MCQ_SAMPLER_TENSOR_H
#define MCQ_SAMPLER_TENSOR_H
#include "mcq_common.h"
#ifndef MCQ_RAND_RANDOM
#error "sampler_tensor.h: include the variant's randomize_<name>.h first (mcqcl.codegen does)"
#endif

#define MCQ_SAMPLER_WEIGHTED 1

/* Lane-wise lookup of a double table entry. */
inline mcq_real mcq_tensor_lookup(__global const ulong *table, mcq_ulong idx)
{
#if MCQ_W == 1
    return as_double(table[idx]);
#else
    ulong at[MCQ_W];
    double v[MCQ_W];
    MCQ_CAT(vstore, MCQ_W)(idx, 0, at);
    for (uint l = 0; l < MCQ_W; ++l) v[l] = as_double(table[at[l]]);
    return MCQ_CAT(vload, MCQ_W)(0, v);
#endif
}

inline mcq_real mcq_tensor_node(mcq_ulong digit, uint j, const mcq_ctx *ctx)
{
    mcq_real x = mcq_tensor_lookup(ctx->table, digit);
    return mcq_rand_unit(x, mcq_rand_unit_key(ctx, j, 4u));
}

inline mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    mcq_ulong q = i;
    for (uint t = 0; t < j; ++t) q /= ctx->k;
    return mcq_tensor_node(q % ctx->k, j, ctx);
}

inline mcq_real mcq_sampler_weight(mcq_ulong i, const mcq_ctx *ctx)
{
    mcq_ulong q = i;
    mcq_real w = (mcq_real)1.0;
    for (uint j = 0; j < ctx->d; ++j) {
        w *= mcq_tensor_lookup(ctx->table, ctx->k + q % ctx->k);
        q /= ctx->k;
    }
    return w;
}

#ifdef MCQ_D
typedef struct { mcq_real w; } mcq_stream;

inline void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx) {}
inline void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx) {}

/* One pass over the digits gives the point and its weight. */
inline void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    mcq_ulong q = i;
    mcq_real w = (mcq_real)1.0;
    for (uint j = 0; j < MCQ_D; ++j) {
        const mcq_ulong digit = q % ctx->k;
        x[j] = mcq_tensor_node(digit, j, ctx);
        w *= mcq_tensor_lookup(ctx->table, ctx->k + digit);
        q /= ctx->k;
    }
    s->w = w;
}

inline mcq_real mcq_stream_weight(const mcq_stream *s) { return s->w; }
#endif
#endif
