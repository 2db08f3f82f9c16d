/* render.cl: images of a scene (mcqcl.scene.render): one work-item per pixel, MCQ_W = 1.
 *
 * The generated prelude defines MCQ_D and the randomization, includes one sampler header
 * (its mcq_stream_*) and a scene's generated code, which defines
 * mcq_scene_radiance(x, p, bp, prm) (the estimator of one sample at shading point p with
 * the plate parameters bp) and the layout macros MCQ_SCENE_IMAGE_OFF (x0, dx, y1, dy, z
 * of the image plane) and MCQ_SCENE_PLATE_OFF / MCQ_SCENE_PLATES (rows of the image are
 * split into MCQ_SCENE_PLATES bands of BSDF parameters, 2 values each).
 *
 * Pixel k = row * width + col (row 0 at the top, y = y1) is an independent randomization
 * of the sampler, trial = trial_first + k: it takes the points 0 .. spp - 1 through the
 * sampler's stream, block by aligned block of MCQ_BLOCK points, and sums the samples with
 * Neumaier's compensation. */
#include "mcq_common.h"

__kernel void mcq_render(const uint width, const uint height, const ulong spp,
                         const uint pixel_first, const uint trial_first, const ulong seed,
                         __global const ulong *table, __global const double *prm,
                         __global double *out)
{
    const uint k = pixel_first + get_global_id(0);
    if (k >= width * height) return;
    const uint row = k / width, col = k % width;
    __global const double *im = prm + MCQ_SCENE_IMAGE_OFF;
    const mcq_vec3 p = mcq_v3(im[0] + ((double)col + 0.5) * im[1],
                              im[2] - ((double)row + 0.5) * im[3], im[4]);
    const uint plate = (uint)(((ulong)row * MCQ_SCENE_PLATES) / height);
    __global const double *bp = prm + MCQ_SCENE_PLATE_OFF + 2 * plate;

    mcq_ctx ctx;
    ctx.seed = seed;
    ctx.trial = trial_first + k;
    ctx.d = MCQ_D;
    ctx.n = spp;
    ctx.k = 0;
    ctx.table = table;

    double s = 0.0, c = 0.0;
    for (ulong b0 = 0; b0 < spp; b0 += MCQ_BLOCK) {
        mcq_stream st;
        mcq_stream_begin(&st, b0, &ctx);
        const uint end = (spp - b0 < MCQ_BLOCK) ? (uint)(spp - b0) : MCQ_BLOCK;
        for (uint j = 0; j < end; ++j) {
            double x[MCQ_D];
            mcq_stream_point(&st, b0 + j, x, &ctx);
            mcq_neumaier_add(&s, &c, mcq_scene_radiance(x, p, bp, prm));
            mcq_stream_next(&st, j + 1, &ctx);
        }
    }
    out[k] = (s + c) / (double)spp;
}
