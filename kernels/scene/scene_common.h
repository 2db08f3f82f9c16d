/* scene_common.h: vectors, frames and guarded arithmetic shared by the generated scene
 * integrands (mcqcl/catalog/scene.py). Written once over the lane types of mcq_common.h, like
 * warps.h: every branch on a lane's value is a select, so lanes stay in lockstep.
 *
 * Conventions. A ray is p + t w with w a unit vector. "No hit" is t = MCQ_NO_HIT, the
 * largest finite double, so that a product with a zero weight stays zero (never
 * 0 * inf = NaN). A zero density gives a zero contribution (mcq_safe_div), never a NaN.
 * Numbers come from the parameter buffer: a scene's code reads fixed offsets of it, and
 * every offset is a literal of the generated text (mcqcl.scene lays the buffer out).
 */
#ifndef MCQ_SCENE_COMMON_H
#define MCQ_SCENE_COMMON_H
#include "warps.h"

#define MCQ_NO_HIT MCQ_DBL_MAX

MCQ_INLINE mcq_vec3 mcq_v3(mcq_real x, mcq_real y, mcq_real z)
{
    mcq_vec3 v;
    v.x = x;
    v.y = y;
    v.z = z;
    return v;
}

/* Three parameters, the same in every lane. */
MCQ_INLINE mcq_vec3 mcq_v3_load(__global const double *q)
{
    return mcq_v3((mcq_real)q[0], (mcq_real)q[1], (mcq_real)q[2]);
}

MCQ_INLINE mcq_vec3 mcq_v3_add(mcq_vec3 a, mcq_vec3 b)
{
    return mcq_v3(a.x + b.x, a.y + b.y, a.z + b.z);
}

MCQ_INLINE mcq_vec3 mcq_v3_sub(mcq_vec3 a, mcq_vec3 b)
{
    return mcq_v3(a.x - b.x, a.y - b.y, a.z - b.z);
}

MCQ_INLINE mcq_vec3 mcq_v3_scale(mcq_vec3 a, mcq_real s)
{
    return mcq_v3(a.x * s, a.y * s, a.z * s);
}

/* a + s b */
MCQ_INLINE mcq_vec3 mcq_v3_madd(mcq_vec3 a, mcq_vec3 b, mcq_real s)
{
    return mcq_v3(a.x + s * b.x, a.y + s * b.y, a.z + s * b.z);
}

MCQ_INLINE mcq_real mcq_v3_dot(mcq_vec3 a, mcq_vec3 b)
{
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

/* The local vector (l.x, l.y, l.z) of the orthonormal frame (t, b, n) in world space. */
MCQ_INLINE mcq_vec3 mcq_v3_frame(mcq_vec3 l, mcq_vec3 t, mcq_vec3 b, mcq_vec3 n)
{
    return mcq_v3(l.x * t.x + l.y * b.x + l.z * n.x,
                  l.x * t.y + l.y * b.y + l.z * n.y,
                  l.x * t.z + l.y * b.z + l.z * n.z);
}

/* An orthonormal frame (t, b, n) around the unit vector n, per lane, without a branch
 * (Duff et al., "Building an Orthonormal Basis, Revisited", JCGT 6(1), 2017). */
MCQ_INLINE void mcq_v3_basis(mcq_vec3 n, mcq_vec3 *t, mcq_vec3 *b)
{
    const mcq_real s = mcq_select_real((mcq_real)-1.0, (mcq_real)1.0, (mcq_mask)(n.z >= 0.0));
    const mcq_real a = -1.0 / (s + n.z);
    const mcq_real c = n.x * n.y * a;
    *t = mcq_v3(1.0 + s * n.x * n.x * a, s * c, -s * n.x);
    *b = mcq_v3(c, s + n.y * n.y * a, -n.y);
}

/* a / b where b > 0, else 0: a sample of zero density contributes nothing. */
MCQ_INLINE mcq_real mcq_safe_div(mcq_real a, mcq_real b)
{
    const mcq_mask ok = (mcq_mask)(b > 0.0);
    return mcq_select_real((mcq_real)0.0, a / mcq_select_real((mcq_real)1.0, b, ok), ok);
}

/* c^e for c > 0 and 0 for c <= 0 (a lobe's cosine power; e >= 0). */
MCQ_INLINE mcq_real mcq_pow_lobe(mcq_real c, double e)
{
    const mcq_mask pos = (mcq_mask)(c > 0.0);
    const mcq_real v = mcq_exp(e * log(mcq_select_real((mcq_real)1.0, c, pos)));
    return mcq_select_real((mcq_real)0.0, v, pos);
}

/* The cosine of a cos^e lobe sample by inversion, cos = (1 - u)^(1 / (e + 1)): density
 * (e + 1) / (2 pi) cos^e in solid angle around the lobe's axis. 1 - u is in
 * [2^-53, 1], so the log is finite (log1p keeps the digits of small u). */
MCQ_INLINE mcq_real mcq_lobe_cos(mcq_real u, double e)
{
    return mcq_exp(log1p(-u) / (e + 1.0));
}

/* What the generated code knows of the shading point: its normal frame (t, b, n), the
 * outgoing (view) direction wo, and a lobe frame (lt, lb, lz) (the mirror direction of
 * wo for phong, the normal frame otherwise); 21 parameters. */
typedef struct {
    mcq_vec3 n, t, b, wo, lt, lb, lz;
} mcq_scene_frame;

MCQ_INLINE mcq_scene_frame mcq_scene_frame_load(__global const double *q)
{
    mcq_scene_frame f;
    f.n = mcq_v3_load(q);
    f.t = mcq_v3_load(q + 3);
    f.b = mcq_v3_load(q + 6);
    f.wo = mcq_v3_load(q + 9);
    f.lt = mcq_v3_load(q + 12);
    f.lb = mcq_v3_load(q + 15);
    f.lz = mcq_v3_load(q + 18);
    return f;
}

#endif /* MCQ_SCENE_COMMON_H */
