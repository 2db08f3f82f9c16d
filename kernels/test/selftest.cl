/* selftest.cl: exposes building blocks for the tests (Philox known-answer vectors,
 * scramblers), so each is checked against its oracle on its own. */
#include "philox.h"
#include "scramble.h"

__kernel void mcq_philox_kat(__global const uint *in, __global uint *out)
{
    const size_t t = get_global_id(0);
    mcq_philox4x32 c;
    c.v0 = in[6 * t + 0]; c.v1 = in[6 * t + 1]; c.v2 = in[6 * t + 2]; c.v3 = in[6 * t + 3];
    c = mcq_philox4x32_10(c, in[6 * t + 4], in[6 * t + 5]);
    out[4 * t + 0] = c.v0; out[4 * t + 1] = c.v1; out[4 * t + 2] = c.v2; out[4 * t + 3] = c.v3;
}

__kernel void mcq_permute_table(const uint l, __global const uint *seeds, __global uint *out)
{
    const size_t i = get_global_id(0);
    const size_t s = get_global_id(1);
    if (i < l) out[s * l + i] = mcq_permute((uint)i, l, seeds[s]);
}

__kernel void mcq_faure_table(const uint width, __global const uint *bases, __global uint *out)
{
    const size_t k = get_global_id(0);
    const size_t r = get_global_id(1);
    const uint b = bases[r];
    out[r * width + k] = k < b ? mcq_faure_perm_scalar((uint)k, b) : 0u;
}
