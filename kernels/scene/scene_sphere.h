/* scene_sphere.h: rays against a sphere, parameters q = (centre x, y, z, radius): the
 * geometry of sphere lights and opaque spheres (mcqcl/catalog/scene.py). */
#ifndef MCQ_SCENE_SPHERE_H
#define MCQ_SCENE_SPHERE_H
#include "scene_common.h"

/* The nearest t > tmin where p + t w (w unit) enters the sphere, or MCQ_NO_HIT. The
 * squared distance of the centre from the ray's line is taken from the perpendicular
 * component of c - p (not |c - p|^2 - b^2, which cancels for small far spheres). The
 * shading point is never inside a sphere (the scene is validated so), so the entry
 * point is the only candidate. */
MCQ_INLINE mcq_real mcq_sphere_hit(mcq_vec3 p, mcq_vec3 w, __global const double *q,
                                   double tmin)
{
    const mcq_vec3 oc = mcq_v3_sub(mcq_v3_load(q), p);
    const mcq_real b = mcq_v3_dot(oc, w);
    const mcq_vec3 perp = mcq_v3_madd(oc, w, -b);
    const double r = q[3];
    const mcq_real disc = r * r - mcq_v3_dot(perp, perp);
    const mcq_mask cut = (mcq_mask)(disc >= 0.0);
    const mcq_real t = b - sqrt(mcq_select_real((mcq_real)0.0, disc, cut));
    return mcq_select_real((mcq_real)MCQ_NO_HIT, t, cut & (mcq_mask)(t > tmin));
}

#endif /* MCQ_SCENE_SPHERE_H */
