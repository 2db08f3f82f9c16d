/* sampler_sobol.h: the Sobol sequence with Joe & Kuo's direction numbers
 * (new-joe-kuo-6.21201), 64-bit indices and 64-bit digits, in Gray-code order as
 * scipy.stats.qmc.Sobol: point i = XOR of V_j[k] over the set bits k of i ^ (i >> 1).
 *
 * ctx->table: V[j * 64 + k], the k-th direction number of dimension j as a 64-bit
 * fraction (V[j*64] carries the most significant digit).
 * randomize (one -D): MCQ_RANDOMIZE_NONE, MCQ_RANDOMIZE_SHIFT (random digital shift per
 * trial and dimension), MCQ_RANDOMIZE_OWEN (hash-based nested uniform scrambling seeded
 * per trial and dimension).
 * The stream walks an aligned block in Gray-code order: one XOR per dimension per step,
 * the same step in every lane because blocks are aligned to a power of two.
 */
#ifndef MCQ_SAMPLER_SOBOL_H
#define MCQ_SAMPLER_SOBOL_H
#include "mcq_common.h"
#include "scramble.h"

#define MCQ_SOBOL_BITS 64

/* Unrandomized digits of point i in dimension j. */
inline mcq_ulong mcq_sobol_digits(mcq_ulong i, uint j, __global const ulong *v)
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

inline mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    mcq_ulong x = mcq_sobol_digits(i, j, ctx->table);
#if defined(MCQ_RANDOMIZE_SHIFT)
    x ^= (mcq_ulong)mcq_sobol_shift(ctx, j);
#elif defined(MCQ_RANDOMIZE_OWEN)
    x = mcq_owen_scramble64(x, mcq_sobol_owen_seed(ctx, j));
#endif
    return mcq_u64_to_unit(x);
}

#ifdef MCQ_D
typedef struct {
    mcq_ulong x[MCQ_D];      /* current digits (already digitally shifted) */
#if defined(MCQ_RANDOMIZE_OWEN)
    ulong seed[MCQ_D];
#endif
} mcq_stream;

inline void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    for (uint j = 0; j < MCQ_D; ++j) {
        s->x[j] = mcq_sobol_digits(i0, j, ctx->table);
#if defined(MCQ_RANDOMIZE_SHIFT)
        /* A digital shift commutes with the Gray-code XOR steps: apply it once. */
        s->x[j] ^= (mcq_ulong)mcq_sobol_shift(ctx, j);
#elif defined(MCQ_RANDOMIZE_OWEN)
        s->seed[j] = mcq_sobol_owen_seed(ctx, j);
#endif
    }
}

/* Move from local offset k_next - 1 to k_next inside an aligned block. */
inline void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx)
{
    const uint bit = (uint)__builtin_ctz(k_next);
    for (uint j = 0; j < MCQ_D; ++j)
        s->x[j] ^= (mcq_ulong)ctx->table[(size_t)j * MCQ_SOBOL_BITS + bit];
}

inline void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    for (uint j = 0; j < MCQ_D; ++j) {
#if defined(MCQ_RANDOMIZE_OWEN)
        x[j] = mcq_u64_to_unit(mcq_owen_scramble64(s->x[j], s->seed[j]));
#else
        x[j] = mcq_u64_to_unit(s->x[j]);
#endif
    }
}
#endif
#endif
