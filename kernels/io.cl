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

/* The renderer's own depth (distance along each unit ray) and eye depth, both ways, for the
 * slots' storages on the device (pipelines/pipeline.py): no round trip through the host. */
__kernel void ray_from_eye(__global const float *eye, __global float *ray, __global const float *ray_factor)
{
    size_t i = get_global_id(0);
    ray[i] = gv_depth_from_eye(eye[i], GV_DEPTH_RAY, 0.0f, 0.0f, ray_factor[i]);
}

__kernel void eye_from_ray(__global const float *ray, __global float *eye, __global const float *ray_factor)
{
    size_t i = get_global_id(0);
    eye[i] = gv_eye_depth(ray[i], GV_DEPTH_RAY, 0.0f, 0.0f, ray_factor[i]);
}

/* ‖v_e‖/|v_e3| of each pixel's camera ray (the ray_factor of the conversions above), from the
 * camera's half extents: a ray through (px, py) of the image plane has direction fwd + px·right
 * + py·up with right and up orthogonal to fwd, so its factor is √(1 + (px·|right|)² +
 * (py·|up|)²); 1 everywhere for an orthographic camera (right = up = 0 here). */
__kernel void ray_factor(__global float *factor, int width, int height, float right, float up)
{
    int x = get_global_id(0), y = get_global_id(1);
    float px = ((float)x + 0.5f) / (float)width * 2.0f - 1.0f;
    float py = 1.0f - ((float)y + 0.5f) / (float)height * 2.0f;
    factor[y * width + x] = sqrt(1.0f + px * right * px * right + py * up * py * up);
}
