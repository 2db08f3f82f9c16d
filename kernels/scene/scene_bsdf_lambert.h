/* scene_bsdf_lambert.h: the Lambertian BSDF albedo / pi, bp = (albedo, unused). BSDF
 * sampling is cosine-weighted (warps.h), so a sample's weight f cos / pdf is the albedo.
 * _sample returns the direction, *weight = f cos / pdf and *pdf; _eval returns f cos
 * (0 below the horizon) and *pdf, the density _sample gives the direction. */
#ifndef MCQ_SCENE_BSDF_LAMBERT_H
#define MCQ_SCENE_BSDF_LAMBERT_H
#include "scene_common.h"

MCQ_INLINE mcq_vec3 mcq_bsdf_lambert_sample(mcq_real u0, mcq_real u1,
                                            const mcq_scene_frame *fr,
                                            __global const double *bp, mcq_real *weight,
                                            mcq_real *pdf)
{
    const mcq_vec3 l = mcq_sample_cosine_hemisphere(u0, u1);
    *pdf = mcq_cosine_hemisphere_pdf(l.z);
    *weight = mcq_select_real((mcq_real)0.0, (mcq_real)bp[0], (mcq_mask)(*pdf > 0.0));
    return mcq_v3_frame(l, fr->t, fr->b, fr->n);
}

MCQ_INLINE mcq_real mcq_bsdf_lambert_eval(mcq_vec3 w, const mcq_scene_frame *fr,
                                          __global const double *bp, mcq_real *pdf)
{
    const mcq_real c = mcq_v3_dot(w, fr->n);
    *pdf = mcq_cosine_hemisphere_pdf(c);
    return mcq_select_real((mcq_real)0.0, (bp[0] * MCQ_INV_PI) * c, (mcq_mask)(c > 0.0));
}

#endif /* MCQ_SCENE_BSDF_LAMBERT_H */
