/* Fractal noise over a batch of points and over regular grids (see noise.h). */
#include "noise.h"

/* One point per work-item; pos holds x, y, z as Q8.56 for each point. Intervals and check
 * switches come from the struct; flags overrides nz->flags so one upload serves all modes. */
__kernel void gv_noise_points(GV_NOISE_AS const gv_noise *nz, __global const ulong *pos, int count,
                              int flags, __global float *value, __global uchar *octaves,
                              __global uchar *cls)
{
    int k = get_global_id(0);
    if (k >= count)
        return;
    int n, c;
    value[k] = gv_fractal(nz, pos[3 * k], pos[3 * k + 1], pos[3 * k + 2], nz->lo, nz->hi, flags,
                          &n, &c);
    octaves[k] = (uchar)n;
    cls[k] = (uchar)c;
}

/* Grid point (i, j, k) sits at origin + (i, j, k) * step, both Q8.56, summed in integers so
 * the positions wrap with the lattice period and stay exact at any distance. Output is
 * indexed [k][j][i] (x fastest). */
__kernel void gv_noise_grid(GV_NOISE_AS const gv_noise *nz, ulong ox, ulong oy, ulong oz, ulong sx,
                            ulong sy, ulong sz, int nx, int ny, int nzc, int flags,
                            __global float *value, __global uchar *octaves, __global uchar *cls)
{
    int i = get_global_id(0), j = get_global_id(1), k = get_global_id(2);
    if (i >= nx || j >= ny || k >= nzc)
        return;
    ulong x = ox + (ulong)i * sx, y = oy + (ulong)j * sy, z = oz + (ulong)k * sz;
    int n, c;
    size_t index = ((size_t)k * ny + j) * nx + i;
    value[index] = gv_fractal(nz, x, y, z, nz->lo, nz->hi, flags, &n, &c);
    octaves[index] = (uchar)n;
    cls[index] = (uchar)c;
}
