/* sampler_lattice.h: an extensible rank-1 lattice sequence in base 2,
 * x_ij = frac(phi_2(i) z_j), z the generating vector (ctx->table[j], odd integers) and
 * phi_2 the van der Corput radical inverse: for i < 2^m, phi_2(i) runs over k / 2^m, so
 * every prefix of length 2^m is the lattice {frac(k z / 2^m)} (Hickernell, Hong,
 * L'Ecuyer & Lemieux 2000, "Extensible lattice sequences for quasi-Monte Carlo
 * quadrature"); the vector is an embedded one (tables.lattice_generating_vector), good
 * for every 2^m in its range. Arithmetic is exact in 64-bit fixed point: phi_2(i) is
 * reverse_bits64(i) / 2^64, and frac(phi_2(i) z_j) is the product reverse_bits64(i) z_j
 * modulo 2^64 (no float product), rounded down to 53 bits at the end.
 * randomize: the torus hooks (randomize.h, tag 14): none; shift, the Cranley-Patterson
 * rotation frac(x + Delta_j) with Delta_j a random 64-bit fraction per trial and
 * dimension, added modulo 2^64 (exact); shift_baker, that and then the baker's (tent)
 * transform 1 - |2x - 1| = 2 min(x, 1 - x), exact on the 53-bit value.
 * The stream adds a tabulated step per dimension per index (see below).
 */
#ifndef MCQ_SAMPLER_LATTICE_H
#define MCQ_SAMPLER_LATTICE_H
#include "mcq_common.h"
#ifndef MCQ_RAND_RANDOM
#error "sampler_lattice.h: include the variant's randomize_<name>.h first (mcqcl.codegen does)"
#endif

inline ulong mcq_lattice_shift(const mcq_ctx *ctx, uint j) { return mcq_rand_torus_key(ctx, j, 14u); }

/* frac(phi_2(i) z_j + Delta_j) as a 64-bit fraction. */
MCQ_INLINE mcq_ulong mcq_lattice_fixed(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    return mcq_reverse_bits64(i) * (mcq_ulong)ctx->table[j] + (mcq_ulong)mcq_lattice_shift(ctx, j);
}

MCQ_INLINE mcq_real mcq_lattice_unit(mcq_ulong x) { return mcq_rand_torus_unit(x); }

MCQ_INLINE mcq_real mcq_sampler_coord(mcq_ulong i, uint j, const mcq_ctx *ctx)
{
    return mcq_lattice_unit(mcq_lattice_fixed(i, j, ctx));
}

#ifdef MCQ_D
/* Inside an aligned block, i = i0 + k with k < 2^B below i0's bits, so
 * phi_2(i) = phi_2(i0) + phi_2(k) and x(i) = x(i0) + reverse_bits64(k) z mod 2^64. From k
 * to k + 1 the trailing ones of k clear and bit t = ctz(k + 1) sets: reverse_bits64 of k
 * gains 2^(63-t) - sum_{b<t} 2^(63-b) = 3 2^(63-t) modulo 2^64, so the step is
 * (3 << (63 - t)) z_j modulo 2^64: one addition per dimension per index, the same t in
 * every lane. */
#define MCQ_LATTICE_STEP_BITS (MCQ_LOG2_BLOCK + 1)

typedef struct {
    mcq_ulong x[MCQ_D];
    ulong step[MCQ_D][MCQ_LATTICE_STEP_BITS];
} mcq_stream;

MCQ_INLINE void mcq_stream_begin(mcq_stream *s, mcq_ulong i0, const mcq_ctx *ctx)
{
    for (uint j = 0; j < MCQ_D; ++j) {
        s->x[j] = mcq_lattice_fixed(i0, j, ctx);
        for (uint t = 0; t < MCQ_LATTICE_STEP_BITS; ++t)
            s->step[j][t] = (3UL << (63 - t)) * ctx->table[j];
    }
}

/* Move from local offset k_next - 1 to k_next inside an aligned block (k_next <= B). */
MCQ_INLINE void mcq_stream_next(mcq_stream *s, uint k_next, const mcq_ctx *ctx)
{
    const uint t = (uint)__builtin_ctz(k_next);
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j)
        s->x[j] += (mcq_ulong)s->step[j][t];
}

MCQ_INLINE void mcq_stream_point(mcq_stream *s, mcq_ulong i, mcq_real *x, const mcq_ctx *ctx)
{
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_D; ++j)
        x[j] = mcq_lattice_unit(s->x[j]);
}
#endif
#endif
