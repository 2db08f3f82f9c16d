/* scramble.h: hash-based randomizations of digits, each a tiny function of one value.
 *
 * - mcq_nested_uniform_scramble32: Owen's nested uniform scrambling of 32 base-2 digits
 *   as a hash on the bit-reversed value (Laine & Karras 2011; Burley 2020, "Practical
 *   Hash-based Owen Scrambling", JCGT 9(4)), with N. Vegdahl's improved constants (2021).
 *   Bit k of the result depends only on digits 1..k of the input, so every
 *   elementary-interval property of a (t,m,s)-net survives.
 * - mcq_permute: a random permutation of [0, l) chosen by p, evaluated at i, by cycle
 *   walking a hash (Kensler 2013, "Correlated Multi-Jittered Sampling", Pixar TM 13-01).
 */
#ifndef MCQ_SCRAMBLE_H
#define MCQ_SCRAMBLE_H
#include "mcq_common.h"

inline mcq_uint mcq_lk_permutation(mcq_uint x, uint seed)
{
    x ^= x * 0x3d20adeau;
    x += seed;
    x *= (seed >> 16) | 1u;
    x ^= x * 0x05526c56u;
    x ^= x * 0x53a22864u;
    return x;
}

inline mcq_uint mcq_nested_uniform_scramble32(mcq_uint x, uint seed)
{
    return mcq_reverse_bits32(mcq_lk_permutation(mcq_reverse_bits32(x), seed));
}

/* Owen scrambling of a 64-digit binary fraction: the top 32 digits by the hash above,
 * the lower 32 digits by a second scramble seeded by a hash of the top 32 original
 * digits, so each digit's flip depends on all digits above it (nested). For indices
 * below 2^32 the Sobol digits below 32 are zero and this is exact nested uniform
 * scrambling to 64 digits. */
inline mcq_ulong mcq_owen_scramble64(mcq_ulong v, ulong seed)
{
    mcq_uint hi = mcq_convert_uint(v >> 32);
    mcq_uint lo = mcq_convert_uint(v);
    mcq_uint hi_s = mcq_nested_uniform_scramble32(hi, (uint)seed);
    /* The low half's seed varies per lane, so scramble with a lane-wise seed. */
    mcq_uint lo_seed = mcq_hash32(hi ^ (mcq_uint)(uint)(seed >> 32));
    mcq_uint r = mcq_reverse_bits32(lo);
    r ^= r * 0x3d20adeau;
    r += lo_seed;
    r *= (lo_seed >> 16) | 1u;
    r ^= r * 0x05526c56u;
    r ^= r * 0x53a22864u;
    mcq_uint lo_s = mcq_reverse_bits32(r);
    return mcq_convert_ulong(hi_s) << 32 | mcq_convert_ulong(lo_s);
}

inline mcq_uint mcq_permute(mcq_uint i, uint l, uint p)
{
    uint w = l - 1;
    w |= w >> 1; w |= w >> 2; w |= w >> 4; w |= w >> 8; w |= w >> 16;
    mcq_uint x = i;
    mcq_uint result = (mcq_uint)0;
#if MCQ_W > 1
    MCQ_CAT(int, MCQ_W) done = (MCQ_CAT(int, MCQ_W))0;
#endif
    /* Cycle walking: lanes whose hash lands outside [0, l) hash again. */
    for (;;) {
        mcq_uint y = x;
        y ^= p; y *= 0xe170893du; y ^= p >> 16; y ^= (y & w) >> 4;
        y ^= p >> 8; y *= 0x0929eb3fu; y ^= p >> 23; y ^= (y & w) >> 1;
        y *= 1u | p >> 27; y *= 0x6935fa69u; y ^= (y & w) >> 11; y *= 0x74dcb303u;
        y ^= (y & w) >> 2; y *= 0x9e501cc3u; y ^= (y & w) >> 2; y *= 0xc860a3dfu;
        y &= w; y ^= y >> 5;
#if MCQ_W == 1
        if (y < l) { result = y; break; }
#else
        MCQ_CAT(int, MCQ_W) ok = (y < (mcq_uint)l) & ~done;
        result = select(result, y, MCQ_CAT(as_uint, MCQ_W)(ok));
        done |= ok;
        if (all(done != 0)) break;
#endif
        x = y;
    }
    return (result + p) % l;
}
#endif
