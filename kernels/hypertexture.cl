/* Hypertexture bricks: density = transfer(sdf(x) - amplitude * f_N(x * frequency)).
 *
 * Many bricks per launch: global size (side^3, bricks), one voxel per work-item. The
 * interval of interest is per voxel: the transfer is constant (1, core) once
 * s = sdf - A f <= 0 and constant (0, void) once s >= shell, so only
 * f in [(sdf - shell) / A, sdf / A] needs the full sum; the seed's early termination
 * then decides core/void voxels after a few octaves, and the returned s is on the right
 * side of the shell whenever it stopped.
 */
#include "gv_common.h"
#include "noise.h"

#define GV_SHAPE_CALLABLE (-1) /* distances precomputed on the host (gv.tools.shapes) */
#define GV_SHAPE_SPHERE 0
#define GV_SHAPE_TORUS 1
#define GV_SHAPE_BOX 2
#define GV_SHAPE_CYLINDER 3

/* Exact signed distances (Lipschitz 1), same formulas as gv.tools.shapes. */
inline float gv_shape_sdf(int shape, float4 d, float3 p)
{
    if (shape == GV_SHAPE_SPHERE)
        return length(p) - d.x;
    if (shape == GV_SHAPE_TORUS)
        return hypot(hypot(p.x, p.y) - d.x, p.z) - d.y;
    if (shape == GV_SHAPE_BOX) {
        float3 q = fabs(p) - d.xyz;
        return length(fmax(q, 0.0f)) + fmin(fmax(q.x, fmax(q.y, q.z)), 0.0f);
    }
    float2 q = (float2)(hypot(p.x, p.y) - d.x, fabs(p.z) - d.y);
    return length(fmax(q, 0.0f)) + fmin(fmax(q.x, q.y), 0.0f);
}

/* Per voxel: s / shell (the shell coordinate, <= 0 core, >= 1 void) and octaves computed.
 * world_origin[b]: world position of voxel (0,0,0) of brick b (border included);
 * noise_origin[3b..3b+2]: the same point in noise lattice units, Q8.56, so the noise
 * positions are exact sums of integers (see noise.h). */
__kernel void gv_hypertexture_bricks(GV_NOISE_AS const gv_noise *nz, int shape, float4 dims,
                                     float amplitude, float shell, int flags, int side,
                                     float voxel, ulong noise_step,
                                     __global const float4 *world_origin,
                                     __global const ulong *noise_origin,
                                     __global const float *sdf_in, __global float *shell_coord,
                                     __global uchar *octaves)
{
    int v = get_global_id(0), b = get_global_id(1);
    int n3 = side * side * side;
    if (v >= n3)
        return;
    int i = v % side, j = (v / side) % side, k = v / (side * side);
    size_t out = (size_t)b * n3 + v;
    float3 p = world_origin[b].xyz + (float3)((float)i, (float)j, (float)k) * voxel;
    float sdf = shape == GV_SHAPE_CALLABLE ? sdf_in[out] : gv_shape_sdf(shape, dims, p);
    float f = 0.0f;
    int n = 0, cls = GV_NOISE_FULL;
    if (amplitude > 0.0f) {
        ulong x = noise_origin[3 * b] + (ulong)i * noise_step;
        ulong y = noise_origin[3 * b + 1] + (ulong)j * noise_step;
        ulong z = noise_origin[3 * b + 2] + (ulong)k * noise_step;
        float4 lo = (float4)((sdf - shell) / amplitude, INFINITY, INFINITY, INFINITY);
        float4 hi = (float4)(sdf / amplitude, -INFINITY, -INFINITY, -INFINITY);
        f = gv_fractal(nz, x, y, z, lo, hi, flags, &n, &cls);
    }
    float s = (sdf - amplitude * f) / shell;
    /* A stopped sum is only known to lie beyond the shell: pin it there exactly. */
    if (cls == GV_NOISE_ABOVE)
        s = fmin(s, 0.0f);
    else if (cls == GV_NOISE_BELOW)
        s = fmax(s, 1.0f);
    shell_coord[out] = s;
    octaves[out] = (uchar)n;
}
