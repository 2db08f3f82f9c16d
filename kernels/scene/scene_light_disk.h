/* scene_light_disk.h: a one-sided disk light (it emits on the side its normal faces),
 * parameters q = (centre, unit normal n, radius, tangent t, bitangent b, radiance, area).
 * Light sampling picks a point uniformly on the disk (concentric map), so the density in
 * solid angle is d^2 / (area cos theta_light). */
#ifndef MCQ_SCENE_LIGHT_DISK_H
#define MCQ_SCENE_LIGHT_DISK_H
#include "scene_disk.h"

MCQ_INLINE mcq_vec3 mcq_light_disk_sample(mcq_real u0, mcq_real u1, mcq_vec3 p,
                                          __global const double *q, mcq_real *pdf,
                                          mcq_real *t)
{
    const mcq_vec2 u = mcq_sample_concentric_disk(u0, u1);
    const double r = q[6];
    mcq_vec3 y = mcq_v3_madd(mcq_v3_load(q), mcq_v3_load(q + 7), r * u.x);
    y = mcq_v3_madd(y, mcq_v3_load(q + 10), r * u.y);
    const mcq_vec3 v = mcq_v3_sub(y, p);
    const mcq_real d2 = mcq_v3_dot(v, v);
    const mcq_real d = sqrt(d2);
    const mcq_vec3 w = mcq_v3_scale(v, 1.0 / d);
    const mcq_real cos_l = -mcq_v3_dot(w, mcq_v3_load(q + 3));
    *pdf = mcq_safe_div(d2, q[14] * cos_l);   /* 0 seen from behind */
    *t = d;
    return w;
}

MCQ_INLINE mcq_real mcq_light_disk_hit(mcq_vec3 p, mcq_vec3 w, __global const double *q,
                                       double tmin, mcq_real *le, mcq_real *pdf)
{
    mcq_real cos_n;
    const mcq_real t = mcq_disk_hit(p, w, q, tmin, &cos_n);
    const mcq_mask front = (mcq_mask)(t < MCQ_NO_HIT) & (mcq_mask)(cos_n < 0.0);
    *le = mcq_select_real((mcq_real)0.0, (mcq_real)q[13], front);
    *pdf = mcq_select_real((mcq_real)0.0, mcq_safe_div(t * t, -q[14] * cos_n), front);
    return t;
}

#endif /* MCQ_SCENE_LIGHT_DISK_H */
