/* scene_light_quad.h: a one-sided rectangular light (it emits on the side of
 * e1 x e2), parameters q = (corner, e1, e2, unit normal, 1/|e1|^2, 1/|e2|^2, radiance,
 * area). Light sampling picks a point uniformly on the rectangle, o + u0 e1 + u1 e2. */
#ifndef MCQ_SCENE_LIGHT_QUAD_H
#define MCQ_SCENE_LIGHT_QUAD_H
#include "scene_quad.h"

MCQ_INLINE mcq_vec3 mcq_light_quad_sample(mcq_real u0, mcq_real u1, mcq_vec3 p,
                                          __global const double *q, mcq_real *pdf,
                                          mcq_real *t)
{
    mcq_vec3 y = mcq_v3_madd(mcq_v3_load(q), mcq_v3_load(q + 3), u0);
    y = mcq_v3_madd(y, mcq_v3_load(q + 6), u1);
    const mcq_vec3 v = mcq_v3_sub(y, p);
    const mcq_real d2 = mcq_v3_dot(v, v);
    const mcq_real d = sqrt(d2);
    const mcq_vec3 w = mcq_v3_scale(v, 1.0 / d);
    const mcq_real cos_l = -mcq_v3_dot(w, mcq_v3_load(q + 9));
    *pdf = mcq_safe_div(d2, q[15] * cos_l);   /* 0 seen from behind */
    *t = d;
    return w;
}

MCQ_INLINE mcq_real mcq_light_quad_hit(mcq_vec3 p, mcq_vec3 w, __global const double *q,
                                       double tmin, mcq_real *le, mcq_real *pdf)
{
    mcq_real cos_n;
    const mcq_real t = mcq_quad_hit(p, w, q, tmin, &cos_n);
    const mcq_mask front = (mcq_mask)(t < MCQ_NO_HIT) & (mcq_mask)(cos_n < 0.0);
    *le = mcq_select_real((mcq_real)0.0, (mcq_real)q[14], front);
    *pdf = mcq_select_real((mcq_real)0.0, mcq_safe_div(t * t, -q[15] * cos_n), front);
    return t;
}

#endif /* MCQ_SCENE_LIGHT_QUAD_H */
