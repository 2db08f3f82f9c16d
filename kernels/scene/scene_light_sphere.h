/* scene_light_sphere.h: a spherical light of uniform radiance, parameters
 * q = (centre x, y, z, radius, radiance). Light sampling picks a direction uniformly in
 * the cone that the sphere subtends (pbrt-v4's sphere sampling by solid angle), density
 * 1 / (2 pi (1 - cos theta_max)). */
#ifndef MCQ_SCENE_LIGHT_SPHERE_H
#define MCQ_SCENE_LIGHT_SPHERE_H
#include "scene_sphere.h"

/* The cone from p onto the sphere: its axis, the distance d to the centre and
 * 1 - cos theta_max = s^2 / (1 + sqrt(1 - s^2)) with s = r / d, free of the
 * cancellation of 1 - sqrt(1 - s^2) for small far spheres. */
MCQ_INLINE void mcq_light_sphere_cone_(mcq_vec3 p, __global const double *q, mcq_vec3 *axis,
                                       mcq_real *dist, mcq_real *omc)
{
    const mcq_vec3 oc = mcq_v3_sub(mcq_v3_load(q), p);
    const mcq_real d2 = mcq_v3_dot(oc, oc);
    const mcq_real d = sqrt(d2);
    *axis = mcq_v3_scale(oc, 1.0 / d);
    const mcq_real s2 = (q[3] * q[3]) / d2;
    *omc = s2 / (1.0 + sqrt(1.0 - s2));
    *dist = d;
}

/* A direction towards the sphere from (u0, u1): cos theta = 1 - u0 (1 - cos theta_max)
 * around the axis; *pdf its solid-angle density, *t the distance to the sphere along it. */
MCQ_INLINE mcq_vec3 mcq_light_sphere_sample(mcq_real u0, mcq_real u1, mcq_vec3 p,
                                            __global const double *q, mcq_real *pdf,
                                            mcq_real *t)
{
    mcq_vec3 axis, ta, ba;
    mcq_real d, omc;
    mcq_light_sphere_cone_(p, q, &axis, &d, &omc);
    mcq_v3_basis(axis, &ta, &ba);
    const mcq_real one_minus_z = u0 * omc;
    const mcq_real sin2 = one_minus_z * (2.0 - one_minus_z);
    const mcq_real s = sqrt(sin2);
    const mcq_vec2 c = mcq_unit_circle_(u1);
    const mcq_vec3 w = mcq_v3_frame(mcq_v3(s * c.x, s * c.y, 1.0 - one_minus_z), ta, ba, axis);
    /* Along w the centre is at d cos theta, at d sin theta from the line. */
    mcq_real disc = q[3] * q[3] - (d * d) * sin2;
    disc = mcq_select_real(disc, (mcq_real)0.0, (mcq_mask)(disc < 0.0));
    *t = d * (1.0 - one_minus_z) - sqrt(disc);
    *pdf = MCQ_INV_2PI / omc;
    return w;
}

/* The sphere along a ray (a BSDF sample): the distance (MCQ_NO_HIT if missed), and there
 * *le the radiance and *pdf the density light sampling gives the direction (0 if missed). */
MCQ_INLINE mcq_real mcq_light_sphere_hit(mcq_vec3 p, mcq_vec3 w, __global const double *q,
                                         double tmin, mcq_real *le, mcq_real *pdf)
{
    const mcq_real t = mcq_sphere_hit(p, w, q, tmin);
    mcq_vec3 axis;
    mcq_real d, omc;
    mcq_light_sphere_cone_(p, q, &axis, &d, &omc);
    const mcq_mask hit = (mcq_mask)(t < MCQ_NO_HIT);
    *le = mcq_select_real((mcq_real)0.0, (mcq_real)q[4], hit);
    *pdf = mcq_select_real((mcq_real)0.0, MCQ_INV_2PI / omc, hit);
    return t;
}

#endif /* MCQ_SCENE_LIGHT_SPHERE_H */
