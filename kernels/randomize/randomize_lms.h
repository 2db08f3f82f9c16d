/* randomize_lms.h: Matousek's random linear matrix scramble over GF(2): y = M x + e, M a
 * random lower-triangular 64 x 64 binary matrix with unit diagonal (tag 13) and e a random
 * digital shift (tag 1), per trial and dimension; digit k of y depends on digits 1..k of
 * x only, so nets stay nets (digital; sobol). The contract: randomize.h. */
#ifndef MCQ_RAND_HEADER_LMS_H
#define MCQ_RAND_HEADER_LMS_H
#include "randomize.h"

#define MCQ_RAND_RANDOM 1

#define MCQ_RAND_DIGITAL_NESTED 0
#define MCQ_LMS_BITS 64

/* M by columns and e. Column l (the image of input digit l + 1, l = 0 the most
 * significant) has digit l + 1 set, random digits below it and none above:
 * (r_l | 2^63) >> l. */
typedef struct { ulong col[MCQ_LMS_BITS]; ulong shift; } mcq_rand_linear;

inline ulong mcq_lms_column(ulong key, uint l)
{
    return (mcq_mix64(key + (ulong)l * 0x9e3779b97f4a7c15UL) | 0x8000000000000000UL) >> l;
}

inline void mcq_rand_linear_init(mcq_rand_linear *r, const mcq_ctx *ctx, uint j)
{
    const ulong key = mcq_hash4(ctx->seed, ctx->trial, j, 13u);
    for (uint l = 0; l < MCQ_LMS_BITS; ++l) r->col[l] = mcq_lms_column(key, l);
    r->shift = mcq_hash4(ctx->seed, ctx->trial, j, 1u);
}

/* M x: XOR of the columns of x's set digits; for lanes and for one value, one body. */
#define MCQ_LMS_APPLY_BODY(T, col, x)                                           \
    T y = (T)0;                                                                 \
    for (uint l = 0; l < MCQ_LMS_BITS; ++l)                                     \
        y ^= (T)col[l] & ((T)0 - ((x >> (63 - l)) & (T)1));                     \
    return y;

MCQ_INLINE mcq_ulong mcq_rand_linear_apply(const mcq_rand_linear *r, mcq_ulong x) { MCQ_LMS_APPLY_BODY(mcq_ulong, r->col, x) }
inline ulong mcq_rand_linear_apply_scalar(const mcq_rand_linear *r, ulong x) { MCQ_LMS_APPLY_BODY(ulong, r->col, x) }
#define mcq_rand_linear_shift(r) ((r)->shift)

MCQ_INLINE mcq_real mcq_rand_digital_unit(mcq_ulong x, uint j, const mcq_ctx *ctx)
{
    mcq_rand_linear r;
    mcq_rand_linear_init(&r, ctx, j);
    return mcq_u64_to_unit(mcq_rand_linear_apply(&r, x) ^ (mcq_ulong)r.shift);
}
#endif
