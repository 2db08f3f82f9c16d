/* scene_disk.h: rays against a disk, parameters q = (centre x, y, z, unit normal x, y, z,
 * radius): the geometry of disk lights and opaque disks (mcqcl/catalog/scene.py). */
#ifndef MCQ_SCENE_DISK_H
#define MCQ_SCENE_DISK_H
#include "scene_common.h"

/* The t > tmin where p + t w crosses the disk, or MCQ_NO_HIT; *cos_n = w . n (negative
 * when the ray meets the side the normal faces). A ray parallel to the disk's plane
 * misses it. */
MCQ_INLINE mcq_real mcq_disk_hit(mcq_vec3 p, mcq_vec3 w, __global const double *q,
                                 double tmin, mcq_real *cos_n)
{
    const mcq_vec3 c = mcq_v3_load(q), n = mcq_v3_load(q + 3);
    const mcq_real denom = mcq_v3_dot(w, n);
    const mcq_mask crosses = (mcq_mask)(denom != 0.0);
    const mcq_real t =
        mcq_v3_dot(mcq_v3_sub(c, p), n) / mcq_select_real((mcq_real)1.0, denom, crosses);
    const mcq_vec3 h = mcq_v3_sub(mcq_v3_madd(p, w, t), c);
    const double r = q[6];
    const mcq_mask hit = crosses & (mcq_mask)(t > tmin) & (mcq_mask)(mcq_v3_dot(h, h) <= r * r);
    *cos_n = denom;
    return mcq_select_real((mcq_real)MCQ_NO_HIT, t, hit);
}

#endif /* MCQ_SCENE_DISK_H */
