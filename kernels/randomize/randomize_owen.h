/* randomize_owen.h: hash-based nested (Owen) scrambling per trial and dimension. The
 * contract: randomize.h.
 *  - digital (sobol, seed tag 2): nested uniform scrambling of the base-2 digits,
 *    mcq_owen_scramble_unit of scramble.h (Laine-Karras / Burley).
 *  - digits (halton, hammersley, seed tag 6): nested scrambling in base b: digit k is
 *    permuted by a random affine permutation d -> a d + c mod b drawn from a hash of
 *    (seed, trial, dimension) chained over the digits above it, so it depends on the
 *    whole prefix (mcq_owen_digit: these permutations have the pairwise uniformity on
 *    which the mean and variance of Owen's nested uniform scrambling rest). Digits
 *    1..K_b, b^K_b >= 2^32, are scrambled so; below them the point gets a uniform tail
 *    hashed from the prefix and the index's higher digits. For indices below b^K_b this
 *    is exact nested scrambling (the tails of distinct prefixes are independent uniforms,
 *    which is what the deeper permuted digits are); beyond, the first K_b digits stay
 *    nested. Base 2 uses the Laine-Karras hash on the 64 bit-reversed digits, the same
 *    scrambler as Sobol's owen.
 */
#ifndef MCQ_RAND_HEADER_OWEN_H
#define MCQ_RAND_HEADER_OWEN_H
#include "randomize.h"
#include "scramble.h"

#define MCQ_RAND_RANDOM 1

/* unit: the digits are the randomization */
inline double mcq_rand_unit_key(const mcq_ctx *ctx, uint j, uint tag) { return 0.0; }
MCQ_INLINE mcq_real mcq_rand_unit(mcq_real x, double key) { return x; }

/* ---- digital ---------------------------------------------------------------------- */
#define MCQ_RAND_DIGITAL_NESTED 1
inline ulong mcq_rand_digital_seed(const mcq_ctx *ctx, uint j) { return mcq_hash4(ctx->seed, ctx->trial, j, 2u); }

MCQ_INLINE mcq_real mcq_rand_digital_unit(mcq_ulong x, uint j, const mcq_ctx *ctx)
{
    const mcq_uint hi = mcq_convert_uint(x >> 32);
    return mcq_owen_scramble_unit(hi, mcq_reverse_bits32(hi),
                                  mcq_reverse_bits32(mcq_convert_uint(x)),
                                  mcq_rand_digital_seed(ctx, j));
}

/* ---- digits ----------------------------------------------------------------------- */
#define MCQ_RAND_DIGITS MCQ_DIGITS_NESTED
#define MCQ_RAND_DIGIT_IDENTITY 0
inline ulong mcq_rand_digits_seed(const mcq_ctx *ctx, uint j) { return mcq_hash4(ctx->seed, ctx->trial, j, 6u); }

/* The prefix hash: h_{k+1} = hash32(h_k ^ (d_k MUL + ADD)). */
#define MCQ_OWEN_HASH_MUL 0x9e3779b9u
#define MCQ_OWEN_HASH_ADD 0x632be5abu

/* Digits of base b that owen scrambles by nested permutations: the fewest K with
 * b^K >= 2^32 (an integer loop, which folds to a constant for a constant base). */
inline uint mcq_owen_digit_count(uint base)
{
    uint k = 0;
    for (ulong p = 1; p < (1UL << 32); p *= base) ++k;
    return k;
}

/* One nested-scrambled digit: r -> (a r + c) mod b, a random affine permutation of Z_b
 * (b prime: a in 1..b-1, c in 0..b-1) drawn from the prefix hash h: c = h mod b,
 * a = 1 + (h / b) mod (b - 1). pi(r) is uniform for every r (c is), and for r != r' the
 * pair (pi(r), pi(r')) is uniform over distinct pairs (the affine group is sharply
 * 2-transitive): the properties Owen's mean and variance of nested uniform scrambling
 * rest on, at a few integer operations per digit and no cycle walking.
 * For lanes and for one value, one body. For b <= 32 the last reduction needs no
 * division: a r + c <= b (b - 1) < b 2^(s+1), 2^s <= b - 1 < 2^(s+1), so subtracting
 * b 2^s, ..., b 2 and b where they fit leaves it below b (x - y wraps to a larger number
 * where it does not fit, and the minimum keeps x); from 65536 on, a r + c needs 64 bits. */
#define MCQ_OWEN_DIGIT_BODY(T, TL, to_long, to_uint, r, h, b)                   \
    const T hq = h / b;                                                         \
    const T c = h - hq * b;                                                     \
    const T a = (T)1u + hq % (b - 1u);                                          \
    if (b >= 65536u) return to_uint((to_long(a) * to_long(r) + to_long(c)) % (ulong)b); \
    T x = a * r + c;                                                            \
    if (b > 32u) return x % b;                                                  \
    _Pragma("unroll")                                                           \
    for (int sh = 4; sh >= 0; --sh) {                                           \
        if (((b - 1u) >> sh) == 0u) continue;                                   \
        const T y = x - (T)(b << sh);                                           \
        x = y < x ? y : x;                                                      \
    }                                                                           \
    return x;

#define mcq_owen_to_ulong_scalar(x) ((ulong)(x))
#define mcq_owen_to_uint_scalar(x) ((uint)(x))
MCQ_INLINE mcq_uint mcq_owen_digit(mcq_uint r, mcq_uint h, uint b)
{
    MCQ_OWEN_DIGIT_BODY(mcq_uint, mcq_ulong, mcq_convert_ulong, mcq_convert_uint, r, h, b)
}
inline uint mcq_owen_digit_scalar(uint r, uint h, uint b)
{
    MCQ_OWEN_DIGIT_BODY(uint, ulong, mcq_owen_to_ulong_scalar, mcq_owen_to_uint_scalar, r, h, b)
}

#pragma OPENCL FP_CONTRACT OFF
/* The direct formula. The permutation of digit k is drawn from h_k: h_0 from the
 * dimension's seed and h_{k+1} = hash(h_k, d_k), a hash of the prefix d_0 .. d_k-1.
 * The digits come from the 32-bit quotient loop while every lane's index is below 2^32,
 * else from 64-bit arithmetic (the same digits). */
MCQ_INLINE mcq_real mcq_owen_radical_inverse(mcq_ulong i, uint base, ulong seed)
{
    if (base == 2) {
        /* The digits of the van der Corput value are the index's bits reversed: the top
         * 32 of them are i's low word reversed (so their reversal is the low word). */
        const mcq_uint lo = mcq_convert_uint(i), hi = mcq_convert_uint(i >> 32);
        return mcq_owen_scramble_unit(mcq_reverse_bits32(lo), lo, hi, seed);
    }
    const uint count = mcq_owen_digit_count(base);
    mcq_uint h = (mcq_uint)(uint)seed;
    mcq_real x = (mcq_real)0.0;
    double b2r = 1.0 / (double)base;
    mcq_uint high_lo, high_hi;   /* i / b^count, the digits left over */
    if (!mcq_any_mask((i >> 32) != (mcq_ulong)0)) {
        mcq_uint q = mcq_convert_uint(i);
        uint k = 0;
        for (; k < count && mcq_any_uint_mask(q != (mcq_uint)0); ++k) {
            const mcq_uint r = q % base;
            q /= base;
            x += mcq_convert_real_uint(mcq_owen_digit(r, h, base)) * b2r;
            b2r /= (double)base;
            h = mcq_hash32(h ^ (r * (mcq_uint)MCQ_OWEN_HASH_MUL + (mcq_uint)MCQ_OWEN_HASH_ADD));
        }
        /* The zero digits above every lane's index, the same numbers more cheaply:
         * pi(0) = c = h mod b. */
        for (; k < count; ++k) {
            x += mcq_convert_real_uint(h % base) * b2r;
            b2r /= (double)base;
            h = mcq_hash32(h ^ (mcq_uint)MCQ_OWEN_HASH_ADD);
        }
        high_lo = q;
        high_hi = (mcq_uint)0;
    } else {
        mcq_ulong q = i;
        for (uint k = 0; k < count; ++k) {
            const mcq_uint r = mcq_convert_uint(q % (ulong)base);
            q /= (ulong)base;
            x += mcq_convert_real_uint(mcq_owen_digit(r, h, base)) * b2r;
            b2r /= (double)base;
            h = mcq_hash32(h ^ (r * (mcq_uint)MCQ_OWEN_HASH_MUL + (mcq_uint)MCQ_OWEN_HASH_ADD));
        }
        high_lo = mcq_convert_uint(q);
        high_hi = mcq_convert_uint(q >> 32);
    }
    /* The tail: a uniform in [0, b^-count) from the prefix hash and the higher digits. */
    const mcq_uint t_hi = mcq_hash32(h ^ mcq_hash32(high_lo ^ (mcq_uint)(uint)(seed >> 32)) ^
                                     mcq_hash32(high_hi + (mcq_uint)0x85ebca6bu));
    const mcq_uint t_lo = mcq_hash32(t_hi ^ (mcq_uint)0x27d4eb2fu);
    x += mcq_u32x2_to_unit(t_hi, t_lo) * (b2r * (double)base);
    return mcq_clamp_unit(x);
}
#pragma OPENCL FP_CONTRACT ON
#define mcq_rand_radical_inverse(i, b, seed) mcq_owen_radical_inverse((i), (b), (seed))
#endif
