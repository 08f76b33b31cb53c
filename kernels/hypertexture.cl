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
/* inline: the grouped kernel's octave loop vectorises across work-items only without calls */
#define GV_NOISE_INLINE __attribute__((always_inline))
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

/* The same field, octave by octave across a work-group: every work-item takes one voxel and
 * the group sums octave n for all its still undecided voxels before octave n + 1, stopping
 * once none is left. A CPU runs a work-group as a loop over its work-items between two
 * barriers, so this keeps one octave's permutation and offsets hot across the group, and
 * whole groups of decided voxels stop at once (PoCL: about 20 % less time than the plain
 * kernel). Per voxel it is gv_fractal's arithmetic, operation for operation, with the one
 * interval the per-voxel lo/hi of gv_hypertexture_bricks use, so the results are the same.
 * Global size (groups * GV_FIELD_GROUP, bricks); items past the brick's voxels only keep
 * the barriers. */
#ifndef GV_FIELD_GROUP
#define GV_FIELD_GROUP 128
#endif
__kernel __attribute__((reqd_work_group_size(GV_FIELD_GROUP, 1, 1))) void
gv_hypertexture_bricks_grouped(GV_NOISE_AS const gv_noise *nz, int shape, float4 dims,
                               float amplitude, float shell, int flags, int side, float voxel,
                               ulong noise_step, __global const float4 *world_origin,
                               __global const ulong *noise_origin, __global const float *sdf_in,
                               __global float *shell_coord, __global uchar *octaves)
{
    __local int item_alive[GV_FIELD_GROUP];
    __local int group_alive;
    int v = get_global_id(0), b = get_global_id(1), lid = get_local_id(0);
    int n3 = side * side * side;
    int inside = v < n3;
    int vv = inside ? v : 0;
    int i = vv % side, j = (vv / side) % side, k = vv / (side * side);
    size_t out = (size_t)b * n3 + vv;
    float3 p = world_origin[b].xyz + (float3)((float)i, (float)j, (float)k) * voxel;
    float sdf = shape == GV_SHAPE_CALLABLE ? sdf_in[out] : gv_shape_sdf(shape, dims, p);
    ulong x = noise_origin[3 * b] + (ulong)i * noise_step;
    ulong y = noise_origin[3 * b + 1] + (ulong)j * noise_step;
    ulong z = noise_origin[3 * b + 2] + (ulong)k * noise_step;
    float lo = (sdf - shell) / amplitude;
    float hi = sdf / amplitude;
    float f = 0.0f;
    int cls = GV_NOISE_FULL, done = 0;
    int active = inside && amplitude > 0.0f;
    const int check_outside = (flags & GV_NOISE_CHECK_OUTSIDE) != 0;
    const int check_inside = (flags & GV_NOISE_CHECK_INSIDE) != 0;
    int checking = check_outside | check_inside;
    const int N = nz->octaves;
    for (int n = 0; n < N; ++n) {
        if (active) {
            if (checking) {
                float d = nz->tail[n];
                float bmin = f - d, bmax = f + d;
                if (check_outside && (isless(bmax, lo) || isgreater(bmin, hi))) {
                    cls = bmax < lo ? GV_NOISE_BELOW : (bmin > hi ? GV_NOISE_ABOVE : GV_NOISE_BETWEEN);
                    done = n;
                    active = 0;
                } else if (check_inside && isgreaterequal(bmin, lo) && islessequal(bmax, hi)) {
                    cls = GV_NOISE_INSIDE;
                    checking = 0;
                }
            }
            if (active)
                f += nz->amp[n] * gv_noise_octave(nz, x, y, z, n);
        }
        item_alive[lid] = active;
        barrier(CLK_LOCAL_MEM_FENCE);
        if (lid == 0) {
            int any = 0;
            for (int w = 0; w < GV_FIELD_GROUP; ++w)
                any |= item_alive[w];
            group_alive = any;
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        if (!group_alive)
            break;
    }
    if (active)
        done = N;
    if (!inside)
        return;
    float s = (sdf - amplitude * f) / shell;
    if (cls == GV_NOISE_ABOVE)
        s = fmin(s, 0.0f);
    else if (cls == GV_NOISE_BELOW)
        s = fmax(s, 1.0f);
    shell_coord[out] = s;
    octaves[out] = (uchar)done;
}
