/* Shared definitions for every gv kernel (OpenCL C 1.2). */
#ifndef GV_COMMON_H
#define GV_COMMON_H

/* Sentinel for "no index" in node/brick references, same as gv.format.layout.NONE. */
#define GV_NONE 0xFFFFFFFFu

/* Node kinds, same as gv.format.layout. */
#define GV_EMPTY 0u
#define GV_TERMINAL 1u
#define GV_BRICK 2u

/* Where a volume sits in its own model space and how its bricks are shaped.
 * Host twin: gv.cl.volume.VOLUME_DTYPE (checked on the device by the tests). */
typedef struct {
    float4 origin;   /* xyz: min corner of the root cube; w: unused */
    float size;      /* edge of the root cube */
    uint brick_res;  /* interior voxels per brick side */
    uint border;     /* border voxels per side */
    uint max_depth;  /* deepest level of the file */
    float4 occupied_lo; /* xyz: the box of every non-empty node, in the unit cube [0, 1]^3: */
    float4 occupied_hi; /* rays are clipped to it (outside it the volume is empty) */
    float4 occupied_sphere; /* and to this sphere (xyz: centre, the box's; w: radius) */
} gv_volume;

/* IEEE half (its 16 bits) to float with integer operations, exact for every half; the same
 * as vload_half where that is a hardware conversion (GPUs) and quicker where it is a call. */
inline float gv_half_to_float(uint h)
{
    uint em = h & 0x7fffu;
    float f = as_float(em << 13) * 0x1p112f; /* normal and subnormal halves: rebias the exponent */
    uint bits = em >= 0x7c00u ? (em << 13) | 0x7f800000u : as_uint(f); /* infinities and NaNs */
    return as_float(bits | ((h & 0x8000u) << 16));
}

/* log2(x) rounded to the nearest integer, read off the float's exponent and mantissa (the
 * halfway point is a mantissa of sqrt 2); +inf and NaN give 128 or more, 0 and denormals
 * -127: callers clamp. The render kernel's nearest level; PoCL makes log2 and floor calls. */
inline int gv_round_log2(float x)
{
    uint b = as_uint(x);
    return (int)((b >> 23) & 0xffu) - 127 + ((b & 0x7fffffu) >= 0x3504f4u ? 1 : 0);
}

/* clamp() component by component with comparisons: PoCL makes the vector clamp() a call. */
inline float3 gv_clamp3f(float3 v, float lo, float hi)
{
    return (float3)(v.x < lo ? lo : (v.x > hi ? hi : v.x), v.y < lo ? lo : (v.y > hi ? hi : v.y),
                    v.z < lo ? lo : (v.z > hi ? hi : v.z));
}

inline int3 gv_clamp3i(int3 v, int lo, int hi)
{
    return (int3)(v.x < lo ? lo : (v.x > hi ? hi : v.x), v.y < lo ? lo : (v.y > hi ? hi : v.y),
                  v.z < lo ? lo : (v.z > hi ? hi : v.z));
}

/* Adds v to the 64-bit count c[0] + 2^32 c[1]: a frame's steps can pass 2^32 (4K, long rays);
 * each add that wraps the low word carries one into the high word, so the sum is exact once
 * every add is done (no 64-bit atomics needed). */
inline void gv_add_wide(__global uint *c, uint v)
{
    uint old = atomic_add(c, v);
    if (old + v < old)
        atomic_inc(c + 1);
}

#endif
