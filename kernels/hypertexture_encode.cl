/* Hypertexture bricks as stored: the channels from the shell coordinate, encoded.
 *
 * One work-group per brick. Every work-item takes every GV_ENCODE_GROUP-th voxel of the
 * stored brick (border included), writes its bytes (density f16, colour rgba8, normal s8x3,
 * channel-planar as gv/format/channels.py lays them out) and keeps the brick's min, max and
 * interior sum of each component, which the group then reduces. The same inputs must give
 * the bytes the host reference (gv.tools.hypertexture.brick_channels + BrickLayout.encode_many)
 * gives, so:
 *  - no contraction into fused multiply-adds: NumPy rounds every operation;
 *  - the normal's division and square root go through double, whose correctly rounded
 *    result rounded to float is the correctly rounded float result (53 >= 2 * 24 + 2);
 *  - min and max are over the dequantized values (tables from the host), and sums are in
 *    fixed point (every dequantized value is a multiple of 2^-32 of magnitude <= 1), so the
 *    reduction order does not matter and the host's float64 sum is reproduced exactly.
 */
#pragma OPENCL FP_CONTRACT OFF
#pragma OPENCL EXTENSION cl_khr_fp64 : enable

#ifndef GV_ENCODE_GROUP
#define GV_ENCODE_GROUP 64
#endif
#define GV_ENCODE_MAX_COMPONENTS 8 /* density 1 + colour 4 + normal 3 */
#define GV_FIXED_SCALE 0x1p32f

/* The transfer of gv.tools.hypertexture.transfer, operation by operation. */
inline float gv_ht_density(float u)
{
    float t = clamp(u, 0.0f, 1.0f);
    return 1.0f - (t * t) * (3.0f - 2.0f * t);
}

inline long gv_fixed(float v)
{
    return (long)(v * GV_FIXED_SCALE);
}

inline void gv_keep(float *mn, float *mx, long *sum, int c, float v, int interior)
{
    mn[c] = fmin(mn[c], v);
    mx[c] = fmax(mx[c], v);
    if (interior)
        sum[c] += gv_fixed(v);
}

/* shell: s / shell on the brick lattice grown by `pad` (1 with normals) voxels, (nb, P^3);
 * octaves: the field kernel's per-voxel octave counts, same shape;
 * colour_table: 1024 rgba8 entries over u in [0, 1] (already quantized on the host);
 * u8_values / s8_values: the dequantized value of each stored byte (index: byte + 128 for s8).
 * Out per brick b: raw[b * raw_size ...]; mins/maxs/sums[b * components + c];
 * flags[b]: bit 0 every stored voxel void (u >= 1), bit 1 every one core (u <= 0);
 * octave_sum[b]: octaves evaluated over its P^3 voxels. */
__kernel __attribute__((reqd_work_group_size(GV_ENCODE_GROUP, 1, 1))) void
gv_hypertexture_encode(__global const float *shell, __global const uchar *octaves, int brick_res,
                       int pad, int normals, __global const uchar4 *colour_table,
                       __global const float *u8_values, __global const float *s8_values,
                       int raw_size, __global uchar *raw, __global float *mins,
                       __global float *maxs, __global long *sums, __global int *flags,
                       __global long *octave_sum)
{
    __local float l_min[GV_ENCODE_GROUP * GV_ENCODE_MAX_COMPONENTS];
    __local float l_max[GV_ENCODE_GROUP * GV_ENCODE_MAX_COMPONENTS];
    __local long l_sum[GV_ENCODE_GROUP * GV_ENCODE_MAX_COMPONENTS];
    __local int l_flags[GV_ENCODE_GROUP];
    __local long l_oct[GV_ENCODE_GROUP];

    const int lid = get_local_id(0), b = get_group_id(1);
    const int S = brick_res + 2, P = S + 2 * pad, S3 = S * S * S, P3 = P * P * P;
    const int C = normals ? 8 : 5;
    __global const float *u = shell + (size_t)b * P3;
    __global uchar *out = raw + (size_t)b * raw_size;
    __global uchar *colour_out = out + 2 * S3;
    __global char *normal_out = (__global char *)(out + 6 * S3);

    float mn[GV_ENCODE_MAX_COMPONENTS], mx[GV_ENCODE_MAX_COMPONENTS];
    long sum[GV_ENCODE_MAX_COMPONENTS];
    for (int c = 0; c < GV_ENCODE_MAX_COMPONENTS; ++c) {
        mn[c] = INFINITY;
        mx[c] = -INFINITY;
        sum[c] = 0;
    }
    int all_void = 1, all_core = 1;
    long oct = 0;
    for (int v = lid; v < P3; v += GV_ENCODE_GROUP)
        oct += octaves[(size_t)b * P3 + v];

    for (int v = lid; v < S3; v += GV_ENCODE_GROUP) {
        int x = v % S, y = (v / S) % S, z = v / (S * S);
        int interior = x >= 1 && x <= brick_res && y >= 1 && y <= brick_res && z >= 1 && z <= brick_res;
        int at = (x + pad) + P * ((y + pad) + P * (z + pad));
        float s = u[at];
        all_void &= s >= 1.0f;
        all_core &= s <= 0.0f;

        vstore_half_rte(gv_ht_density(s), v, (__global half *)out);
        gv_keep(mn, mx, sum, 0, vload_half(v, (__global const half *)out), interior);

        int index = (int)rint(clamp(s, 0.0f, 1.0f) * 1023.0f);
        uchar4 rgba = colour_table[index];
        vstore4(rgba, v, colour_out);
        gv_keep(mn, mx, sum, 1, u8_values[rgba.x], interior);
        gv_keep(mn, mx, sum, 2, u8_values[rgba.y], interior);
        gv_keep(mn, mx, sum, 3, u8_values[rgba.z], interior);
        gv_keep(mn, mx, sum, 4, u8_values[rgba.w], interior);

        if (normals) {
            /* -grad(density) by central differences, as numpy.gradient takes them */
            float gx = -((gv_ht_density(u[at + 1]) - gv_ht_density(u[at - 1])) / 2.0f);
            float gy = -((gv_ht_density(u[at + P]) - gv_ht_density(u[at - P])) / 2.0f);
            float gz = -((gv_ht_density(u[at + P * P]) - gv_ht_density(u[at - P * P])) / 2.0f);
            float norm = (float)sqrt((double)((gx * gx + gy * gy) + gz * gz));
            float3 n = (float3)(0.0f);
            if (norm > 1e-6f)
                n = (float3)((float)((double)gx / (double)norm), (float)((double)gy / (double)norm),
                             (float)((double)gz / (double)norm));
            char3 q = convert_char3(rint(clamp(n, -1.0f, 1.0f) * 127.0f));
            vstore3(q, v, normal_out);
            gv_keep(mn, mx, sum, 5, s8_values[q.x + 128], interior);
            gv_keep(mn, mx, sum, 6, s8_values[q.y + 128], interior);
            gv_keep(mn, mx, sum, 7, s8_values[q.z + 128], interior);
        }
    }

    for (int c = 0; c < C; ++c) {
        l_min[c * GV_ENCODE_GROUP + lid] = mn[c];
        l_max[c * GV_ENCODE_GROUP + lid] = mx[c];
        l_sum[c * GV_ENCODE_GROUP + lid] = sum[c];
    }
    l_flags[lid] = all_void | (all_core << 1);
    l_oct[lid] = oct;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int half_width = GV_ENCODE_GROUP / 2; half_width > 0; half_width /= 2) {
        if (lid < half_width) {
            for (int c = 0; c < C; ++c) {
                int i = c * GV_ENCODE_GROUP + lid;
                l_min[i] = fmin(l_min[i], l_min[i + half_width]);
                l_max[i] = fmax(l_max[i], l_max[i + half_width]);
                l_sum[i] += l_sum[i + half_width];
            }
            l_flags[lid] &= l_flags[lid + half_width];
            l_oct[lid] += l_oct[lid + half_width];
        }
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (lid < C) {
        mins[b * C + lid] = l_min[lid * GV_ENCODE_GROUP];
        maxs[b * C + lid] = l_max[lid * GV_ENCODE_GROUP];
        sums[b * C + lid] = l_sum[lid * GV_ENCODE_GROUP];
    }
    if (lid == 0) {
        flags[b] = l_flags[0];
        octave_sum[b] = l_oct[0];
    }
}
