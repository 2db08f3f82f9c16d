/* scene_bsdf_ggx.h: a GGX (Trowbridge-Reitz) microfacet reflector with Fresnel = albedo,
 * f = albedo D(h) G1(wi) G1(wo) / (4 cos_i cos_o), Smith's separable masking
 * G1(v) = 2 cos_v / (cos_v + sqrt(a^2 + (1 - a^2) cos_v^2)); bp = (albedo, roughness a).
 * Sampling draws h with density D(h) cos theta_h (cos^2 theta_h = (1 - u) / (1 + (a^2 - 1) u))
 * and reflects wo about it: the density of wi is D cos theta_h / (4 (wo . h)). */
#ifndef MCQ_SCENE_BSDF_GGX_H
#define MCQ_SCENE_BSDF_GGX_H
#include "scene_common.h"

MCQ_INLINE mcq_real mcq_ggx_d_(mcq_real c, double a2)
{
    const mcq_real k = c * c * (a2 - 1.0) + 1.0;
    return mcq_select_real((mcq_real)0.0, (a2 * MCQ_INV_PI) / (k * k), (mcq_mask)(c > 0.0));
}

MCQ_INLINE mcq_real mcq_ggx_g1_(mcq_real cv, double a2)
{
    const mcq_real root = sqrt(a2 + (1.0 - a2) * cv * cv);
    return mcq_select_real((mcq_real)0.0, (2.0 * cv) / (cv + root), (mcq_mask)(cv > 0.0));
}

MCQ_INLINE mcq_vec3 mcq_bsdf_ggx_sample(mcq_real u0, mcq_real u1, const mcq_scene_frame *fr,
                                        __global const double *bp, mcq_real *weight,
                                        mcq_real *pdf)
{
    const double a2 = bp[1] * bp[1];
    const mcq_real c = sqrt((1.0 - u0) / (1.0 + (a2 - 1.0) * u0));
    const mcq_vec3 h = mcq_v3_frame(mcq_direction_(c, u1), fr->t, fr->b, fr->n);
    const mcq_real oh = mcq_v3_dot(fr->wo, h);
    const mcq_vec3 w = mcq_v3_madd(mcq_v3_scale(fr->wo, -1.0), h, 2.0 * oh);
    *pdf = mcq_safe_div(mcq_ggx_d_(c, a2) * c, 4.0 * oh);
    const mcq_real cos_i = mcq_v3_dot(w, fr->n), cos_o = mcq_v3_dot(fr->wo, fr->n);
    const mcq_mask ok = (mcq_mask)(*pdf > 0.0) & (mcq_mask)(cos_i > 0.0);
    const mcq_real g = mcq_ggx_g1_(cos_i, a2) * mcq_ggx_g1_(cos_o, a2);
    *weight = mcq_select_real((mcq_real)0.0, mcq_safe_div(bp[0] * g * oh, cos_o * c), ok);
    return w;
}

MCQ_INLINE mcq_real mcq_bsdf_ggx_eval(mcq_vec3 w, const mcq_scene_frame *fr,
                                      __global const double *bp, mcq_real *pdf)
{
    const double a2 = bp[1] * bp[1];
    const mcq_vec3 hv = mcq_v3_add(w, fr->wo);
    const mcq_real len2 = mcq_v3_dot(hv, hv);
    const mcq_mask some = (mcq_mask)(len2 > 0.0);
    const mcq_vec3 h = mcq_v3_scale(hv, 1.0 / sqrt(mcq_select_real((mcq_real)1.0, len2, some)));
    const mcq_real c = mcq_v3_dot(h, fr->n);
    const mcq_real d = mcq_ggx_d_(c, a2);
    const mcq_real oh = mcq_v3_dot(fr->wo, h);
    *pdf = mcq_select_real((mcq_real)0.0, mcq_safe_div(d * c, 4.0 * oh), some);
    const mcq_real cos_i = mcq_v3_dot(w, fr->n), cos_o = mcq_v3_dot(fr->wo, fr->n);
    const mcq_real g = mcq_ggx_g1_(cos_i, a2) * mcq_ggx_g1_(cos_o, a2);
    return mcq_select_real((mcq_real)0.0, mcq_safe_div(bp[0] * d * g, 4.0 * cos_o),
                           some & (mcq_mask)(cos_i > 0.0));
}

#endif /* MCQ_SCENE_BSDF_GGX_H */
