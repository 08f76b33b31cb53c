/* Brick uploads: a batch of staged bricks scattered into their pool slots in one launch
 * (OpenCL C 1.2), instead of one copy command per brick and channel.
 *
 * The staging buffer holds the batch's bricks one after the other, GV_STRIDE bytes apart,
 * each laid out as in the file (gv.runtime.cache: density first, colour at GV_COLOR_OFFSET;
 * voxel i = (z * GV_SIDE + y) * GV_SIDE + x, x fastest). Compile-time defines, from
 * gv.runtime.cache.BrickCache.upload_defines():
 *   GV_SIDE, GV_STRIDE        brick side in voxels (border included), bytes per staged brick
 *   GV_IMAGES                 scatter into 3D images (needs cl_khr_3d_image_writes); else a buffer
 *   GV_POOL_GX, GV_POOL_GY    slots per pool row / layer (images)
 *   GV_STAGED_DENSITY_TYPE    density as staged: 1 u8, 2 s8, 3 f16, 4 f32
 *   GV_COLOR_TYPE, GV_COLOR_OFFSET   colour (4 components) storage and byte offset; type 0: none
 */

#ifdef GV_IMAGES
#pragma OPENCL EXTENSION cl_khr_3d_image_writes : enable

/* A channel value as the image's format reads it back: unorm/snorm bytes become b / 255 and
 * max(b / 127, -1), which the image's own conversion turns back into the same byte. */
inline float gv_decode1(__global const uchar *b, uint i, int type)
{
    if (type == 1)
        return (float)b[i] * (1.0f / 255.0f);
    if (type == 2)
        return fmax((float)((__global const char *)b)[i] * (1.0f / 127.0f), -1.0f);
    if (type == 3)
        return vload_half(i, (__global const half *)b);
    return ((__global const float *)b)[i];
}

inline float4 gv_decode4(__global const uchar *b, uint i, int type)
{
    if (type == 1)
        return convert_float4(vload4(i, b)) * (1.0f / 255.0f);
    if (type == 2)
        return fmax(convert_float4(vload4(i, (__global const char *)b)) * (1.0f / 127.0f), (float4)(-1.0f));
    if (type == 3)
        return vload_half4(i, (__global const half *)b);
    return vload4(i, (__global const float *)b);
}

/* One work item per voxel (dimension 0) of each brick of the batch (dimension 1). */
__kernel void scatter_images(__global const uchar *staging, __global const uint *slots, uint n,
                             __write_only image3d_t density, __write_only image3d_t color)
{
    uint v = get_global_id(0), k = get_global_id(1);
    if (v >= GV_SIDE * GV_SIDE * GV_SIDE || k >= n)
        return;
    __global const uchar *brick = staging + (size_t)k * GV_STRIDE;
    uint slot = slots[k];
    int4 at = (int4)((int)(slot % GV_POOL_GX), (int)((slot / GV_POOL_GX) % GV_POOL_GY),
                     (int)(slot / (GV_POOL_GX * GV_POOL_GY)), 0) * GV_SIDE;
    at += (int4)((int)(v % GV_SIDE), (int)((v / GV_SIDE) % GV_SIDE), (int)(v / (GV_SIDE * GV_SIDE)), 0);
    write_imagef(density, at, (float4)(gv_decode1(brick, v, GV_STAGED_DENSITY_TYPE), 0.0f, 0.0f, 1.0f));
#if GV_COLOR_TYPE != 0
    write_imagef(color, at, gv_decode4(brick + GV_COLOR_OFFSET, v, GV_COLOR_TYPE));
#endif
}

#else

/* One work item per 16 bytes (dimension 0) of each brick of the batch (dimension 1). */
__kernel void scatter_buffer(__global const uint4 *staging, __global const uint *slots, uint n,
                             __global uint4 *pool)
{
    uint w = get_global_id(0), k = get_global_id(1);
    if (w >= GV_STRIDE / 16 || k >= n)
        return;
    pool[(size_t)slots[k] * (GV_STRIDE / 16) + w] = staging[(size_t)k * (GV_STRIDE / 16) + w];
}

#endif
