/* randomize_shift.h: a random shift per trial and dimension (the contract: randomize.h):
 * the Cranley-Patterson rotation frac(x + U) of a coordinate (unit; halton, hammersley's
 * radical inverses, the midpoint rule), the same modulo 2^64 in fixed point (torus;
 * lattice, kronecker), and a digital shift x ^ e (digital; sobol, tag 1). The digits of a
 * radical inverse stay as they are (the rotation comes after them). */
#ifndef MCQ_RAND_HEADER_SHIFT_H
#define MCQ_RAND_HEADER_SHIFT_H
#include "randomize.h"

#define MCQ_RAND_RANDOM 1

/* unit */
inline double mcq_rand_unit_key(const mcq_ctx *ctx, uint j, uint tag)
{
    return mcq_rand_uniform53(mcq_hash4(ctx->seed, ctx->trial, j, tag));
}
MCQ_INLINE mcq_real mcq_rand_unit(mcq_real x, double key) { return mcq_cp_shift(x, key); }

/* torus */
inline ulong mcq_rand_torus_key(const mcq_ctx *ctx, uint j, uint tag) { return mcq_hash4(ctx->seed, ctx->trial, j, tag); }
MCQ_INLINE mcq_real mcq_rand_torus_unit(mcq_ulong x) { return mcq_u64_to_unit(x); }

/* digital: M the identity, e random */
#define MCQ_RAND_DIGITAL_NESTED 0
typedef struct { ulong shift; } mcq_rand_linear;
inline void mcq_rand_linear_init(mcq_rand_linear *r, const mcq_ctx *ctx, uint j)
{
    r->shift = mcq_hash4(ctx->seed, ctx->trial, j, 1u);
}
#define mcq_rand_linear_apply(r, x) (x)
#define mcq_rand_linear_apply_scalar(r, v) (v)
#define mcq_rand_linear_shift(r) ((r)->shift)
MCQ_INLINE mcq_real mcq_rand_digital_unit(mcq_ulong x, uint j, const mcq_ctx *ctx)
{
    return mcq_u64_to_unit(x ^ (mcq_ulong)mcq_hash4(ctx->seed, ctx->trial, j, 1u));
}

/* digits */
#define MCQ_RAND_DIGITS MCQ_DIGITS_MAPPED
#define MCQ_RAND_DIGIT_IDENTITY 1
inline ulong mcq_rand_digits_seed(const mcq_ctx *ctx, uint j) { return 0UL; }
#define mcq_rand_digit(d, b, seed, k) (d)
#define mcq_rand_digit_scalar(d, b, seed, k) (d)
#define mcq_rand_radical_inverse(i, b, seed) mcq_radical_inverse((i), (b))
#endif
