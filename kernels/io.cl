/* Conversions between the renderer's frame (float4 premultiplied RGBA, float eye depth) and
 * the storages plugged into the I/O slots (pipelines/storage.py). One launch per transfer;
 * `bgra` swaps red and blue so BGRA storages need no host pass. */
#include "depth.h"

inline float4 gv_swap(float4 c, int bgra) { return bgra ? c.zyxw : c; }

__kernel void color_in_f32(__global const float4 *src, __global float4 *dst, int bgra)
{
    size_t i = get_global_id(0);
    dst[i] = gv_swap(src[i], bgra);
}

__kernel void color_in_u8(__global const uchar4 *src, __global float4 *dst, int bgra)
{
    size_t i = get_global_id(0);
    dst[i] = gv_swap(convert_float4(src[i]) * (1.0f / 255.0f), bgra);
}

__kernel void color_out_f32(__global const float4 *src, __global float4 *dst, int bgra)
{
    size_t i = get_global_id(0);
    dst[i] = gv_swap(src[i], bgra);
}

__kernel void color_out_u8(__global const float4 *src, __global uchar4 *dst, int bgra)
{
    size_t i = get_global_id(0);
    float4 c = clamp(gv_swap(src[i], bgra), 0.0f, 1.0f);
    dst[i] = convert_uchar4_sat_rte(c * 255.0f);
}

/* 2D images: row 0 of the frame is the top row of the image. */
__kernel void color_in_image(__read_only image2d_t src, __global float4 *dst, int width, int bgra)
{
    int x = get_global_id(0), y = get_global_id(1);
    const sampler_t s = CLK_NORMALIZED_COORDS_FALSE | CLK_ADDRESS_CLAMP_TO_EDGE | CLK_FILTER_NEAREST;
    dst[y * width + x] = gv_swap(read_imagef(src, s, (int2)(x, y)), bgra);
}

__kernel void color_out_image(__global const float4 *src, __write_only image2d_t dst, int width, int bgra)
{
    int x = get_global_id(0), y = get_global_id(1);
    write_imagef(dst, (int2)(x, y), gv_swap(src[y * width + x], bgra));
}

__kernel void depth_in(__global const float *src, __global float *dst, int convention, float zn, float zf,
                       __global const float *ray_factor)
{
    size_t i = get_global_id(0);
    dst[i] = gv_eye_depth(src[i], convention, zn, zf, ray_factor[i]);
}

__kernel void depth_out(__global const float *src, __global float *dst, int convention, float zn, float zf,
                        __global const float *ray_factor)
{
    size_t i = get_global_id(0);
    dst[i] = gv_depth_from_eye(src[i], convention, zn, zf, ray_factor[i]);
}
