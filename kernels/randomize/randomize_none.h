/* randomize_none.h: the deterministic point set, every hook the identity (the contract:
 * randomize.h). */
#ifndef MCQ_RAND_HEADER_NONE_H
#define MCQ_RAND_HEADER_NONE_H
#include "randomize.h"

#define MCQ_RAND_RANDOM 0

/* unit */
inline double mcq_rand_unit_key(const mcq_ctx *ctx, uint j, uint tag) { return 0.0; }
MCQ_INLINE mcq_real mcq_rand_unit(mcq_real x, double key) { return x; }

/* torus */
inline ulong mcq_rand_torus_key(const mcq_ctx *ctx, uint j, uint tag) { return 0UL; }
MCQ_INLINE mcq_real mcq_rand_torus_unit(mcq_ulong x) { return mcq_u64_to_unit(x); }

/* digital */
#define MCQ_RAND_DIGITAL_NESTED 0
typedef struct { ulong shift; } mcq_rand_linear;
inline void mcq_rand_linear_init(mcq_rand_linear *r, const mcq_ctx *ctx, uint j) { r->shift = 0UL; }
#define mcq_rand_linear_apply(r, x) (x)
#define mcq_rand_linear_apply_scalar(r, v) (v)
#define mcq_rand_linear_shift(r) (0UL)
MCQ_INLINE mcq_real mcq_rand_digital_unit(mcq_ulong x, uint j, const mcq_ctx *ctx) { return mcq_u64_to_unit(x); }

/* digits */
#define MCQ_RAND_DIGITS MCQ_DIGITS_MAPPED
#define MCQ_RAND_DIGIT_IDENTITY 1
inline ulong mcq_rand_digits_seed(const mcq_ctx *ctx, uint j) { return 0UL; }
#define mcq_rand_digit(d, b, seed, k) (d)
#define mcq_rand_digit_scalar(d, b, seed, k) (d)
#define mcq_rand_radical_inverse(i, b, seed) mcq_radical_inverse((i), (b))
#endif
