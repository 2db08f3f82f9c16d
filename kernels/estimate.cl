/* estimate.cl: the fused estimator. Generate points, evaluate the integrand, accumulate
 * with compensated summation; nothing but per-block partial sums reaches global memory.
 *
 * The generated prelude defines MCQ_D and MCQ_W, includes one sampler header (which
 * provides mcq_stream_*) and one integrand header (mcq_integrand), then this file.
 *
 * Geometry: global size (ceil(n_blocks / MCQ_W), trials). Lane l of work-item g walks
 * block b = block_first + g * MCQ_W + l: the indices [b * B, (b + 1) * B), B = 2^MCQ_LOG2_BLOCK,
 * in order, one compensated sum per block. A block's sum depends only on the block, so
 * results are bit-identical whatever the lane width, work-group size or launch slicing;
 * the host adds blocks in a fixed binary tree (mcqcl/engine.py). Block 0 also records its
 * running sum at every power of two below B, so one pass yields the whole N ladder.
 */
#include "mcq_common.h"

/* Channels: sums per sample. 1 (the estimate) unless the integrand layer defines more
 * (a control variate with an estimated coefficient sums f, g, f g and g^2) and the
 * function mcq_integrand_channels(x, params, out[MCQ_K]). Channel q of trial t is row
 * t * MCQ_K + q of the partial and prefix arrays, so the host adds rows alike. */
#ifndef MCQ_K
#define MCQ_K 1
#endif

/* Samples at local offsets [k, end) of every lane, in order, into the lanes' sums; the
 * stream steps after each sample (to end at most, which may be MCQ_BLOCK). With `masked`
 * (a constant at each call, so the check folds away where it is false), lanes add 0 for
 * indices >= n_total. The hot loop stores nothing, so parameters stay in registers. */
MCQ_INLINE void mcq_accumulate(mcq_stream *st, const mcq_ulong i0, uint k, const uint end,
                           const bool masked, const ulong n_total, mcq_real *s, mcq_real *c,
                           const mcq_ctx *ctx, __global const double *params)
{
    for (; k < end; ++k) {
        const mcq_ulong i = i0 + k;
        mcq_real x[MCQ_D];
        mcq_stream_point(st, i, x, ctx);
        mcq_real f[MCQ_K];
#if MCQ_K == 1
        f[0] = mcq_integrand(x, params);
#else
        mcq_integrand_channels(x, params, f);
#endif
#pragma unroll
        for (uint q = 0; q < MCQ_K; ++q) {
#ifdef MCQ_SAMPLER_WEIGHTED
            f[q] *= mcq_stream_weight(st);  /* quadrature: N w_i, see sampler_tensor.h */
#endif
            if (masked) f[q] = mcq_select_real((mcq_real)0.0, f[q], (mcq_mask)(i < n_total));
            mcq_neumaier_add(&s[q], &c[q], f[q]);
        }
        mcq_stream_next(st, k + 1, ctx);
    }
}

__kernel void mcq_estimate(
    const ulong n_total,           /* indices [0, n_total) contribute */
    const ulong block_first,       /* first block of this launch */
    const uint n_blocks,           /* blocks per trial in this launch */
    const uint trial_first,        /* first trial of this launch */
    const ulong seed,              /* study seed */
    const ulong strata_k,          /* strata per axis (jittered), else 0 */
    __global const ulong *table,   /* sampler tables */
    __global const double *params, /* integrand parameters */
    __global double *partials,     /* [trial][channel][n_blocks][2]: sum, compensation */
    __global double *prefix)       /* [trial][channel][MCQ_LOG2_BLOCK][2]: block 0 at 2^p */
{
    const uint g = get_global_id(0);
    const uint t = get_global_id(1);
    mcq_ctx ctx;
    ctx.seed = seed;
    ctx.trial = trial_first + t;
    ctx.d = MCQ_D;
    ctx.n = n_total;
    ctx.k = strata_k;
    ctx.table = table;

    const ulong first_block = block_first + (ulong)g * MCQ_W;
    const ulong first_index = first_block << MCQ_LOG2_BLOCK;
    if (first_index >= n_total) return;
    const mcq_ulong i0 = (first_block + MCQ_LANE_IOTA) << MCQ_LOG2_BLOCK;
    const bool record_prefix = (first_block == 0);

    mcq_stream st;
    mcq_stream_begin(&st, i0, &ctx);
    mcq_real s[MCQ_K], c[MCQ_K];
#pragma unroll
    for (uint q = 0; q < MCQ_K; ++q) s[q] = c[q] = (mcq_real)0.0;
    const ulong remaining = n_total - first_index;
    if (!record_prefix && remaining >= (ulong)MCQ_W * MCQ_BLOCK) {
        /* Every lane's block is whole and nothing is recorded: the hot loop. */
        mcq_accumulate(&st, i0, 0, MCQ_BLOCK, false, n_total, s, c, &ctx, params);
    } else {
        /* Block 0 (which records its sum after 2^p samples, p < MCQ_LOG2_BLOCK) and the
         * work-item that holds n_total: in segments [2^(p-1), 2^p), masked. */
        const uint steps = remaining < MCQ_BLOCK ? (uint)remaining : MCQ_BLOCK;
        uint k = 0;
        for (uint p = 0; k < steps; ++p) {
            const bool record = record_prefix && p < MCQ_LOG2_BLOCK;
            const uint end = (record && (1u << p) < steps) ? (1u << p) : steps;
            mcq_accumulate(&st, i0, k, end, true, n_total, s, c, &ctx, params);
            k = end;
            if (record && k == (1u << p)) {
                for (uint q = 0; q < MCQ_K; ++q) {
                    __global double *out =
                        prefix + (((size_t)t * MCQ_K + q) * MCQ_LOG2_BLOCK + p) * 2;
#if MCQ_W == 1
                    out[0] = s[q]; out[1] = c[q];
#else
                    out[0] = s[q].s0; out[1] = c[q].s0;
#endif
                }
            }
        }
    }

    for (uint q = 0; q < MCQ_K; ++q) {
        double sl[MCQ_W], cl[MCQ_W];
#if MCQ_W == 1
        sl[0] = s[q]; cl[0] = c[q];
#else
        MCQ_CAT(vstore, MCQ_W)(s[q], 0, sl);
        MCQ_CAT(vstore, MCQ_W)(c[q], 0, cl);
#endif
        for (uint l = 0; l < MCQ_W; ++l) {
            const ulong b = first_block + l - block_first;
            if (b < n_blocks) {
                __global double *out =
                    partials + (((size_t)t * MCQ_K + q) * n_blocks + b) * 2;
                out[0] = sl[l];
                out[1] = cl[l];
            }
        }
    }
}
