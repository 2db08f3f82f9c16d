/* philox.h: Philox4x32-10 (Salmon et al., SC'11, "Parallel random numbers: as easy as
 * 1, 2, 3") over lane vectors. Bit-compatible with Random123's philox4x32 with 10 rounds;
 * tests check Random123's known-answer vectors and PyOpenCL's bundled copy. */
#ifndef MCQ_PHILOX_H
#define MCQ_PHILOX_H
#include "mcq_common.h"

typedef struct { mcq_uint v0, v1, v2, v3; } mcq_philox4x32;

inline void mcq_mulhilo32(uint a, mcq_uint b, mcq_uint *hi, mcq_uint *lo)
{
    mcq_ulong p = mcq_convert_ulong(b) * (ulong)a;
    *hi = mcq_convert_uint(p >> 32);
    *lo = mcq_convert_uint(p);
}

inline mcq_philox4x32 mcq_philox4x32_10(mcq_philox4x32 c, uint k0, uint k1)
{
    for (int r = 0; r < 10; ++r) {
        mcq_uint hi0, lo0, hi1, lo1;
        mcq_mulhilo32(0xD2511F53u, c.v0, &hi0, &lo0);
        mcq_mulhilo32(0xCD9E8D57u, c.v2, &hi1, &lo1);
        mcq_philox4x32 o;
        o.v0 = hi1 ^ c.v1 ^ k0;
        o.v1 = lo1;
        o.v2 = hi0 ^ c.v3 ^ k1;
        o.v3 = lo0;
        c = o;
        k0 += 0x9E3779B9u;
        k1 += 0xBB67AE85u;
    }
    return c;
}

/* Two independent uniforms in [0, 1) with 53 random bits each for (index i, dimension
 * pair jp, trial): counter = (i_lo, i_hi, jp, trial), key = seed. */
inline void mcq_philox_uniform2(mcq_ulong i, uint jp, uint trial, ulong seed,
                                mcq_real *u0, mcq_real *u1)
{
    mcq_philox4x32 c;
    c.v0 = mcq_convert_uint(i);
    c.v1 = mcq_convert_uint(i >> 32);
    c.v2 = (mcq_uint)jp;
    c.v3 = (mcq_uint)trial;
    c = mcq_philox4x32_10(c, (uint)seed, (uint)(seed >> 32));
    *u0 = mcq_u64_to_unit(mcq_convert_ulong(c.v0) << 32 | mcq_convert_ulong(c.v1));
    *u1 = mcq_u64_to_unit(mcq_convert_ulong(c.v2) << 32 | mcq_convert_ulong(c.v3));
}

inline mcq_real mcq_philox_uniform(mcq_ulong i, uint j, uint trial, ulong seed)
{
    mcq_real u0, u1;
    mcq_philox_uniform2(i, j >> 1, trial, seed, &u0, &u1);
    return (j & 1) ? u1 : u0;
}
#endif
