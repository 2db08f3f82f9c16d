/* philox.h: Philox4x32-10 (Salmon et al., SC'11, "Parallel random numbers: as easy as
 * 1, 2, 3") over lane vectors. Bit-compatible with Random123's philox4x32 with 10 rounds;
 * tests check Random123's known-answer vectors and PyOpenCL's bundled copy. */
#ifndef MCQ_PHILOX_H
#define MCQ_PHILOX_H
#include "mcq_common.h"

typedef struct { mcq_uint v0, v1, v2, v3; } mcq_philox4x32;

/* The rounds on 64-bit lanes of which only the low 32 bits are the counter words: the
 * 32 x 32 -> 64-bit products then need no widening or narrowing (x86: one vpmuludq, which
 * reads only the low halves, so the garbage the XORs leave in the high halves is
 * harmless), and the high half of a product is one shift. */
typedef struct { mcq_ulong v0, v1, v2, v3; } mcq_philox4x32_wide;

MCQ_INLINE mcq_philox4x32_wide mcq_philox4x32_10_wide(mcq_philox4x32_wide c, uint k0, uint k1)
{
    const mcq_ulong lo32 = (mcq_ulong)0xffffffffUL;
    /* unrolled: the calls of a point (independent) then interleave their rounds, whose
     * multiply-shift-XOR chain is latency-bound within one call */
#pragma unroll
    for (int r = 0; r < 10; ++r) {
        const mcq_ulong p0 = (c.v0 & lo32) * (ulong)0xD2511F53u;
        const mcq_ulong p1 = (c.v2 & lo32) * (ulong)0xCD9E8D57u;
        mcq_philox4x32_wide o;
        o.v0 = (p1 >> 32) ^ c.v1 ^ (mcq_ulong)k0;
        o.v1 = p1;
        o.v2 = (p0 >> 32) ^ c.v3 ^ (mcq_ulong)k1;
        o.v3 = p0;
        c = o;
        k0 += 0x9E3779B9u;
        k1 += 0xBB67AE85u;
    }
    return c;
}

MCQ_INLINE mcq_philox4x32 mcq_philox4x32_10(mcq_philox4x32 c, uint k0, uint k1)
{
    mcq_philox4x32_wide w;
    w.v0 = mcq_convert_ulong(c.v0); w.v1 = mcq_convert_ulong(c.v1);
    w.v2 = mcq_convert_ulong(c.v2); w.v3 = mcq_convert_ulong(c.v3);
    w = mcq_philox4x32_10_wide(w, k0, k1);
    c.v0 = mcq_convert_uint(w.v0); c.v1 = mcq_convert_uint(w.v1);
    c.v2 = mcq_convert_uint(w.v2); c.v3 = mcq_convert_uint(w.v3);
    return c;
}

/* Two independent uniforms in [0, 1) with 53 random bits each for (index i, dimension
 * pair jp, trial): counter = (i_lo, i_hi, jp, trial), key = seed. The trial may differ
 * per lane (Metropolis chains, one trial per lane: metropolis.cl); its low 32 bits count. */
MCQ_INLINE void mcq_philox_uniform2_lanes(mcq_ulong i, uint jp, mcq_ulong trial, ulong seed,
                                          mcq_real *u0, mcq_real *u1)
{
    const mcq_ulong lo32 = (mcq_ulong)0xffffffffUL;
    mcq_philox4x32_wide c;
    c.v0 = i;
    c.v1 = i >> 32;
    c.v2 = (mcq_ulong)jp;
    c.v3 = trial;
    c = mcq_philox4x32_10_wide(c, (uint)seed, (uint)(seed >> 32));
    *u0 = mcq_u64_to_unit(c.v0 << 32 | (c.v1 & lo32));
    *u1 = mcq_u64_to_unit(c.v2 << 32 | (c.v3 & lo32));
}

MCQ_INLINE void mcq_philox_uniform2(mcq_ulong i, uint jp, uint trial, ulong seed,
                                mcq_real *u0, mcq_real *u1)
{
    mcq_philox_uniform2_lanes(i, jp, (mcq_ulong)trial, seed, u0, u1);
}

MCQ_INLINE mcq_real mcq_philox_uniform(mcq_ulong i, uint j, uint trial, ulong seed)
{
    mcq_real u0, u1;
    mcq_philox_uniform2(i, j >> 1, trial, seed, &u0, &u1);
    return (j & 1) ? u1 : u0;
}
#endif
