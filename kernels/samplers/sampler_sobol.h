/* sampler_sobol.h: the Sobol sequence with Joe & Kuo's direction numbers
 * (new-joe-kuo-6.21201), 64-bit indices and 64-bit digits, in Gray-code order as
 * scipy.stats.qmc.Sobol: point i = XOR of V_j[k] over the set bits k of i ^ (i >> 1).
 *
 * ctx->table: V[j * 64 + k], the k-th direction number of dimension j as a 64-bit
 * fraction (V[j*64] carries the most significant digit).
 * randomize: the digital hooks (randomize.h): none, shift (random digital shift per
 * trial and dimension), owen (hash-based nested uniform scrambling seeded per trial and
 * dimension), lms (Matousek's random linear matrix scramble y = M x + e over GF(2),
 * randomize_lms.h; digit k of y depends on digits 1..k of x only, so nets stay nets).
 * The stream walks an aligned block in Gray-code order: one XOR per dimension per step,
 * the same step in every lane because blocks are aligned to a power of two.
 */
#ifndef MCQ_SAMPLER_SOBOL_H
#define MCQ_SAMPLER_SOBOL_H
#include "mcq_common.h"
#ifndef MCQ_RAND_RANDOM
#error "sampler_sobol.h: include the variant's randomize_<name>.h first (mcqcl.codegen does)"
#endif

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

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    return mcq_rand_digital_unit(mcq_sobol_digits(i, j, ctx->table), j, ctx);
}

#ifdef MCQ_D
/* The Gray-code steps inside a block flip direction numbers 0 .. MCQ_LOG2_BLOCK (the
 * last only by the step past the block's end, which mcq_stream_next allows). */
#define MCQ_SOBOL_STEP_BITS (MCQ_LOG2_BLOCK + 1)

#if MCQ_RAND_DIGITAL_NESTED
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
        s->seed[j] = mcq_rand_digital_seed(ctx, j);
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

#else /* linear: none, shift, lms */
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
        /* M is linear: M (x ^ v) = M x ^ M v, so scrambling the start and the direction
         * numbers of the steps scrambles every point, one XOR per step as before; a
         * digital shift commutes with the Gray-code XOR steps: apply it once. */
        mcq_rand_linear r;
        mcq_rand_linear_init(&r, ctx, j);
        s->x[j] = mcq_rand_linear_apply(&r, mcq_sobol_digits(i0, j, ctx->table))
                  ^ (mcq_ulong)mcq_rand_linear_shift(&r);
        s->x[j] &= (mcq_ulong)MCQ_SOBOL_TOP53;
        for (uint b = 0; b < MCQ_SOBOL_STEP_BITS; ++b) {
            const ulong v = mcq_rand_linear_apply_scalar(&r, ctx->table[(size_t)j * MCQ_SOBOL_BITS + b]);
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
