/* scramble.h: hash-based randomizations of digits, each a tiny function of one value.
 *
 * - mcq_owen_scramble_unit: Owen's nested uniform scrambling of base-2 digits as a hash
 *   on the bit-reversed value (Laine & Karras 2011; Burley 2020, "Practical Hash-based
 *   Owen Scrambling", JCGT 9(4)), with N. Vegdahl's improved constants (2021).
 *   Bit k of the result depends only on digits 1..k of the input, so every
 *   elementary-interval property of a (t,m,s)-net survives.
 * - mcq_permute: a random permutation of [0, l) chosen by p, evaluated at i, by cycle
 *   walking a hash (Kensler 2013, "Correlated Multi-Jittered Sampling", Pixar TM 13-01).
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

/* mcq_permute for one value (the same permutation as the lane version). */
inline uint mcq_permute_scalar(uint i, uint l, uint p)
{
    const uint w = mcq_permute_mask(l);
    uint y = i;
    /* Cycle walking: a hash that lands outside [0, l) hashes again. */
    do {
        MCQ_KENSLER_ROUND(y, p, w)
    } while (y >= l);
    return (y + p) % l;
}

MCQ_INLINE mcq_uint mcq_permute(mcq_uint i, uint l, uint p)
{
#if MCQ_W == 1
    return mcq_permute_scalar(i, l, p);
#else
    const uint w = mcq_permute_mask(l);
    mcq_uint x = i;
    mcq_uint result = (mcq_uint)0;
    MCQ_CAT(int, MCQ_W) done = (MCQ_CAT(int, MCQ_W))0;
    /* Cycle walking: lanes whose hash lands outside [0, l) hash again. */
    for (;;) {
        mcq_uint y = x;
        MCQ_KENSLER_ROUND(y, p, w)
        MCQ_CAT(int, MCQ_W) ok = (y < (mcq_uint)l) & ~done;
        result = select(result, y, MCQ_CAT(as_uint, MCQ_W)(ok));
        done |= ok;
        if (all(done != 0)) break;
        x = y;
    }
    return (result + p) % l;
#endif
}
#endif
