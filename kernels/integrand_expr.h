/* integrand_expr.h: a user integrand given as an OpenCL C expression in x[0] .. x[d-1]
 * and d (d = MCQ_XD; MCQ_USER_EXPR, defined by the generated prelude). The expression is evaluated
 * over lane vectors, so it may use any OpenCL math builtin and arithmetic operator. */
#ifndef MCQ_INTEGRAND_EXPR_H
#define MCQ_INTEGRAND_EXPR_H
#include "mcq_common.h"

/* The integrand's dimension: the point's, unless an estimator composes it with a warp. */
#ifndef MCQ_XD
#define MCQ_XD MCQ_D
#endif

#ifndef MCQ_USER_EXPR
#define MCQ_USER_EXPR 1.0
#endif

MCQ_INLINE mcq_real mcq_integrand(const mcq_real *x, __global const double *prm)
{
    const int d = MCQ_XD;
    (void)d; (void)prm;
    return (mcq_real)(MCQ_USER_EXPR);
}
#endif
