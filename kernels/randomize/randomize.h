/* randomize.h: the randomization hooks, the contract every kernels/randomize_<name>.h
 * implements. A program includes exactly one randomize_<name>.h (mcqcl.codegen puts the
 * variant's right after mcq_common.h, before the sampler header), and the samplers call
 * the hooks below instead of testing MCQ_RANDOMIZE_* themselves. Each header includes this
 * one first. Everything a randomization draws is hashed from (seed, trial, dimension j) and
 * a sampler's tag (mcq_hash4), so the hooks keep no state.
 *
 * A randomization implements the hooks of the point representations of the samplers it
 * serves (the registry's Sampler.randomizations says which pairs exist):
 *
 *  every header
 *    MCQ_RAND_RANDOM                        1 when trials differ (registry `random`)
 *
 *  unit: a coordinate in [0, 1) as a double (halton, hammersley, the midpoint rule)
 *    double  mcq_rand_unit_key(ctx, j, tag)   the parameter of dimension j
 *    mcq_real mcq_rand_unit(x, key)           the randomized coordinate
 *
 *  torus: a 64-bit fixed-point fraction, additive (lattice, kronecker)
 *    ulong   mcq_rand_torus_key(ctx, j, tag)  added modulo 2^64 (0: none)
 *    mcq_real mcq_rand_torus_unit(x)          the fraction as a coordinate
 *
 *  digital: 64 base-2 digits of a fraction, digit 1 the top bit (sobol)
 *    mcq_real mcq_rand_digital_unit(x, j, ctx)   the direct formula's coordinate
 *    MCQ_RAND_DIGITAL_NESTED                  0: y = M x ^ e, linear over GF(2) with
 *        mcq_rand_linear (M and e of one dimension), mcq_rand_linear_init(&r, ctx, j),
 *        mcq_rand_linear_apply(&r, x) / mcq_rand_linear_apply_scalar(&r, v) (M x for
 *        lanes / one value, one body) and mcq_rand_linear_shift(&r) (e); a stream may
 *        scramble its start and steps (M is linear). 1: nested, not linear:
 *        mcq_rand_digital_seed(ctx, j) and mcq_owen_scramble_unit.
 *
 *  digits: the base-b digits of a radical inverse (halton, hammersley)
 *    MCQ_RAND_DIGITS                        how the digits change:
 *      MCQ_DIGITS_MAPPED   the same map sigma_b at every position, sigma_b(0) = 0, so a
 *                          value stays the finite sum of the index's own digits (none,
 *                          shift: identity; faure);
 *      MCQ_DIGITS_PERMUTED an independent permutation per position: every position's
 *                          digit counts, the zero digits above the index too;
 *      MCQ_DIGITS_NESTED   a digit's permutation depends on the digits below it
 *                          (owen): mcq_rand_radical_inverse and the owen hooks.
 *    ulong   mcq_rand_digits_seed(ctx, j)     the dimension's seed (0 where unused)
 *    mcq_uint mcq_rand_digit(d, b, seed, k) / uint mcq_rand_digit_scalar(d, b, seed, k)
 *                                           digit d of position k (0 the most
 *                                           significant), lanes / one value, one body
 *    MCQ_RAND_DIGIT_IDENTITY                1 when mcq_rand_digit is d itself
 *    mcq_rand_radical_inverse(i, b, seed)   the randomized radical inverse (direct
 *                                           formula; the mapped ones name radical_inverse.h's)
 *
 * Adding a randomization: a randomize_<name>.h implementing the hooks of the
 * representations it serves, a registry.RANDOMIZATIONS entry (its define names it), and the
 * pairs in the samplers' randomizations (docs/ARCHITECTURE.md, "Adding a randomization").
 */
#ifndef MCQ_RAND_CONTRACT_H
#define MCQ_RAND_CONTRACT_H
#include "mcq_common.h"

#define MCQ_DIGITS_MAPPED 1
#define MCQ_DIGITS_PERMUTED 2
#define MCQ_DIGITS_NESTED 3

/* A uniform double in [0, 1) with 53 random bits: the parameter of a rotation. */
inline double mcq_rand_uniform53(ulong h) { return (double)(h >> 11) * 0x1p-53; }

/* Digits of base b that still change a double: b^-k > 2^-54 (scipy's count). */
inline uint mcq_halton_digit_count(uint base)
{
    uint count = 0;
    double b2r = 1.0;
    while (b2r > 0x1p-54) { b2r /= (double)base; ++count; }
    return count - 1;
}
#endif
