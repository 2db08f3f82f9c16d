/* discrepancy.cl: the O(n^2 d) pair sums of the L2-type discrepancies (L2-star,
 * centered, wrap-around, mixture), S2 = sum_i sum_j prod_k f(x_ik, x_jk).
 *
 * A work-item owns MCQ_W consecutive rows i (one per lane) and walks every column j in
 * order, so each row's sum has a fixed order whatever the launch geometry; it writes the
 * row's Neumaier sum and compensation, and the host (mcqcl/quality.py) reduces those
 * exactly (math.fsum). The single sums S1 and the closing formula are the host's too.
 * Points arrive transposed, coordinate k of row i at xt[k * n_pad + i], so a lane block
 * is one aligned vector load; rows n .. n_pad - 1 are padding, computed and ignored.
 */
#ifndef MCQ_W
#define MCQ_W 8
#endif
#include "mcq_common.h"

#if MCQ_W == 1
#define MCQ_LOAD_ROWS(p) (*(p))
#define MCQ_STORE_ROWS(v, p) (*(p) = (v))
#else
#define MCQ_LOAD_ROWS(p) MCQ_CAT(vload, MCQ_W)(0, (p))
#define MCQ_STORE_ROWS(v, p) MCQ_CAT(vstore, MCQ_W)((v), 0, (p))
#endif

#define MCQ_DISC_L2_STAR 0
#define MCQ_DISC_CENTERED 1
#define MCQ_DISC_WRAP_AROUND 2
#define MCQ_DISC_MIXTURE 3

/* The factor of coordinate pair (x_ik, x_jk) in the pair sum of each discrepancy (the
 * formulas of scipy.stats.qmc.discrepancy). `method` is a constant at every call, so
 * the switch folds away. */
MCQ_INLINE mcq_real mcq_disc_factor(const int method, mcq_real xi, mcq_real xj)
{
    switch (method) {
    case MCQ_DISC_L2_STAR:
        return 1.0 - ((xi > xj) ? xi : xj);
    case MCQ_DISC_CENTERED: {
        const mcq_real ai = mcq_fabs(xi - 0.5), aj = mcq_fabs(xj - 0.5);
        return 1.0 + 0.5 * ai + 0.5 * aj - 0.5 * mcq_fabs(xi - xj);
    }
    case MCQ_DISC_WRAP_AROUND: {
        const mcq_real dx = mcq_fabs(xi - xj);
        return 1.5 - dx + dx * dx;
    }
    default: { /* MCQ_DISC_MIXTURE */
        const mcq_real ai = mcq_fabs(xi - 0.5), aj = mcq_fabs(xj - 0.5);
        const mcq_real dx = mcq_fabs(xi - xj);
        return 1.875 - 0.25 * ai - 0.25 * aj - 0.75 * dx + 0.5 * dx * dx;
    }
    }
}

/* Rows i0 .. i0 + MCQ_W - 1 (one per lane) against every column: by symmetry each row sums
 * its own pair and the columns j > i, and the sum counts the pairs below the diagonal
 * twice: row_sum + row_comp = f(i, i) + 2 sum_{j > i} f(i, j). The lanes' own block of
 * columns comes first, weighted 1/2 on the diagonal, 1 above and 0 below it, and the
 * doubling at the end is exact. With a compile-time dimension MCQ_D the rows' coordinates
 * stay in registers. */
#ifdef MCQ_D
#define MCQ_DIMS MCQ_D
#else
#define MCQ_DIMS d
#endif

MCQ_INLINE mcq_real mcq_disc_pair_product(const int method, const mcq_real *xi, uint d,
                                          uint n_pad, __global const double *xt, size_t i0,
                                          uint j)
{
    mcq_real prod = 1.0;
    MCQ_UNROLL_D for (uint k = 0; k < MCQ_DIMS; ++k) {
#ifdef MCQ_D
        const mcq_real rows = xi[k];
#else
        const mcq_real rows = MCQ_LOAD_ROWS(xt + (size_t)k * n_pad + i0);
#endif
        prod *= mcq_disc_factor(method, rows, (mcq_real)xt[(size_t)k * n_pad + j]);
    }
    return prod;
}

MCQ_INLINE void mcq_disc_block(const int method, uint n, uint d, uint n_pad, size_t i0,
                               __global const double *xt, __global double *row_sum,
                               __global double *row_comp)
{
#ifdef MCQ_D
    mcq_real xi[MCQ_D];
    MCQ_UNROLL_D for (uint k = 0; k < MCQ_D; ++k)
        xi[k] = MCQ_LOAD_ROWS(xt + (size_t)k * n_pad + i0);
#else
    const mcq_real *xi = 0;
#endif
    const mcq_real lane = mcq_convert_real_ulong(MCQ_LANE_IOTA);
    mcq_real s = 0.0, c = 0.0;
    const uint own_end = (i0 + MCQ_W < n) ? (uint)(i0 + MCQ_W) : n;
    for (uint j = (uint)i0; j < own_end; ++j) {
        const mcq_real col = (mcq_real)(double)(j - (uint)i0);
        const mcq_real w = mcq_select_real(mcq_select_real((mcq_real)0.0, (mcq_real)0.5,
                                                           (mcq_mask)(lane == col)),
                                           (mcq_real)1.0, (mcq_mask)(lane < col));
        mcq_neumaier_add(&s, &c, w * mcq_disc_pair_product(method, xi, d, n_pad, xt, i0, j));
    }
    for (uint j = (uint)i0 + MCQ_W; j < n; ++j)
        mcq_neumaier_add(&s, &c, mcq_disc_pair_product(method, xi, d, n_pad, xt, i0, j));
    MCQ_STORE_ROWS(2.0 * s, row_sum + i0);
    MCQ_STORE_ROWS(2.0 * c, row_comp + i0);
}

/* One kernel per discrepancy; arguments: sizes, then the points, then outputs. Work-item
 * g takes row blocks g and n_pad / MCQ_W - 1 - g, so every work-item has about the same
 * number of columns; launch ceil(n_pad / MCQ_W / 2) of them. */
#define MCQ_DISC_KERNEL(name, method)                                                    \
    __kernel void name(uint n,                      /* points */                         \
                       uint d,                      /* dimension (MCQ_D when defined) */ \
                       uint n_pad,                  /* rows, a multiple of MCQ_W */      \
                       __global const double *xt,   /* (d, n_pad) transposed points */   \
                       __global double *row_sum,    /* (n_pad) pair sum of row i */      \
                       __global double *row_comp)   /* (n_pad) its compensation */       \
    {                                                                                    \
        const uint blocks = n_pad / MCQ_W;                                               \
        const uint lo = (uint)get_global_id(0), hi = blocks - 1 - lo;                    \
        mcq_disc_block(method, n, d, n_pad, (size_t)lo * MCQ_W, xt, row_sum, row_comp);  \
        if (hi > lo)                                                                     \
            mcq_disc_block(method, n, d, n_pad, (size_t)hi * MCQ_W, xt, row_sum,         \
                           row_comp);                                                    \
    }

MCQ_DISC_KERNEL(mcq_disc_l2_star, MCQ_DISC_L2_STAR)
MCQ_DISC_KERNEL(mcq_disc_centered, MCQ_DISC_CENTERED)
MCQ_DISC_KERNEL(mcq_disc_wrap_around, MCQ_DISC_WRAP_AROUND)
MCQ_DISC_KERNEL(mcq_disc_mixture, MCQ_DISC_MIXTURE)
