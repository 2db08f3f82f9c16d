/* scene_bsdf_blinn_phong.h: the normalized Blinn-Phong BSDF,
 * f = albedo (e + 8) / (8 pi) cos^e theta_h, theta_h the angle between the half vector
 * h = (wi + wo) / |wi + wo| and the normal; bp = (albedo, exponent e). Sampling draws h
 * from the cos^e lobe around the normal, density (e + 1) / (2 pi) cos^e theta_h, and
 * reflects wo about it: the density of wi is that over 4 (wo . h). */
#ifndef MCQ_SCENE_BSDF_BLINN_PHONG_H
#define MCQ_SCENE_BSDF_BLINN_PHONG_H
#include "scene_common.h"

MCQ_INLINE mcq_vec3 mcq_bsdf_blinn_phong_sample(mcq_real u0, mcq_real u1,
                                                const mcq_scene_frame *fr,
                                                __global const double *bp,
                                                mcq_real *weight, mcq_real *pdf)
{
    const double e = bp[1];
    const mcq_real c = mcq_lobe_cos(u0, e);
    const mcq_vec3 h = mcq_v3_frame(mcq_direction_(c, u1), fr->t, fr->b, fr->n);
    const mcq_real oh = mcq_v3_dot(fr->wo, h);
    const mcq_vec3 w = mcq_v3_madd(mcq_v3_scale(fr->wo, -1.0), h, 2.0 * oh);
    *pdf = mcq_safe_div(((e + 1.0) * MCQ_INV_2PI) * mcq_pow_lobe(c, e), 4.0 * oh);
    const mcq_real cos_i = mcq_v3_dot(w, fr->n);
    const mcq_mask ok = (mcq_mask)(*pdf > 0.0) & (mcq_mask)(cos_i > 0.0);
    *weight = mcq_select_real((mcq_real)0.0, (bp[0] * (e + 8.0) / (e + 1.0)) * oh * cos_i, ok);
    return w;
}

MCQ_INLINE mcq_real mcq_bsdf_blinn_phong_eval(mcq_vec3 w, const mcq_scene_frame *fr,
                                              __global const double *bp, mcq_real *pdf)
{
    const double e = bp[1];
    const mcq_vec3 hv = mcq_v3_add(w, fr->wo);
    const mcq_real len2 = mcq_v3_dot(hv, hv);
    const mcq_mask some = (mcq_mask)(len2 > 0.0);
    const mcq_vec3 h = mcq_v3_scale(hv, 1.0 / sqrt(mcq_select_real((mcq_real)1.0, len2, some)));
    const mcq_real lobe = mcq_pow_lobe(mcq_v3_dot(h, fr->n), e);
    const mcq_real oh = mcq_v3_dot(fr->wo, h);
    *pdf = mcq_select_real((mcq_real)0.0,
                           mcq_safe_div(((e + 1.0) * MCQ_INV_2PI) * lobe, 4.0 * oh), some);
    const mcq_real cos_i = mcq_v3_dot(w, fr->n);
    return mcq_select_real((mcq_real)0.0, ((bp[0] * (e + 8.0)) * (0.125 * MCQ_INV_PI)) * lobe * cos_i,
                           some & (mcq_mask)(cos_i > 0.0));
}

#endif /* MCQ_SCENE_BSDF_BLINN_PHONG_H */
