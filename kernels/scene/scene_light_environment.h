/* scene_light_environment.h: a constant environment light (radiance q[0] from every
 * direction that no object blocks). Light sampling picks a direction uniformly on the
 * sphere, density 1 / (4 pi); the light is at infinity (t = MCQ_NO_HIT). */
#ifndef MCQ_SCENE_LIGHT_ENVIRONMENT_H
#define MCQ_SCENE_LIGHT_ENVIRONMENT_H
#include "scene_common.h"

MCQ_INLINE mcq_vec3 mcq_light_environment_sample(mcq_real u0, mcq_real u1, mcq_real *pdf,
                                                 mcq_real *t)
{
    *pdf = (mcq_real)MCQ_INV_4PI;
    *t = (mcq_real)MCQ_NO_HIT;
    return mcq_sample_uniform_sphere(u0, u1);
}

#endif /* MCQ_SCENE_LIGHT_ENVIRONMENT_H */
