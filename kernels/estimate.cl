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

/* Weight diagnostics (MCQ_WEIGHT_DIAG, set by the generated code of a weighting
 * estimator: is, mis, scene strategies): the sample's magnitude w = |f / p| (channel 0,
 * after any quadrature weight) feeds MCQ_KW more channels after the integrand's own:
 * sum w, sum w^2, sum (w 2^-600)^2 (w^2 overflows beyond 1.3e154; the scaled square keeps
 * the ratio (sum w)^2 / sum w^2 there) and max w. The diagnostic sums are plain (not
 * compensated) additions in the lane: deterministic per block like every sum, and far
 * more accurate than a diagnostic needs. The max channel keeps c = 0 and the host
 * combines it by max (associative and exact, so the block tree's result is the same
 * whatever the lanes or slices). The lanes also write the largest and the second largest
 * weight of every aligned sub-block of 2^log2_sub samples to `submax` and `submax2`
 * (the slice's rows, which stay on the device): mcq_wtau (below) finds there the cutoff
 * of the largest weights and the few sub-blocks above it, and mcq_weights evaluates
 * again just those whose second largest weight is above it too, for the Pareto tail fit
 * (mcqcl/engine.py: _weight_tails, mcqcl/catalog/weights.py). */
#ifdef MCQ_WEIGHT_DIAG
#define MCQ_KW 4
#else
#define MCQ_KW 0
#endif
#define MCQ_KT (MCQ_K + MCQ_KW)   /* channels written per trial */

/* One sample at index i: the integrand's channels, times a quadrature weight. */
MCQ_INLINE void mcq_sample_channels(mcq_stream *st, const mcq_ulong i, mcq_real *f,
                                    const mcq_ctx *ctx, __global const double *params)
{
    mcq_real x[MCQ_D];
    mcq_stream_point(st, i, x, ctx);
#if MCQ_K == 1
    f[0] = mcq_integrand(x, params);
#else
    mcq_integrand_channels(x, params, f);
#endif
#ifdef MCQ_SAMPLER_WEIGHTED
#pragma unroll
    for (uint q = 0; q < MCQ_K; ++q)
        f[q] *= mcq_stream_weight(st);  /* quadrature: N w_i, see sampler_tensor.h */
#endif
}

#ifdef MCQ_WEIGHT_DIAG
/* The running maximum of the lanes' current sub-blocks and where they go. */
typedef struct {
    mcq_real sub, sub2;     /* the largest and second largest weight of the sub-block */
    __global double *out;   /* submax + this work-item's first block (lane 0) */
    __global double *out2;  /* submax2 likewise */
    uint log2_sub;
    uint n_blocks;          /* the row length of submax: the stride between its rows */
    uint lanes_valid;       /* lanes whose block is in the launch */
} mcq_wdiag;

/* Row k >> log2_sub of submax holds that sub-block of every block, so the lanes'
 * (consecutive blocks') maxima are one vector store. */
MCQ_INLINE void mcq_wdiag_row(__global double *row, const mcq_real v, const uint valid)
{
#if MCQ_W == 1
    row[0] = v;
#else
    if (valid == MCQ_W) {
        MCQ_CAT(vstore, MCQ_W)(v, 0, row);
    } else {
        double p[MCQ_W];
        MCQ_CAT(vstore, MCQ_W)(v, 0, p);
        for (uint l = 0; l < valid; ++l) row[l] = p[l];
    }
#endif
}

MCQ_INLINE void mcq_wdiag_store(mcq_wdiag *wd, const uint k)
{
    const size_t at = (size_t)(k >> wd->log2_sub) * wd->n_blocks;
    mcq_wdiag_row(wd->out + at, wd->sub, wd->lanes_valid);
    mcq_wdiag_row(wd->out2 + at, wd->sub2, wd->lanes_valid);
    wd->sub = wd->sub2 = (mcq_real)0.0;
}
#define MCQ_WDIAG_ARG , mcq_wdiag *wd
#define MCQ_WDIAG_PASS , &wd
#else
#define MCQ_WDIAG_ARG
#define MCQ_WDIAG_PASS
#endif

/* Samples at local offsets [k, end) of every lane, in order, into the lanes' sums; the
 * stream steps after each sample (to end at most, which may be MCQ_BLOCK). Lanes add 0
 * for indices >= n_total. The loop stores nothing, so parameters stay in registers.
 * It is inlined once, at one call site: a second call site (an unmasked copy for the
 * work-items whose blocks are whole) compiled every sampler and integrand twice, which
 * cost 20-30% of each program's build, and the mask (a compare and a select a channel)
 * is lost in the per-sample work (benchmarks/bench_core.py at d = 8: the same speed). */
MCQ_INLINE void mcq_accumulate(mcq_stream *st, const mcq_ulong i0, uint k, const uint end,
                           const ulong n_total, mcq_real *s, mcq_real *c,
                           const mcq_ctx *ctx, __global const double *params MCQ_WDIAG_ARG)
{
    for (; k < end; ++k) {
        const mcq_ulong i = i0 + k;
        mcq_real f[MCQ_K];
        mcq_sample_channels(st, i, f, ctx, params);
#pragma unroll
        for (uint q = 0; q < MCQ_K; ++q) {
            f[q] = mcq_select_real((mcq_real)0.0, f[q], (mcq_mask)(i < n_total));
            mcq_neumaier_add(&s[q], &c[q], f[q]);
        }
#ifdef MCQ_WEIGHT_DIAG
        {
            const mcq_real w = mcq_fabs(f[0]);
            const mcq_real ws = w * 0x1p-600;
            s[MCQ_K] += w;
            s[MCQ_K + 1] += w * w;
            s[MCQ_K + 2] += ws * ws;
            /* the two largest: w above the first moves the first down */
            const mcq_mask above = (mcq_mask)(w > wd->sub);
            wd->sub2 = mcq_select_real(wd->sub2, mcq_select_real(w, wd->sub, above),
                                       (mcq_mask)(w > wd->sub2));
            wd->sub = mcq_select_real(wd->sub, w, above);
            if (((k + 1) & ((1u << wd->log2_sub) - 1u)) == 0) {
                /* max w: the sub-blocks' maxima, taken as they close */
                s[MCQ_K + 3] = mcq_select_real(s[MCQ_K + 3], wd->sub,
                                               (mcq_mask)(wd->sub > s[MCQ_K + 3]));
                mcq_wdiag_store(wd, k);
            }
        }
#endif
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
    __global double *prefix        /* [trial][channel][MCQ_LOG2_BLOCK][2]: block 0 at 2^p */
#ifdef MCQ_WEIGHT_DIAG
    , const uint log2_sub,         /* sub-blocks of 2^log2_sub samples (<= the block) */
    const uint sub_blocks,         /* blocks per row of submax (the slice's) */
    const uint sub_at,             /* the row's column of this launch's first block */
    __global double *submax,       /* [trial][sub-block in block][sub_blocks]: max w */
    __global double *submax2       /* likewise: the second largest w */
#endif
    )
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
    mcq_real s[MCQ_KT], c[MCQ_KT];
#pragma unroll
    for (uint q = 0; q < MCQ_KT; ++q) s[q] = c[q] = (mcq_real)0.0;
    const ulong remaining = n_total - first_index;
#ifdef MCQ_WEIGHT_DIAG
    mcq_wdiag wd;
    wd.sub = wd.sub2 = (mcq_real)0.0;
    wd.log2_sub = log2_sub;
    {
        const ulong b = first_block - block_first;
        const ulong left = (ulong)n_blocks - b;
        wd.lanes_valid = (uint)(left < MCQ_W ? left : MCQ_W);
        wd.n_blocks = sub_blocks;
        wd.out = submax + ((size_t)t << (MCQ_LOG2_BLOCK - log2_sub)) * sub_blocks + sub_at + b;
        wd.out2 = submax2 + ((size_t)t << (MCQ_LOG2_BLOCK - log2_sub)) * sub_blocks + sub_at + b;
    }
#endif
    {
        /* In segments [2^(p-1), 2^p) for block 0, which records its sum after 2^p
         * samples (p < MCQ_LOG2_BLOCK); in one segment for every other work-item. */
        const uint steps = remaining < MCQ_BLOCK ? (uint)remaining : MCQ_BLOCK;
        uint k = 0;
        for (uint p = 0; k < steps; ++p) {
            const bool record = record_prefix && p < MCQ_LOG2_BLOCK;
            const uint end = (record && (1u << p) < steps) ? (1u << p) : steps;
            mcq_accumulate(&st, i0, k, end, n_total, s, c, &ctx, params MCQ_WDIAG_PASS);
            k = end;
            if (record && k == (1u << p)) {
                /* unrolled, as every loop over channels: constant indices keep s and c
                 * in registers (a variable index puts the arrays on the stack) */
#pragma unroll
                for (uint q = 0; q < MCQ_KT; ++q) {
                    __global double *out =
                        prefix + (((size_t)t * MCQ_KT + q) * MCQ_LOG2_BLOCK + p) * 2;
                    mcq_real v = s[q];
#ifdef MCQ_WEIGHT_DIAG
                    /* max w so far: the closed sub-blocks' and the open one's */
                    if (q == MCQ_K + 3)
                        v = mcq_select_real(v, wd.sub, (mcq_mask)(wd.sub > v));
#endif
#if MCQ_W == 1
                    out[0] = v; out[1] = c[q];
#else
                    out[0] = v.s0; out[1] = c[q].s0;
#endif
                }
            }
        }
#ifdef MCQ_WEIGHT_DIAG
        /* the sub-block that holds n_total, cut short (its later samples count as 0) */
        if (steps & ((1u << log2_sub) - 1u)) {
            s[MCQ_K + 3] = mcq_select_real(s[MCQ_K + 3], wd.sub,
                                           (mcq_mask)(wd.sub > s[MCQ_K + 3]));
            mcq_wdiag_store(&wd, steps - 1);
        }
#endif
    }

#pragma unroll
    for (uint q = 0; q < MCQ_KT; ++q) {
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
                    partials + (((size_t)t * MCQ_KT + q) * n_blocks + b) * 2;
                out[0] = sl[l];
                out[1] = cl[l];
            }
        }
    }
}

#ifdef MCQ_WEIGHT_DIAG
/* The weights w = |f / p| of chosen sub-blocks, again: work-item g evaluates MCQ_W
 * sub-blocks of one trial (lane l: sub-block subs[g * MCQ_W + l], ascending within the
 * work-item, each an aligned run of 2^log2_sub indices) with the same stream and
 * integrand as mcq_estimate, so the values are those the sums saw, bit for bit. */
__kernel void mcq_weights(
    const ulong n_total,           /* the pass's points (the samplers' design size) */
    const uint n_groups,           /* work-items with sub-blocks */
    const ulong seed,              /* study seed */
    const ulong strata_k,          /* strata per axis (jittered), else 0 */
    const uint log2_sub,           /* sub-blocks of 2^log2_sub samples */
    __global const ulong *table,   /* sampler tables */
    __global const double *params, /* integrand parameters */
    __global const uint *trial_of, /* [group]: the trial of the work-item's lanes */
    __global const ulong *subs,    /* [group * MCQ_W + l]: sub-block of lane l */
    __global double *weights)      /* [(group << log2_sub) + k][lane]: w of sample k */
{
    const uint g = get_global_id(0);
    if (g >= n_groups) return;
    mcq_ctx ctx;
    ctx.seed = seed;
    ctx.trial = trial_of[g];
    ctx.d = MCQ_D;
    ctx.n = n_total;
    ctx.k = strata_k;
    ctx.table = table;
    ulong first[MCQ_W];
    for (uint l = 0; l < MCQ_W; ++l) first[l] = subs[(size_t)g * MCQ_W + l] << log2_sub;
#if MCQ_W == 1
    const mcq_ulong i0 = first[0];
#else
    const mcq_ulong i0 = MCQ_CAT(vload, MCQ_W)(0, first);
#endif
    mcq_stream st;
    mcq_stream_begin(&st, i0, &ctx);
    const uint size = 1u << log2_sub;
    for (uint k = 0; k < size; ++k) {
        mcq_real f[MCQ_K];
        mcq_sample_channels(&st, i0 + k, f, &ctx, params);
        const mcq_real w = mcq_fabs(f[0]);
#if MCQ_W == 1
        weights[((size_t)g << log2_sub) + k] = w;
#else
        MCQ_CAT(vstore, MCQ_W)(w, ((size_t)g << log2_sub) + k, weights);
#endif
        if (k + 1 < size) mcq_stream_next(&st, k + 1, &ctx);
    }
}

/* The key (bit pattern) of the rank-th largest of the doubles >= 0 row[s * stride + b],
 * s < rows, b < len + (s < extra), b a multiple of step: a most-significant-digit radix
 * select, 11 bits at a time (the bit patterns of non-negative doubles order as the
 * values; these are never NaN), stopping where one key is left. */
MCQ_INLINE ulong mcq_wtau_kth(__global const double *base, const uint rows,
                              const size_t stride, const uint len, const uint extra,
                              const uint step, uint rank, uint *hist)
{
    ulong prefix = 0, mask = 0;
    for (int hi = 63; hi > 0; hi -= 11) {
        const int lo = hi > 11 ? hi - 11 : 0;
        const uint bins = 1u << (hi - lo);
        for (uint d = 0; d < bins; ++d) hist[d] = 0;
        for (uint s = 0; s < rows; ++s) {
            __global const double *row = base + (size_t)s * stride;
            const uint nb = len + (s < extra);
            for (uint b = 0; b < nb; b += step) {
                const ulong key = as_ulong(row[b]);
                if ((key & mask) == prefix) ++hist[(uint)(key >> lo) & (bins - 1u)];
            }
        }
        uint d = bins, above = 0;
        while (d > 0 && above + hist[d - 1] < rank) above += hist[--d];
        --d;                                 /* the digit of the rank-th largest */
        rank -= above;
        prefix |= (ulong)d << lo;
        mask |= (ulong)(bins - 1u) << lo;
        if (hist[d] == 1 && lo > 0) {        /* one key left: find it */
            for (uint s = 0; s < rows; ++s) {
                __global const double *row = base + (size_t)s * stride;
                const uint nb = len + (s < extra);
                for (uint b = 0; b < nb; b += step) {
                    const ulong key = as_ulong(row[b]);
                    if ((key & mask) == prefix) prefix = key;
                }
            }
            break;
        }
    }
    return prefix;
}

/* The cutoff of the largest weights (mcqcl/engine.py: _weight_tails), for trial t and
 * the q-th N: tau, the ms[q]-th largest maximum of the sub-blocks j < fulls[q] (> ms[q])
 * of submax (the slice's rows, as mcq_estimate writes them), and the sub-blocks whose
 * maximum exceeds tau (fewer than ms[q]): j with bit 31 set where the second largest
 * weight exceeds tau too, and the maximum. Only these go back to the host.
 *
 * Where there are 8 blocks or more, the sample of every 16th block brackets tau (its
 * ranks M/full +- 4 standard deviations: [lo, hi]) and one scan keeps the sub-blocks
 * above hi and those in the bracket (in `bj`, `bv`, `bs`); where the bracket holds the
 * M-th largest (and fits), tau is selected among its few maxima. Otherwise (a missed
 * bracket, many ties) the radix select runs over all the maxima, then a scan keeps
 * those above tau. Both give the same tau and sub-blocks. */
__kernel void mcq_wtau(
    const uint spb,                /* sub-blocks per block */
    const uint sub_blocks,         /* blocks per row of submax */
    const uint cap,                /* entries per (t, q) of the outputs and scratch */
    __global const uint *fulls,    /* [q]: the sub-blocks below N */
    __global const uint *ms,       /* [q]: the tail's length M */
    __global const double *submax, /* [t][sub-block in block][sub_blocks] */
    __global const double *submax2,
    __global double *tau,          /* [t][q] */
    __global uint *count,          /* [t][q]: the sub-blocks whose maximum exceeds tau */
    __global uint *sub,            /* [(t * nq + q) * cap + c] */
    __global double *maxv,         /* likewise */
    __global double *sec,          /* scratch, likewise: their second largest */
    __global uint *bj,             /* scratch: the bracket's sub-blocks, */
    __global double *bv,           /* maxima */
    __global double *bs)           /* and second largest */
{
    const uint q = get_global_id(0), t = get_global_id(1), nq = get_global_size(0);
    const uint full = fulls[q], fb = full / spb, fs = full % spb, M = ms[q];
    __global const double *base = submax + (size_t)t * spb * sub_blocks;
    __global const double *base2 = submax2 + (size_t)t * spb * sub_blocks;
    const size_t out = ((size_t)t * nq + q) * cap;
    uint hist[2048];
    uint c = 0;
    ulong key = 0;
    bool done = false;
    if (fb >= 8 * 16) {
        const uint ns = ((fb + 15u) / 16u) * spb;   /* blocks 0, 16, 32, ... below fb */
        const double p = (double)M / (double)full, r = p * ns;
        const double delta = 4.0 * sqrt(ns * p * (1.0 - p)) + 2.0;
        const uint r_hi = (uint)fmax(1.0, floor(r - delta));
        const uint r_lo = (uint)fmin((double)ns, ceil(r + delta));
        const double hi = as_double(mcq_wtau_kth(base, spb, sub_blocks, fb, 0, 16, r_hi, hist));
        const double lo = as_double(mcq_wtau_kth(base, spb, sub_blocks, fb, 0, 16, r_lo, hist));
        uint A = 0, C = 0;
        for (uint s = 0; s < spb; ++s) {
            __global const double *row = base + (size_t)s * sub_blocks;
            __global const double *row2 = base2 + (size_t)s * sub_blocks;
            const uint nb = fb + (s < fs);
            for (uint b = 0; b < nb; ++b) {
                const double v = row[b];
                if (v > hi) {
                    if (A < cap) {
                        sub[out + A] = b * spb + s; maxv[out + A] = v; sec[out + A] = row2[b];
                    }
                    ++A;
                } else if (v >= lo) {
                    if (C < cap) {
                        bj[out + C] = b * spb + s; bv[out + C] = v; bs[out + C] = row2[b];
                    }
                    ++C;
                }
            }
        }
        if (A < M && M <= A + C && C <= cap) {
            key = mcq_wtau_kth(bv + out, 1, 0, C, 0, 1, M - A, hist);
            const double cut = as_double(key);
            c = A;
            for (uint i = 0; i < C; ++i) {
                if (bv[out + i] > cut) {
                    sub[out + c] = bj[out + i]; maxv[out + c] = bv[out + i];
                    sec[out + c] = bs[out + i];
                    ++c;
                }
            }
            for (uint i = 0; i < c; ++i)
                if (sec[out + i] > cut) sub[out + i] |= 0x80000000u;
            done = true;
        }
    }
    if (!done) {
        key = mcq_wtau_kth(base, spb, sub_blocks, fb, fs, 1, M, hist);
        const double cut = as_double(key);
        c = 0;
        for (uint s = 0; s < spb; ++s) {
            __global const double *row = base + (size_t)s * sub_blocks;
            __global const double *row2 = base2 + (size_t)s * sub_blocks;
            const uint nb = fb + (s < fs);
            for (uint b = 0; b < nb; ++b) {
                if (row[b] > cut) {
                    sub[out + c] = (b * spb + s) | ((row2[b] > cut) ? 0x80000000u : 0u);
                    maxv[out + c] = row[b];
                    ++c;
                }
            }
        }
    }
    tau[(size_t)t * nq + q] = as_double(key);
    count[(size_t)t * nq + q] = c;
}
#endif
