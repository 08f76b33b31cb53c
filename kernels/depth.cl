/* Batch conversion kernels: used by the tests and by hosts that convert depth buffers on
 * the device. */
#include "depth.h"

__kernel void eye_from_convention(__global const float *in, __global float *out, int convention, float zn,
                                  float zf, __global const float *ray_factor)
{
    size_t i = get_global_id(0);
    out[i] = gv_eye_depth(in[i], convention, zn, zf, ray_factor[i]);
}

__kernel void convention_from_eye(__global const float *in, __global float *out, int convention, float zn,
                                  float zf, __global const float *ray_factor)
{
    size_t i = get_global_id(0);
    out[i] = gv_depth_from_eye(in[i], convention, zn, zf, ray_factor[i]);
}
