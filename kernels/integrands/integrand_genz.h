/* integrand_genz.h: Genz's six test families on [0,1]^d (Genz 1984, "Testing
 * multidimensional integration routines"), chosen by one -D MCQ_GENZ_<FAMILY>.
 * params: a[0..d-1] (difficulty) then u[0..d-1] (offset). Exact integrals are computed
 * on the host (mcqcl/catalog/genz.py), which is also the NumPy oracle of these formulas.
 * exp is mcq_exp (inline; see mcq_common.h), not the builtin; cos (oscillatory) is
 * still the builtin. */
#ifndef MCQ_INTEGRAND_GENZ_H
#define MCQ_INTEGRAND_GENZ_H
#include "mcq_common.h"

#ifndef MCQ_D
#error "integrand_genz.h needs the compile-time dimension MCQ_D"
#endif
/* The integrand's dimension: the point's, unless an estimator (mcqcl/catalog/estimators.py)
 * composes it with a warp and defines it. */
#ifndef MCQ_XD
#define MCQ_XD MCQ_D
#endif

MCQ_INLINE mcq_real mcq_integrand(const mcq_real *x, __global const double *prm)
{
    __global const double *a = prm;
    __global const double *u = prm + MCQ_XD;
#if defined(MCQ_GENZ_OSCILLATORY)
    mcq_real s = (mcq_real)(2.0 * M_PI * u[0]);
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_XD; ++j) s += a[j] * x[j];
    return cos(s);
#elif defined(MCQ_GENZ_PRODUCT_PEAK)
    mcq_real p = (mcq_real)1.0;
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_XD; ++j) {
        mcq_real t = x[j] - u[j];
        p *= 1.0 / (1.0 / (a[j] * a[j]) + t * t);
    }
    return p;
#elif defined(MCQ_GENZ_CORNER_PEAK)
    mcq_real s = (mcq_real)1.0;
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_XD; ++j) s += a[j] * x[j];
    /* s^-(d+1) by repeated squaring (the exponent is a compile-time constant) and one
     * division: pown() is an out-of-line call on PoCL, 4x slower here. */
    mcq_real p = (mcq_real)1.0;
#pragma unroll
    for (uint e = MCQ_XD + 1; e != 0; e >>= 1) {
        if (e & 1) p *= s;
        s *= s;
    }
    return 1.0 / p;
#elif defined(MCQ_GENZ_GAUSSIAN)
    mcq_real s = (mcq_real)0.0;
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_XD; ++j) {
        mcq_real t = x[j] - u[j];
        s += (a[j] * a[j]) * (t * t);
    }
    return mcq_exp(-s);
#elif defined(MCQ_GENZ_CONTINUOUS)
    mcq_real s = (mcq_real)0.0;
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_XD; ++j) s += a[j] * mcq_fabs(x[j] - u[j]);
    return mcq_exp(-s);
#elif defined(MCQ_GENZ_DISCONTINUOUS)
    mcq_real s = (mcq_real)0.0;
    MCQ_UNROLL_D
    for (uint j = 0; j < MCQ_XD; ++j) s += a[j] * x[j];
    mcq_mask inside = (mcq_mask)(x[0] <= u[0]);
#if MCQ_XD >= 2
    inside &= (mcq_mask)(x[1] <= u[1]);
#endif
    return mcq_select_real((mcq_real)0.0, mcq_exp(s), inside);
#else
#error "integrand_genz.h: define one of MCQ_GENZ_OSCILLATORY, _PRODUCT_PEAK, _CORNER_PEAK, _GAUSSIAN, _CONTINUOUS, _DISCONTINUOUS"
#endif
}
#endif
