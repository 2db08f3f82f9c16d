/* stratify.h: stratified coordinates of fixed-size designs built from hash permutations
 * (Latin hypercube, correlated multi-jittered): no permutation tables are stored.
 *
 * - mcq_strata_point(f, ...): a jittered point of stratum f of n equal strata of [0, 1).
 * - mcq_nrooks_coord(i, ...): point i's coordinate in an N-rooks (Latin hypercube)
 *   dimension: stratum pi(i) of N, pi a Kensler permutation (scramble.h), one jitter.
 * - mcq_cmj_pair(i, ...): Kensler's correlated multi-jittered 2-D pattern (A. Kensler,
 *   "Correlated Multi-Jittered Sampling", Pixar Technical Memo 13-01, 2013, listing of
 *   cmj() with the sample-index shuffle), on an m x n grid with m n = N exactly.
 * Indices are 32-bit: the designs hold at most 2^32 - 1 (CMJ: 2^31) points.
 */
#ifndef MCQ_STRATIFY_H
#define MCQ_STRATIFY_H
#include "mcq_common.h"
#include "scramble.h"

/* n equal strata, n <= 2^b. A point of stratum f is (f S + v) / (n S) with S = 2^(51-b)
 * and v an odd integer in [1, S) from the jitter hash: f S + v < 2^51 is exact, and it is
 * multiplied by the rounded 1 / (n S) (two roundings, relative error < 2^-52). The point
 * stays more than 2^(b-52) / n inside its stratum, so floor(x n) = f holds in floating
 * point too (an oracle can count strata exactly). The jitter is uniform on S / 2 odd
 * grid points, 2^(50-b) >= 2^18 of them. */
typedef struct {
    uint n;
    uint b;
    double scale;      /* S */
    double inv_denom;  /* 1 / (n S) */
} mcq_strata;

inline mcq_strata mcq_strata_of(uint n)
{
    mcq_strata st;
    st.n = n;
    st.b = n > 1 ? 32u - (uint)__builtin_clz(n - 1u) : 0u;
    st.scale = (double)(1UL << (51u - st.b));
    st.inv_denom = 1.0 / ((double)n * st.scale);
    return st;
}

/* Two 32-bit jitter words for index i under a 64-bit key: keyed rounds of mcq_hash32
 * (a bijection of i for a fixed key); mcq_jitter_hi is the first alone. */
MCQ_INLINE mcq_uint mcq_jitter_hi(mcq_uint i, ulong key)
{
    return mcq_hash32(mcq_hash32(i ^ (mcq_uint)(uint)key) + (mcq_uint)(uint)(key >> 32));
}

MCQ_INLINE void mcq_jitter_bits(mcq_uint i, ulong key, mcq_uint *hi, mcq_uint *lo)
{
    *hi = mcq_jitter_hi(i, key);
    *lo = mcq_hash32(*hi ^ (mcq_uint)0x9e3779b9u);
}

/* mcq_strata_point from the jitter's first word hi = mcq_jitter_hi(i, key) (the second
 * word, a hash of it, is made here where b < 19 needs it). */
MCQ_INLINE mcq_real mcq_strata_point_hi(mcq_uint f, const mcq_strata *st, mcq_uint hi)
{
    /* v = the top 51 - b bits of hi:lo, made odd. */
    mcq_real v;
    if (st->b >= 19u) {
        v = mcq_convert_real_uint((hi >> (st->b - 19u)) | (mcq_uint)1u);
    } else {
        const mcq_uint lo = mcq_hash32(hi ^ (mcq_uint)0x9e3779b9u);  /* as mcq_jitter_bits */
        v = mcq_convert_real_uint(hi) * (double)(1u << (19u - st->b)) +
            mcq_convert_real_uint((lo >> (13u + st->b)) | (mcq_uint)1u);
    }
    return (mcq_convert_real_uint(f) * st->scale + v) * st->inv_denom;
}

MCQ_INLINE mcq_real mcq_strata_point(mcq_uint f, const mcq_strata *st, mcq_uint i, ulong key)
{
    return mcq_strata_point_hi(f, st, mcq_jitter_hi(i, key));
}

/* A lane's index as the permutations take it. The estimator's last block runs lanes past
 * the design's N (their samples are masked out): they are mapped to 0, since cycle walking
 * from outside [0, N) need not come back into it. */
MCQ_INLINE mcq_uint mcq_design_index(mcq_ulong i, const mcq_ctx *ctx)
{
    return mcq_convert_uint((i < (mcq_ulong)ctx->n) ? i : (mcq_ulong)0);
}

/* The randomization of N-rooks dimension j of a trial. */
inline uint mcq_lhs_perm_seed(const mcq_ctx *ctx, uint j) { return (uint)mcq_hash4(ctx->seed, ctx->trial, j, 7u); }
inline ulong mcq_lhs_jitter_key(const mcq_ctx *ctx, uint j) { return mcq_hash4(ctx->seed, ctx->trial, j, 8u); }

/* Coordinate of point i in an N-rooks dimension: stratum perm(i) of N. */
MCQ_INLINE mcq_real mcq_nrooks_coord(mcq_uint i, const mcq_strata *st, const mcq_perm *perm,
                                     ulong jitter_key)
{
    return mcq_strata_point(mcq_permute_by(i, perm), st, i, jitter_key);
}

/* Kensler's permutation (mcq_permute_by) in two parts, so that a point's dimensions can
 * take their first rounds side by side: a round is a chain of dependent multiplies, and a
 * cycle-walking loop per dimension runs the chains one after another (measured: the
 * latin hypercube at d = 8 was latency-bound by them). mcq_permute_first is the first
 * round; mcq_permute_rest walks on from it (only where some lane left [0, l)) and gives
 * mcq_permute_by(i, q) bit for bit. */
MCQ_INLINE mcq_uint mcq_permute_first(mcq_uint i, const mcq_perm *q)
{
    const uint p = q->p, w = q->w;
    mcq_uint y = i;
    MCQ_KENSLER_ROUND(y, p, w)
    return y;
}

MCQ_INLINE mcq_uint mcq_permute_rest(mcq_uint y, const mcq_perm *q)
{
    const uint p = q->p, w = q->w, l = q->l;
    /* l a power of two: w = l - 1 and the first round (which ends y &= w) has landed */
    if (w + 1u == l) return y >= (mcq_uint)(l - q->pm) ? y - (l - q->pm) : y + q->pm;
#if MCQ_W == 1
    while (y >= l) {
        MCQ_KENSLER_ROUND(y, p, w)
    }
#else
    mcq_uint_mask done = (y < (mcq_uint)l);
    mcq_uint result = done ? y : (mcq_uint)0;
    while (!mcq_all_uint_mask(done)) {
        MCQ_KENSLER_ROUND(y, p, w)
        const mcq_uint_mask ok = (y < (mcq_uint)l) & ~done;
        result = ok ? y : result;
        done |= ok;
    }
    y = result;
#endif
    return y >= (mcq_uint)(l - q->pm) ? y - (l - q->pm) : y + q->pm;
}

/* N-rooks dimension j of a trial, prepared. */
typedef struct { mcq_perm perm; ulong jitter_key; } mcq_nrooks_dim;

inline mcq_nrooks_dim mcq_nrooks_dim_of(const mcq_ctx *ctx, uint j)
{
    mcq_nrooks_dim r;
    r.perm = mcq_perm_of((uint)ctx->n, mcq_lhs_perm_seed(ctx, j));
    r.jitter_key = mcq_lhs_jitter_key(ctx, j);
    return r;
}

/* ---- correlated multi-jittered pairs ----------------------------------------------- */
/* One pattern: N = m n samples, m columns (x) by n rows (y); seeds from its hash. */
typedef struct {
    mcq_strata st;      /* the N fine strata of each axis */
    uint m, n;
    double inv_m;       /* 1 / m, for the lane-wise division below */
} mcq_cmj_grid;

typedef struct {
    mcq_perm index, x, y;        /* permutations: sample order, columns, rows */
    ulong key_x, key_y;          /* jitter keys */
} mcq_cmj_seeds;

inline mcq_cmj_grid mcq_cmj_grid_of(uint big_n, uint m)
{
    mcq_cmj_grid g;
    g.st = mcq_strata_of(big_n);
    g.m = m;
    g.n = big_n / m;
    g.inv_m = 1.0 / (double)m;
    return g;
}

/* q = s / m and s mod m over lanes without an integer division per lane: a quotient
 * from the double reciprocal (off by at most one for s < 2^31), then corrected. */
MCQ_INLINE mcq_uint mcq_divmod(mcq_uint s, uint m, double inv_m, mcq_uint *rem)
{
    mcq_uint q = mcq_convert_uint(mcq_convert_real_uint(s) * inv_m);
    q = (q * m > s) ? q - (mcq_uint)1u : q;
    mcq_uint r = s - q * m;
    q = (r >= (mcq_uint)m) ? q + (mcq_uint)1u : q;
    r = (r >= (mcq_uint)m) ? r - m : r;
    *rem = r;
    return q;
}

/* Kensler's cmj(): sample s = pi(i) has column c = s mod m and row r = s / m;
 * x = (sx + (sy + jx) / n) / m with sx = pi_x(c), sy = pi_y(r), and y = (s + jy) / N,
 * i.e. fine x stratum sx n + sy and fine y stratum s of N: one sample per jitter cell
 * (column sx, row r) and per fine stratum of each axis. Over the randomization (c, r,
 * sx, sy) is uniform, so each sample is uniform on the square (unbiased estimates). */
MCQ_INLINE void mcq_cmj_pair(mcq_uint i, const mcq_cmj_grid *g, const mcq_cmj_seeds *p,
                             mcq_real *x, mcq_real *y)
{
    const mcq_uint s = mcq_permute_by(i, &p->index);
    mcq_uint c;
    const mcq_uint r = mcq_divmod(s, g->m, g->inv_m, &c);
    const mcq_uint sx = mcq_permute_by(c, &p->x);
    const mcq_uint sy = mcq_permute_by(r, &p->y);
    *x = mcq_strata_point(sx * g->n + sy, &g->st, s, p->key_x);
    *y = mcq_strata_point(s, &g->st, s, p->key_y);
}
#endif
