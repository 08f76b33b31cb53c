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
#include "noise_simd.h"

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

/* The same field, eight voxels per work-item on float8 lanes (kernels/noise_simd.h): for
 * CPUs, whose OpenCL compilers keep a work-item with a data-dependent loop scalar. Each lane
 * runs gv_fractal's arithmetic with the one interval of gv_hypertexture_bricks, so the
 * results are the same bits; a work-item stops once its eight voxels are all decided.
 * Global size (ceil(side^3 / 8), bricks). */
__kernel void gv_hypertexture_bricks_simd(GV_NOISE_AS const gv_noise *nz, int shape, float4 dims,
                                          float amplitude, float shell, int flags, int side,
                                          float voxel, ulong noise_step,
                                          __global const float4 *world_origin,
                                          __global const ulong *noise_origin,
                                          __global const float *sdf_in,
                                          __global float *shell_coord, __global uchar *octaves)
{
    int w = get_global_id(0), b = get_global_id(1);
    int n3 = side * side * side;
    float sdf_l[8];
    uint ijk[3][8];
    /* lanes past the last voxel run on beyond the brick (harmless) and are not stored */
    int i = (8 * w) % side, j = (8 * w / side) % side, k = 8 * w / (side * side);
    for (int l = 0; l < 8; ++l) {
        size_t out = (size_t)b * n3 + min(8 * w + l, n3 - 1);
        float3 p = world_origin[b].xyz + (float3)((float)i, (float)j, (float)k) * voxel;
        sdf_l[l] = shape == GV_SHAPE_CALLABLE ? sdf_in[out] : gv_shape_sdf(shape, dims, p);
        ijk[0][l] = i;
        ijk[1][l] = j;
        ijk[2][l] = k;
        if (++i == side) { /* the next voxel, x fastest, without a division per lane */
            i = 0;
            if (++j == side) {
                j = 0;
                ++k;
            }
        }
    }
    float8 sdf = vload8(0, sdf_l);
    ulong8 x = noise_origin[3 * b] + convert_ulong8(vload8(0, ijk[0])) * noise_step;
    ulong8 y = noise_origin[3 * b + 1] + convert_ulong8(vload8(0, ijk[1])) * noise_step;
    ulong8 z = noise_origin[3 * b + 2] + convert_ulong8(vload8(0, ijk[2])) * noise_step;
    float8 f = 0.0f;
    int8 cls = GV_NOISE_FULL, done = 0;
    if (amplitude > 0.0f) {
        float8 lo = (sdf - shell) / amplitude;
        float8 hi = sdf / amplitude;
        const int N = nz->octaves;
        int8 active = -1; /* vector truth: all bits set */
        int8 checking = (flags & (GV_NOISE_CHECK_OUTSIDE | GV_NOISE_CHECK_INSIDE)) ? -1 : 0;
        const int8 outside = (flags & GV_NOISE_CHECK_OUTSIDE) ? -1 : 0;
        const int8 inside = (flags & GV_NOISE_CHECK_INSIDE) ? -1 : 0;
        int n = 0;
        for (; n < N; ++n) {
            float d = nz->tail[n];
            float8 bmin = f - d, bmax = f + d;
            int8 below = isless(bmax, lo), above = isgreater(bmin, hi);
            int8 stop = active & checking & outside & (below | above);
            int8 within = active & checking & inside & ~stop & isgreaterequal(bmin, lo) & islessequal(bmax, hi);
            int8 stop_cls = select(select((int8)GV_NOISE_BETWEEN, (int8)GV_NOISE_ABOVE, bmin > hi),
                                   (int8)GV_NOISE_BELOW, bmax < lo);
            cls = select(select(cls, (int8)GV_NOISE_INSIDE, within), stop_cls, stop);
            done = select(done, (int8)n, stop);
            checking &= ~within;
            active &= ~stop;
            if (!any(active))
                break;
            float8 noise = gv_noise_octave8(nz, x, y, z, n);
            f = select(f, f + nz->amp[n] * noise, active); /* f += amp * noise, as gv_fractal */
        }
        done = select(done, (int8)N, active);
    }
    float8 s = (sdf - amplitude * f) / shell;
    s = select(s, fmin(s, 0.0f), cls == GV_NOISE_ABOVE);
    s = select(s, fmax(s, 1.0f), cls == GV_NOISE_BELOW);
    float s_l[8];
    int done_l[8];
    vstore8(s, 0, s_l);
    vstore8(done, 0, done_l);
    for (int l = 0; l < 8; ++l) {
        int v = 8 * w + l;
        if (v < n3) {
            shell_coord[(size_t)b * n3 + v] = s_l[l];
            octaves[(size_t)b * n3 + v] = (uchar)done_l[l];
        }
    }
}
