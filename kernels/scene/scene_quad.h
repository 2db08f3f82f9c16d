/* scene_quad.h: rays against a rectangle, parameters q = (corner o x, y, z, edge e1,
 * edge e2, unit normal n = e1 x e2 / |e1 x e2|, 1 / |e1|^2, 1 / |e2|^2): the geometry of
 * quad lights and opaque rectangles (mcqcl/catalog/scene.py). The edges are perpendicular, so the
 * coordinates of a point of the plane are its projections on them. */
#ifndef MCQ_SCENE_QUAD_H
#define MCQ_SCENE_QUAD_H
#include "scene_common.h"

/* The t > tmin where p + t w crosses the rectangle, or MCQ_NO_HIT; *cos_n = w . n. */
MCQ_INLINE mcq_real mcq_quad_hit(mcq_vec3 p, mcq_vec3 w, __global const double *q,
                                 double tmin, mcq_real *cos_n)
{
    const mcq_vec3 o = mcq_v3_load(q), e1 = mcq_v3_load(q + 3), e2 = mcq_v3_load(q + 6);
    const mcq_vec3 n = mcq_v3_load(q + 9);
    const mcq_real denom = mcq_v3_dot(w, n);
    const mcq_mask crosses = (mcq_mask)(denom != 0.0);
    const mcq_real t =
        mcq_v3_dot(mcq_v3_sub(o, p), n) / mcq_select_real((mcq_real)1.0, denom, crosses);
    const mcq_vec3 h = mcq_v3_sub(mcq_v3_madd(p, w, t), o);
    const mcq_real a = mcq_v3_dot(h, e1) * q[12], b = mcq_v3_dot(h, e2) * q[13];
    const mcq_mask hit = crosses & (mcq_mask)(t > tmin) & (mcq_mask)(a >= 0.0)
        & (mcq_mask)(a <= 1.0) & (mcq_mask)(b >= 0.0) & (mcq_mask)(b <= 1.0);
    *cos_n = denom;
    return mcq_select_real((mcq_real)MCQ_NO_HIT, t, hit);
}

#endif /* MCQ_SCENE_QUAD_H */
