/* scramble.h: hash-based randomizations of digits, each a tiny function of one value.
 *
 * - mcq_owen_scramble_unit: Owen's nested uniform scrambling of base-2 digits as a hash
 *   on the bit-reversed value (Laine & Karras 2011; Burley 2020, "Practical Hash-based
 *   Owen Scrambling", JCGT 9(4)), with N. Vegdahl's improved constants (2021).
 *   Bit k of the result depends only on digits 1..k of the input, so every
 *   elementary-interval property of a (t,m,s)-net survives.
 * - mcq_permute: a random permutation of [0, l) chosen by p, evaluated at i, by cycle
 *   walking a hash (Kensler 2013, "Correlated Multi-Jittered Sampling", Pixar TM 13-01);
 *   mcq_perm_of / mcq_permute_by split it so a stream prepares a permutation once.
 * - mcq_faure_perm: Faure's (1992) deterministic permutations of the digits of base b.
 */
#ifndef MCQ_SCRAMBLE_H
#define MCQ_SCRAMBLE_H
#include "mcq_common.h"

/* The Laine-Karras style hash on bit-reversed digits (bit k of x is digit k + 1): bit k
 * of the result depends only on bits 0..k. The seed may differ per lane. */
MCQ_INLINE mcq_uint mcq_lk_permutation(mcq_uint x, mcq_uint seed)
{
    x ^= x * 0x3d20adeau;
    x += seed;
    x *= (seed >> 16) | 1u;
    x ^= x * 0x05526c56u;
    x ^= x * 0x53a22864u;
    return x;
}

/* Owen scrambling of a 64-digit binary fraction, returned as mcq_u64_to_unit of the
 * scrambled fraction: the top 32 digits by the hash above, the lower 32 digits by a second
 * scramble seeded by a hash of the top 32 original digits, so each digit's flip depends on
 * all digits above it (nested). For indices below 2^32 the Sobol digits below 32 are zero
 * and this is exact nested uniform scrambling to 64 digits.
 * The digits come as hi (the top 32) and both halves bit-reversed, rhi and rlo: the hash
 * works on reversed digits, and a Gray-code stream keeps them reversed, updated by XOR. */
MCQ_INLINE mcq_real mcq_owen_scramble_unit(mcq_uint hi, mcq_uint rhi, mcq_uint rlo, ulong seed)
{
    const mcq_uint hi_s = mcq_reverse_bits32(mcq_lk_permutation(rhi, (mcq_uint)(uint)seed));
    /* The low half's seed varies per lane. */
    const mcq_uint lo_seed = mcq_hash32(hi ^ (mcq_uint)(uint)(seed >> 32));
    const mcq_uint lo_s = mcq_reverse_bits32(mcq_lk_permutation(rlo, lo_seed));
    return mcq_u32x2_to_unit(hi_s, lo_s);
}

/* One round of Kensler's hash of y for permutation seed p on the bit mask w >= l - 1;
 * y may be lanes or a scalar. */
#define MCQ_KENSLER_ROUND(y, p, w)                                                    \
    y ^= p; y *= 0xe170893du; y ^= p >> 16; y ^= (y & w) >> 4;                        \
    y ^= p >> 8; y *= 0x0929eb3fu; y ^= p >> 23; y ^= (y & w) >> 1;                   \
    y *= 1u | p >> 27; y *= 0x6935fa69u; y ^= (y & w) >> 11; y *= 0x74dcb303u;        \
    y ^= (y & w) >> 2; y *= 0x9e501cc3u; y ^= (y & w) >> 2; y *= 0xc860a3dfu;         \
    y &= w; y ^= y >> 5;

inline uint mcq_permute_mask(uint l)
{
    uint w = l - 1;
    w |= w >> 1; w |= w >> 2; w |= w >> 4; w |= w >> 8; w |= w >> 16;
    return w;
}

/* A permutation of [0, l) chosen by p, with what its evaluation needs: the bit mask
 * w >= l - 1 and p mod l. The last step of Kensler's permute, (y + p) mod l, is taken as
 * y + (p mod l) folded once: the same value whenever y + p does not wrap around 2^32
 * (where the unsigned sum of the paper's code stops being a bijection), and no division
 * per lane. A stream builds its permutations once (mcq_perm_of divides). */
typedef struct { uint l, w, p, pm; } mcq_perm;

inline mcq_perm mcq_perm_of(uint l, uint p)
{
    mcq_perm q;
    q.l = l;
    q.w = mcq_permute_mask(l);
    q.p = p;
    q.pm = p % l;
    return q;
}

/* The last step: (y + p) mod l as y + (p mod l) folded once (see mcq_perm). */
#define MCQ_PERMUTE_FOLD(T, y, q) ((y) >= (T)((q)->l - (q)->pm) ? (y) - (T)((q)->l - (q)->pm) : (y) + (T)((q)->pm))

/* Cycle walking: a hash that lands outside [0, l) hashes again. The input must lie in
 * [0, l): from outside, the walk need not come back. One value: */
MCQ_INLINE uint mcq_permute_by_scalar(uint i, const mcq_perm *q)
{
    const uint p = q->p, w = q->w, l = q->l;
    uint y = i;
    do {
        MCQ_KENSLER_ROUND(y, p, w)
    } while (y >= l);
    return MCQ_PERMUTE_FOLD(uint, y, q);
}

/* Over lanes: until every lane has landed (a landed lane keeps its value while the
 * others walk on); one lane is the scalar walk. */
MCQ_INLINE mcq_uint mcq_permute_by(mcq_uint i, const mcq_perm *q)
{
#if MCQ_W == 1
    return mcq_permute_by_scalar(i, q);
#else
    const uint p = q->p, w = q->w, l = q->l;
    mcq_uint y = i;
    mcq_uint result = (mcq_uint)0;
    mcq_uint_mask done = (mcq_uint_mask)0;
    for (;;) {
        MCQ_KENSLER_ROUND(y, p, w)
        const mcq_uint_mask ok = (y < (mcq_uint)l) & ~done;
        result = ok ? y : result;
        done |= ok;
        if (mcq_all_uint_mask(done)) break;
    }
    return MCQ_PERMUTE_FOLD(mcq_uint, result, q);
#endif
}

/* A random permutation of [0, l) chosen by p (the same in every lane), evaluated at i:
 * for lanes and for one value. */
MCQ_INLINE mcq_uint mcq_permute(mcq_uint i, uint l, uint p)
{
    const mcq_perm q = mcq_perm_of(l, p);
    return mcq_permute_by(i, &q);
}

inline uint mcq_permute_scalar(uint i, uint l, uint p)
{
    const mcq_perm q = mcq_perm_of(l, p);
    return mcq_permute_by_scalar(i, &q);
}

/* ---- Faure's permutations ---------------------------------------------------------
 * sigma_b of [0, b) (H. Faure, "Good permutations for extreme discrepancy", J. Number
 * Theory 42 (1992) 47-56): sigma_1 = (0); for even b = 2c, sigma_b(k) = 2 sigma_c(k mod c)
 * + [k >= c]; for odd b = 2c + 1, sigma_b(c) = c and, for k != c, with v = sigma_2c(k -
 * [k > c]), sigma_b(k) = v + [v >= c]. sigma_b(0) = 0, so a scrambled radical inverse
 * stays a finite sum. The sizes b, b - 1 or b / 2, ... down to 1 depend on b only, so
 * every lane walks the same levels: down, recording the bits of the even levels and the
 * first (topmost) odd level that hits its middle; then up. Deterministic: the same for
 * every trial. */
#define MCQ_FAURE_MAX_LEVELS 66
#define MCQ_FAURE_BODY(T)                                                               \
    uint size[MCQ_FAURE_MAX_LEVELS];                                                   \
    uint levels = 0, evens = 0, s = b;                                                  \
    T bits = (T)0, hit = (T)MCQ_FAURE_MAX_LEVELS;                                      \
    while (s > 1) {                                                                     \
        size[levels] = s;                                                               \
        const uint c = s >> 1;                                                          \
        if (s & 1u) {                                                                   \
            hit = (k == (T)c && hit == (T)MCQ_FAURE_MAX_LEVELS) ? (T)levels : hit;      \
            k = (k > (T)c) ? k - (T)1 : k;                                              \
            s -= 1;                                                                     \
        } else {                                                                        \
            const T upper = (k >= (T)c) ? (T)1 : (T)0;                                  \
            bits |= upper << evens;                                                     \
            k -= upper * (T)c;                                                          \
            ++evens;                                                                    \
            s = c;                                                                      \
        }                                                                               \
        ++levels;                                                                       \
    }                                                                                   \
    T v = (T)0;                                                                         \
    while (levels-- > 0) {                                                              \
        const uint c = size[levels] >> 1;                                               \
        if (size[levels] & 1u) {                                                        \
            const T up = v + ((v >= (T)c) ? (T)1 : (T)0);                               \
            v = (hit == (T)levels) ? (T)c : up;                                         \
        } else {                                                                        \
            --evens;                                                                    \
            v = (v << 1) | ((bits >> evens) & (T)1);                                    \
        }                                                                               \
    }                                                                                   \
    return v;

inline uint mcq_faure_perm_scalar(uint k, uint b) { MCQ_FAURE_BODY(uint) }
MCQ_INLINE mcq_uint mcq_faure_perm(mcq_uint k, uint b) { MCQ_FAURE_BODY(mcq_uint) }
#endif
