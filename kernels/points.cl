/* points.cl: write points of one sampler to global memory, for mcqcl.points and tests
 * (estimation never does this: see estimate.cl). Built with MCQ_W = 1 and no MCQ_D, so a
 * coordinate comes straight from mcq_sampler_coord(i, j): any d the tables cover.
 * Global size (n, d); out is row-major (n, d). */
#include "mcq_common.h"

__kernel void mcq_points(
    const ulong n,                 /* points to write */
    const uint d,                  /* dimension */
    const ulong start,             /* index of the first point */
    const uint trial,              /* randomization */
    const ulong seed,              /* study seed */
    const ulong set_n,             /* size of the point set (fixed-size designs) */
    const ulong strata_k,          /* strata per axis (jittered), else 0 */
    __global const ulong *table,   /* sampler tables */
    __global double *out)          /* (n, d) points */
{
    const size_t i = get_global_id(0);
    const uint j = (uint)get_global_id(1);
    if (i >= n || j >= d) return;
    mcq_ctx ctx;
    ctx.seed = seed;
    ctx.trial = trial;
    ctx.d = d;
    ctx.n = set_n;
    ctx.k = strata_k;
    ctx.table = table;
    out[i * d + j] = mcq_sampler_coord((ulong)(start + i), j, &ctx);
}
