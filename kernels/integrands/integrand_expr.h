/* integrand_expr.h: a user integrand, an expression in x[0] .. x[d-1] and d (d = MCQ_XD):
 * MCQ_USER_EXPR, defined by the generated prelude from the expression's parse tree
 * (mcqcl/catalog/expr.py; or trusted raw OpenCL C), with the helper functions it calls in
 * MCQ_USER_HELPERS. The expression is evaluated over lane vectors. */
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

/* pow and powr in the expression are mcq_pow / mcq_powr (see mcq_common.h: PoCL's vector
 * pow is wrong in other lanes when a base is 0). */
MCQ_SAFE_POW_BEGIN
#undef pow
#undef powr
#define pow(a, b) mcq_user_pow(a, b)
#define powr(a, b) mcq_user_powr(a, b)
#ifdef MCQ_USER_HELPERS
MCQ_USER_HELPERS
#endif
MCQ_INLINE mcq_real mcq_integrand(const mcq_real *x, __global const double *prm)
{
    const int d = MCQ_XD;
    (void)d; (void)prm;
    return (mcq_real)(MCQ_USER_EXPR);
}
MCQ_SAFE_POW_END
#endif
