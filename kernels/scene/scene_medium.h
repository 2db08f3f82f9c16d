/* scene_medium.h: a homogeneous absorbing medium filling the scene, extinction
 * sigma_t: the transmittance of a segment of length t is exp(-sigma_t t).
 *  - mcq_medium_transmittance: the exact value (mcq_exp, inline);
 *  - mcq_medium_transmittance_track: its track-length estimator, one uniform per ray: a
 *    free-flight distance s with density sigma_t exp(-sigma_t s), sampled by inversion
 *    (sigma_t s = -log(1 - u)), and the indicator of s >= t, whose mean is
 *    exp(-sigma_t t). It compares optical depths, so sigma_t = 0 gives 1, not 0/0. */
#ifndef MCQ_SCENE_MEDIUM_H
#define MCQ_SCENE_MEDIUM_H
#include "scene_common.h"

MCQ_INLINE mcq_real mcq_medium_transmittance(mcq_real t, double sigma_t)
{
    return mcq_exp(-sigma_t * t);
}

MCQ_INLINE mcq_real mcq_medium_transmittance_track(mcq_real t, double sigma_t, mcq_real u)
{
    const mcq_real depth = -log1p(-u);
    return mcq_select_real((mcq_real)0.0, (mcq_real)1.0, (mcq_mask)(depth >= sigma_t * t));
}

#endif /* MCQ_SCENE_MEDIUM_H */
