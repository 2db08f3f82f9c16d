/* sampler_sobol.h: the Sobol sequence with Joe & Kuo's direction numbers
 * (new-joe-kuo-6.21201), 64-bit indices and 64-bit digits, in Gray-code order as
 * scipy.stats.qmc.Sobol: point i = XOR of V_j[k] over the set bits k of i ^ (i >> 1).
 *
 * ctx->table: V[j * 64 + k], the k-th direction number of dimension j as a 64-bit
 * fraction (V[j*64] carries the most significant digit).
 * randomize (one -D): MCQ_RANDOMIZE_NONE, MCQ_RANDOMIZE_SHIFT (random digital shift per
 * trial and dimension), MCQ_RANDOMIZE_OWEN (hash-based nested uniform scrambling seeded
 * per trial and dimension), MCQ_RANDOMIZE_LMS (Matousek's random linear matrix scramble:
 * y = M x + e over GF(2), M a random lower-triangular 64 x 64 binary matrix with unit
 * diagonal and e a random digital shift, per trial and dimension; digit k of y depends on
 * digits 1..k of x only, so nets stay nets).
 * The stream walks an aligned block in Gray-code order: one XOR per dimension per step,
 * the same step in every lane because blocks are aligned to a power of two.
 */
#ifndef MCQ_SAMPLER_SOBOL_H
#define MCQ_SAMPLER_SOBOL_H
#include "mcq_common.h"
#include "scramble.h"

#define MCQ_SOBOL_BITS 64

/* Unrandomized digits of point i in dimension j. */
MCQ_INLINE mcq_ulong mcq_sobol_digits(mcq_ulong i, uint j, __global const ulong *v)
{
    mcq_ulong g = i ^ (i >> 1);
    mcq_ulong x = (mcq_ulong)0;
    __global const ulong *vj = v + (size_t)j * MCQ_SOBOL_BITS;
    for (uint k = 0; k < MCQ_SOBOL_BITS && MCQ_ANY(g != (mcq_ulong)0); ++k) {
        x ^= (mcq_ulong)vj[k] & ((mcq_ulong)0 - (g & (mcq_ulong)1));
        g >>= 1;
    }
    return x;
}

inline ulong mcq_sobol_shift(const mcq_ctx *ctx, uint j) { return mcq_hash4(ctx->seed, ctx->trial, j, 1u); }
inline ulong mcq_sobol_owen_seed(const mcq_ctx *ctx, uint j) { return mcq_hash4(ctx->seed, ctx->trial, j, 2u); }

/* ---- LMS: the matrix M of dimension j of a trial, by columns ------------------------
 * Column l (the image of input digit l + 1, l = 0 the most significant) has digit l + 1
 * set, random digits below it and none above: (r_l | 2^63) >> l. */
inline ulong mcq_lms_column(ulong key, uint l)
{
    return (mcq_mix64(key + (ulong)l * 0x9e3779b97f4a7c15UL) | 0x8000000000000000UL) >> l;
}

/* M v for a value the same in every lane (direction numbers). */
inline ulong mcq_lms_apply_scalar(const ulong *col, ulong v)
{
    ulong y = 0;
    for (uint l = 0; l < MCQ_SOBOL_BITS; ++l)
        if ((v >> (63 - l)) & 1UL) y ^= col[l];
    return y;
}

/* M x for lanes: XOR of the columns of x's set digits. */
MCQ_INLINE mcq_ulong mcq_lms_apply(const ulong *col, mcq_ulong x)
{
    mcq_ulong y = (mcq_ulong)0;
    for (uint l = 0; l < MCQ_SOBOL_BITS; ++l)
        y ^= (mcq_ulong)col[l] & ((mcq_ulong)0 - ((x >> (63 - l)) & (mcq_ulong)1));
    return y;
}

inline void mcq_lms_columns(const mcq_ctx *ctx, uint j, ulong *col)
{
    const ulong key = mcq_hash4(ctx->seed, ctx->trial, j, 13u);
    for (uint l = 0; l < MCQ_SOBOL_BITS; ++l) col[l] = mcq_lms_column(key, l);
}

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    mcq_ulong x = mcq_sobol_digits(i, j, ctx->table);
#if defined(MCQ_RANDOMIZE_OWEN)
    const mcq_uint hi = mcq_convert_uint(x >> 32);
    return mcq_owen_scramble_unit(hi, mcq_reverse_bits32(hi),
                                  mcq_reverse_bits32(mcq_convert_uint(x)),
                                  mcq_sobol_owen_seed(ctx, j));
#else
#if defined(MCQ_RANDOMIZE_LMS)
    ulong col[MCQ_SOBOL_BITS];
    mcq_lms_columns(ctx, j, col);
    x = mcq_lms_apply(col, x);
#endif
#if defined(MCQ_RANDOMIZE_SHIFT) || defined(MCQ_RANDOMIZE_LMS)
    x ^= (mcq_ulong)mcq_sobol_shift(ctx, j);
#endif
    return mcq_u64_to_unit(x);
#endif
}

#ifdef MCQ_D
/* The Gray-code steps inside a block flip direction numbers 0 .. MCQ_LOG2_BLOCK (the
 * last only by the step past the block's end, which mcq_stream_next allows). */
#define MCQ_SOBOL_STEP_BITS (MCQ_LOG2_BLOCK + 1)

#if defined(MCQ_RANDOMIZE_OWEN)
/* Owen: the digits as the scramble takes them (mcq_owen_scramble_unit): the top half,
 * and both halves bit-reversed; bit reversal commutes with XOR, so the stream steps the
 * reversed digits by reversed direction numbers, tabulated once per work-item. */
typedef struct {
    mcq_uint hi[MCQ_D], rhi[MCQ_D], rlo[MCQ_D];
    ulong seed[MCQ_D];
    uint v_hi[MCQ_D][MCQ_SOBOL_STEP_BITS];
    uint v_rhi[MCQ_D][MCQ_SOBOL_STEP_BITS];
    uint v_rlo[MCQ_D][MCQ_SOBOL_STEP_BITS];
} mcq_stream;

MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    for (uint j = 0; j < MCQ_D; ++j) {
        const mcq_ulong x = mcq_sobol_digits(i0, j, ctx->table);
        s->hi[j] = mcq_convert_uint(x >> 32);
        s->rhi[j] = mcq_reverse_bits32(s->hi[j]);
        s->rlo[j] = mcq_reverse_bits32(mcq_convert_uint(x));
        s->seed[j] = mcq_sobol_owen_seed(ctx, j);
        for (uint b = 0; b < MCQ_SOBOL_STEP_BITS; ++b) {
            const ulong v = ctx->table[(size_t)j * MCQ_SOBOL_BITS + b];
            s->v_hi[j][b] = (uint)(v >> 32);
            s->v_rhi[j][b] = mcq_reverse_bits32_scalar((uint)(v >> 32));
            s->v_rlo[j][b] = mcq_reverse_bits32_scalar((uint)v);
        }
    }
}

/* Move from local offset k_next - 1 to k_next inside an aligned block (k_next <= B). */
MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx)
{
    const uint bit = (uint)__builtin_ctz(k_next);
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j) {
        s->hi[j] ^= (mcq_uint)s->v_hi[j][bit];
        s->rhi[j] ^= (mcq_uint)s->v_rhi[j][bit];
        s->rlo[j] ^= (mcq_uint)s->v_rlo[j][bit];
    }
}

MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j)
        x[j] = mcq_owen_scramble_unit(s->hi[j], s->rhi[j], s->rlo[j], s->seed[j]);
}

#else /* none, shift, lms */
/* The digits below the top 53 never reach the double: the stream keeps them cleared, so
 * a coordinate is one exact unsigned conversion and a scaling (the same value as
 * mcq_u64_to_unit), and steps by direction numbers cleared likewise. */
#define MCQ_SOBOL_TOP53 0xfffffffffffff800UL

typedef struct {
    mcq_ulong x[MCQ_D];      /* current top 53 digits (already digitally shifted) */
    ulong v[MCQ_D][MCQ_SOBOL_STEP_BITS];
} mcq_stream;

MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    for (uint j = 0; j < MCQ_D; ++j) {
        s->x[j] = mcq_sobol_digits(i0, j, ctx->table);
#if defined(MCQ_RANDOMIZE_LMS)
        /* M is linear: M (x ^ v) = M x ^ M v, so scrambling the start and the direction
         * numbers of the steps scrambles every point, one XOR per step as before. */
        ulong col[MCQ_SOBOL_BITS];
        mcq_lms_columns(ctx, j, col);
        s->x[j] = mcq_lms_apply(col, s->x[j]);
#endif
#if defined(MCQ_RANDOMIZE_SHIFT) || defined(MCQ_RANDOMIZE_LMS)
        /* A digital shift commutes with the Gray-code XOR steps: apply it once. */
        s->x[j] ^= (mcq_ulong)mcq_sobol_shift(ctx, j);
#endif
        s->x[j] &= (mcq_ulong)MCQ_SOBOL_TOP53;
        for (uint b = 0; b < MCQ_SOBOL_STEP_BITS; ++b) {
            ulong v = ctx->table[(size_t)j * MCQ_SOBOL_BITS + b];
#if defined(MCQ_RANDOMIZE_LMS)
            v = mcq_lms_apply_scalar(col, v);
#endif
            s->v[j][b] = v & MCQ_SOBOL_TOP53;
        }
    }
}

/* Move from local offset k_next - 1 to k_next inside an aligned block (k_next <= B). */
MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx)
{
    const uint bit = (uint)__builtin_ctz(k_next);
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j)
        s->x[j] ^= (mcq_ulong)s->v[j][bit];
}

MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j)
        x[j] = mcq_convert_real_ulong(s->x[j]) * 0x1p-64;
}
#endif
#endif
#endif
