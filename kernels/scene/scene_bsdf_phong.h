/* scene_bsdf_phong.h: the normalized modified Phong BSDF (Lafortune & Willems 1994),
 * f = albedo (e + 2) / (2 pi) cos^e alpha, alpha the angle between the incident direction
 * and the mirror direction of wo (the lobe frame's axis lz); bp = (albedo, exponent e).
 * Sampling draws the cos^e lobe around lz exactly, density (e + 1) / (2 pi) cos^e alpha;
 * lobe directions below the horizon have f cos = 0 and weigh nothing. */
#ifndef MCQ_SCENE_BSDF_PHONG_H
#define MCQ_SCENE_BSDF_PHONG_H
#include "scene_common.h"

MCQ_INLINE mcq_vec3 mcq_bsdf_phong_sample(mcq_real u0, mcq_real u1,
                                          const mcq_scene_frame *fr,
                                          __global const double *bp, mcq_real *weight,
                                          mcq_real *pdf)
{
    const double e = bp[1];
    const mcq_real c = mcq_lobe_cos(u0, e);
    const mcq_vec3 w = mcq_v3_frame(mcq_direction_(c, u1), fr->lt, fr->lb, fr->lz);
    *pdf = ((e + 1.0) * MCQ_INV_2PI) * mcq_pow_lobe(c, e);
    const mcq_real cos_i = mcq_v3_dot(w, fr->n);
    const mcq_mask ok = (mcq_mask)(*pdf > 0.0) & (mcq_mask)(cos_i > 0.0);
    *weight = mcq_select_real((mcq_real)0.0, (bp[0] * (e + 2.0) / (e + 1.0)) * cos_i, ok);
    return w;
}

MCQ_INLINE mcq_real mcq_bsdf_phong_eval(mcq_vec3 w, const mcq_scene_frame *fr,
                                        __global const double *bp, mcq_real *pdf)
{
    const double e = bp[1];
    const mcq_real lobe = mcq_pow_lobe(mcq_v3_dot(w, fr->lz), e);
    *pdf = ((e + 1.0) * MCQ_INV_2PI) * lobe;
    const mcq_real cos_i = mcq_v3_dot(w, fr->n);
    return mcq_select_real((mcq_real)0.0, ((bp[0] * (e + 2.0)) * MCQ_INV_2PI) * lobe * cos_i,
                           (mcq_mask)(cos_i > 0.0));
}

#endif /* MCQ_SCENE_BSDF_PHONG_H */
