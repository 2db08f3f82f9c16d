/* metropolis.cl: Metropolis-Hastings chains, one chain per lane; a chain is a trial.
 *
 * A chain is sequential (state k + 1 needs state k), so it cannot be cut into blocks that
 * run side by side the way mcq_estimate's index-based points are; what runs side by side
 * is chains: lane l of work-item g runs the chain of trial trial_first + g * MCQ_W + l,
 * every lane the same steps (the accept/reject is a select, not a branch). Each chain's
 * samples are still summed in blocks of MCQ_BLOCK consecutive samples with Neumaier
 * compensation, block 0 recording its sum at every power of two, into the same
 * partials / prefix layout as mcq_estimate, so the host's fixed block tree
 * (mcqcl/engine.py) gives the whole N ladder from one pass and the numbers are
 * bit-identical whatever the lane width or launch. A launch that records only blocks
 * [block_first, block_first + n_blocks) (a slice) replays the chain from its start to get
 * there: the same states, bit for bit, at the cost of the steps before the slice.
 *
 * Sample k is the state after burn_in + k * thin steps; the thin steps after it are
 * counted in the accepted-moves channel (acceptance rate = accepted / (N thin)).
 *
 * Random numbers: step s of the chain of trial t reads the uniforms of point s of the
 * `random` sampler in dimension MCQ_MH_U for trial t (Philox4x32-10, philox.h), so
 * mcqcl.points("random", ...) gives a NumPy reference the same random numbers.
 *
 * The generated code before this file (mcqcl/catalog/estimators.py, mcqcl/catalog/metropolis.py) defines
 *   MCQ_XD        the state's coordinates x[0 .. MCQ_XD - 1]
 *   MCQ_MH_U      uniforms per step: the proposal's, then u[MCQ_MH_U - 1] for the test
 *   MCQ_MH_PRM    offset in params of the chain's numbers: step, start[MCQ_XD]
 *   mcq_target_(x, prm)                 g, whose chain average is the estimate
 *   mcq_mh_density(x, prm)              the target density pi, unnormalized
 *   mcq_mh_inside(y)                    the domain (pi = 0 outside; not trusted there)
 *   mcq_mh_propose(x, u, step, y, prm)  writes the proposal y, returns q(y | x) up to a
 *                                       factor that cancels (1 for a random walk)
 *   mcq_mh_q(x, prm)                    q at a state (1 for a random walk): the
 *                                       independence sampler's q(x | y) = q(x)
 * The test: accept y iff u pi(x) q(y) < pi(y) q(x) (no division; pi(x) > 0 for every
 * state the chain is in: the start is checked and a move needs pi(y) > u pi(x) >= 0).
 */
#include "mcq_common.h"
#include "philox.h"

#define MCQ_MH_K 2   /* channels: g, and the accepted moves (the acceptance rate) */

/* Evaluations of pi outside [0, DBL_MAX] (negative, infinite or NaN) inside the domain,
 * as 0/1 per lane. */
MCQ_INLINE mcq_real mcq_mh_bad(const mcq_real p, const mcq_mask inside)
{
    const mcq_mask bad = (mcq_mask)(p < 0.0) | (mcq_mask)(p > MCQ_DBL_MAX) |
                         (mcq_mask)(p != p);
    return mcq_select_real((mcq_real)0.0, (mcq_real)1.0, bad & inside);
}

/* One step with the uniforms of stream index s: x, pi(x), q(x) move to the proposal when
 * it is accepted. Returns 1 where accepted, 0 where not; adds bad evaluations to nbad. */
MCQ_INLINE mcq_real mcq_mh_step(const ulong s, const mcq_ulong trial, const ulong seed,
                                const double step, mcq_real *x, mcq_real *px, mcq_real *qx,
                                mcq_real *nbad, __global const double *prm)
{
    mcq_real u[MCQ_MH_U], y[MCQ_XD];
#pragma unroll
    for (uint j = 0; j < MCQ_MH_U; j += 2) {
        mcq_real u0, u1;
        mcq_philox_uniform2_lanes((mcq_ulong)s, j >> 1, trial, seed, &u0, &u1);
        u[j] = u0;
        if (j + 1 < MCQ_MH_U) u[j + 1] = u1;
    }
    const mcq_real qy = mcq_mh_propose(x, u, step, y, prm);
    const mcq_mask inside = mcq_mh_inside(y);
    const mcq_real py = mcq_mh_density(y, prm);
    *nbad += mcq_mh_bad(py, inside);
    const mcq_mask fine = (mcq_mask)(py >= 0.0) & (mcq_mask)(py <= MCQ_DBL_MAX) &
                          (mcq_mask)(qy > 0.0) & (mcq_mask)(qy <= MCQ_DBL_MAX);
    const mcq_mask take = inside & fine &
                          (mcq_mask)(u[MCQ_MH_U - 1] * (*px) * qy < py * (*qx));
#pragma unroll
    for (uint j = 0; j < MCQ_XD; ++j) x[j] = mcq_select_real(x[j], y[j], take);
    *px = mcq_select_real(*px, py, take);
    *qx = mcq_select_real(*qx, qy, take);
    return mcq_select_real((mcq_real)0.0, (mcq_real)1.0, take);
}

MCQ_INLINE void mcq_mh_store(__global double *out, const mcq_real v, const uint lanes_valid,
                             const size_t stride)
{
    double l[MCQ_W];
#if MCQ_W == 1
    l[0] = v;
#else
    MCQ_CAT(vstore, MCQ_W)(v, 0, l);
#endif
    for (uint k = 0; k < lanes_valid; ++k) out[k * stride] = l[k];
}

__kernel void mcq_metropolis(
    const ulong n_total,           /* samples per chain after the burn-in (the pass's N) */
    const ulong burn_in,           /* steps before the first sample */
    const uint thin,               /* steps per sample (1: every state is a sample) */
    const ulong block_first,       /* first block of samples this launch records */
    const uint n_blocks,           /* blocks recorded per chain */
    const uint trial_first,        /* the chain (trial) of lane 0 of work-item 0 */
    const uint trials,             /* chains in this launch */
    const ulong seed,              /* study seed */
    const uint record_trace,       /* 1: write g of every recorded sample to trace */
    __global const double *params, /* g's parameters, then the chain's numbers */
    __global double *partials,     /* [trial][channel][n_blocks][2]: sum, compensation */
    __global double *prefix,       /* [trial][channel][MCQ_LOG2_BLOCK][2]: block 0 at 2^p */
    __global double *trace,        /* [work-item][recorded sample][lane]: g */
    __global double *bad)          /* [trial]: bad evaluations of pi in the steps run */
{
    const uint g = get_global_id(0);
    const uint t0 = g * MCQ_W;                 /* the work-item's first chain */
    if (t0 >= trials) return;
    const uint lanes_valid = trials - t0 < MCQ_W ? trials - t0 : MCQ_W;
    const mcq_ulong trial = (mcq_ulong)(trial_first + t0) + MCQ_LANE_IOTA;
    __global const double *cp = params + MCQ_MH_PRM;
    const double step = cp[0];
    mcq_real x[MCQ_XD];
#pragma unroll
    for (uint j = 0; j < MCQ_XD; ++j) x[j] = (mcq_real)cp[1 + j];
    mcq_real px = mcq_mh_density(x, params);
    mcq_real qx = mcq_mh_q(x, params);
    /* the start must have 0 < pi < inf (the host checks an expression target first) */
    mcq_real nbad = mcq_select_real((mcq_real)0.0, (mcq_real)1.0,
                                    (mcq_mask)(px > 0.0) & (mcq_mask)(px <= MCQ_DBL_MAX));
    nbad = (mcq_real)1.0 - nbad;

    const ulong k_first = block_first << MCQ_LOG2_BLOCK;
    ulong k_end = (block_first + n_blocks) << MCQ_LOG2_BLOCK;
    if (k_end > n_total) k_end = n_total;
    /* the burn-in and, for a slice, the samples before it: the same steps, unrecorded */
    for (ulong s = 0; s < burn_in + k_first * thin; ++s)
        (void)mcq_mh_step(s, trial, seed, step, x, &px, &qx, &nbad, params);

    const size_t span = (size_t)n_blocks << MCQ_LOG2_BLOCK;   /* trace row length */
    __global double *tr = trace + (size_t)g * span * MCQ_W;
    for (uint b = 0; b < n_blocks; ++b) {
        const ulong kb = k_first + ((ulong)b << MCQ_LOG2_BLOCK);
        mcq_real s0 = (mcq_real)0.0, c0 = (mcq_real)0.0;
        mcq_real s1 = (mcq_real)0.0, c1 = (mcq_real)0.0;
        const uint steps = kb >= k_end ? 0u
                         : (k_end - kb < MCQ_BLOCK ? (uint)(k_end - kb) : MCQ_BLOCK);
        for (uint k = 0; k < steps; ++k) {
            const mcq_real gv = mcq_target_(x, params);
            mcq_neumaier_add(&s0, &c0, gv);
            if (record_trace) {
                const size_t at = ((size_t)b << MCQ_LOG2_BLOCK) + k;
#if MCQ_W == 1
                tr[at] = gv;
#else
                MCQ_CAT(vstore, MCQ_W)(gv, at, tr);
#endif
            }
            const ulong s = burn_in + (kb + k) * thin;
            for (uint r = 0; r < thin; ++r)
                mcq_neumaier_add(&s1, &c1, mcq_mh_step(s + r, trial, seed, step, x, &px,
                                                       &qx, &nbad, params));
            const uint count = k + 1;
            if (kb == 0 && count < MCQ_BLOCK && (count & (count - 1)) == 0) {
                const uint p = 31 - clz(count);
                __global double *pre = prefix + ((size_t)t0 * MCQ_MH_K * MCQ_LOG2_BLOCK + p) * 2;
                const size_t stride = (size_t)MCQ_MH_K * MCQ_LOG2_BLOCK * 2;
                const size_t ch = (size_t)MCQ_LOG2_BLOCK * 2;
                mcq_mh_store(pre, s0, lanes_valid, stride);
                mcq_mh_store(pre + 1, c0, lanes_valid, stride);
                mcq_mh_store(pre + ch, s1, lanes_valid, stride);
                mcq_mh_store(pre + ch + 1, c1, lanes_valid, stride);
            }
        }
        __global double *out = partials + (((size_t)t0 * MCQ_MH_K) * n_blocks + b) * 2;
        const size_t stride = (size_t)MCQ_MH_K * n_blocks * 2;
        const size_t ch = (size_t)n_blocks * 2;
        mcq_mh_store(out, s0, lanes_valid, stride);
        mcq_mh_store(out + 1, c0, lanes_valid, stride);
        mcq_mh_store(out + ch, s1, lanes_valid, stride);
        mcq_mh_store(out + ch + 1, c1, lanes_valid, stride);
    }
    mcq_mh_store(bad + t0, nbad, lanes_valid, 1);
}
