/* values.cl: the integrand's value at every index of a range, written out (the one pass
 * that returns values, not sums). mcqcl/integrate.py's cone-of-functions criteria need
 * them: they transform the values (FFT on a lattice, fast Walsh transform on a digital
 * net) on the host. Appended to an estimation program (after estimate.cl, whose
 * mcq_sample_channels it calls), so a value is the one the sums see, bit for bit.
 *
 * Geometry: global size (n_groups, trials). Lane l of work-item g walks run
 * r = min(g * MCQ_W + l, n_runs - 1) (the last work-item's spare lanes repeat the last
 * run; the host drops them): the indices index_first + [r 2^log2_run, (r + 1) 2^log2_run),
 * in order. index_first is a multiple of 2^log2_run and log2_run <= MCQ_LOG2_BLOCK, so
 * every lane takes the same stream steps (Gray-code / radical-inverse steps need aligned
 * runs). Memory: trials x n_groups x MCQ_W x 2^log2_run doubles per launch.
 */
#include "estimate.cl"

__kernel void mcq_values(
    const ulong n_total,           /* the sampler's design size (extensible: unused) */
    const ulong index_first,       /* first index of this launch */
    const uint n_runs,             /* runs of 2^log2_run indices in this launch */
    const uint log2_run,           /* log2 of a lane's run */
    const uint trial_first,        /* first trial of this launch */
    const ulong seed,              /* study seed */
    const ulong strata_k,          /* strata per axis (jittered), else 0 */
    __global const ulong *table,   /* sampler tables */
    __global const double *params, /* integrand parameters */
    __global double *values)       /* [trial][g][k][lane]: f at run g W + lane, offset k */
{
    const uint g = get_global_id(0);
    const uint t = get_global_id(1);
    const uint n_groups = get_global_size(0);
    mcq_ctx ctx;
    ctx.seed = seed;
    ctx.trial = trial_first + t;
    ctx.d = MCQ_D;
    ctx.n = n_total;
    ctx.k = strata_k;
    ctx.table = table;
    ulong first[MCQ_W];
    for (uint l = 0; l < MCQ_W; ++l) {
        const uint r = g * MCQ_W + l < n_runs ? g * MCQ_W + l : n_runs - 1;
        first[l] = index_first + ((ulong)r << log2_run);
    }
#if MCQ_W == 1
    const mcq_ulong i0 = first[0];
#else
    const mcq_ulong i0 = MCQ_CAT(vload, MCQ_W)(0, first);
#endif
    mcq_stream st;
    mcq_stream_begin(&st, i0, &ctx);
    const uint size = 1u << log2_run;
    __global double *out = values + ((size_t)t * n_groups + g) * size * MCQ_W;
    for (uint k = 0; k < size; ++k) {
        mcq_real f[MCQ_K];
        mcq_sample_channels(&st, i0 + k, f, &ctx, params);
#if MCQ_W == 1
        out[k] = f[0];
#else
        MCQ_CAT(vstore, MCQ_W)(f[0], k, out);
#endif
        if (k + 1 < size) mcq_stream_next(&st, k + 1, &ctx);
    }
}
