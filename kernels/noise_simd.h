/* noise.h's gradient noise for eight points at once, in OpenCL vector types.
 *
 * A CPU OpenCL compiler (PoCL) runs a work-item's code as scalar instructions when it holds
 * a data-dependent loop such as the fractal sum with early termination; written on float8 the
 * same arithmetic becomes SIMD instructions. Every lane computes exactly what gv_noise_q and
 * gv_noise_octave compute, operation for operation (the same expressions, so the same fused
 * multiply-adds), so results are the same bits (tests/test_bake_pipeline.py compares them).
 * The permutation is read lane by lane: OpenCL C has no gather.
 */
#ifndef GV_NOISE_SIMD_H
#define GV_NOISE_SIMD_H

#include "noise.h"

inline float8 gv_noise_fade8(float8 t)
{
    return t * t * t * (t * (t * 6.0f - 15.0f) + 10.0f);
}

inline float8 gv_noise_grad8(uint8 h, float8 x, float8 y, float8 z)
{
    h &= 15u;
    float8 u = select(y, x, h < 8u);
    float8 v = select(select(z, x, (h == 12u) | (h == 14u)), y, h < 4u);
    return select(u, -u, (h & 1u) != 0u) + select(v, -v, (h & 2u) != 0u);
}

inline uint8 gv_perm8(GV_NOISE_AS const uchar *P, uint8 i)
{
    i &= 255u;
    return (uint8)(P[i.s0], P[i.s1], P[i.s2], P[i.s3], P[i.s4], P[i.s5], P[i.s6], P[i.s7]);
}

inline float8 gv_noise_frac8(ulong8 u)
{
    return convert_float8(convert_uint8(u >> 32) & 0xFFFFFFu) * 0x1p-24f;
}

inline float8 gv_noise_q8(GV_NOISE_AS const uchar *P, ulong8 ux, ulong8 uy, ulong8 uz)
{
    uint8 X = convert_uint8(ux >> 56), Y = convert_uint8(uy >> 56), Z = convert_uint8(uz >> 56);
    float8 x = gv_noise_frac8(ux), y = gv_noise_frac8(uy), z = gv_noise_frac8(uz);
    float8 u = gv_noise_fade8(x), v = gv_noise_fade8(y), w = gv_noise_fade8(z);
    uint8 A = gv_perm8(P, X) + Y, B = gv_perm8(P, X + 1u) + Y;
    uint8 AA = gv_perm8(P, A) + Z, AB = gv_perm8(P, A + 1u) + Z;
    uint8 BA = gv_perm8(P, B) + Z, BB = gv_perm8(P, B + 1u) + Z;
    float8 x1 = x - 1.0f, y1 = y - 1.0f, z1 = z - 1.0f;
    float8 n000 = gv_noise_grad8(gv_perm8(P, AA), x, y, z);
    float8 n100 = gv_noise_grad8(gv_perm8(P, BA), x1, y, z);
    float8 n010 = gv_noise_grad8(gv_perm8(P, AB), x, y1, z);
    float8 n110 = gv_noise_grad8(gv_perm8(P, BB), x1, y1, z);
    float8 n001 = gv_noise_grad8(gv_perm8(P, AA + 1u), x, y, z1);
    float8 n101 = gv_noise_grad8(gv_perm8(P, BA + 1u), x1, y, z1);
    float8 n011 = gv_noise_grad8(gv_perm8(P, AB + 1u), x, y1, z1);
    float8 n111 = gv_noise_grad8(gv_perm8(P, BB + 1u), x1, y1, z1);
    float8 nx00 = mix(n000, n100, u), nx10 = mix(n010, n110, u);
    float8 nx01 = mix(n001, n101, u), nx11 = mix(n011, n111, u);
    return mix(mix(nx00, nx10, v), mix(nx01, nx11, v), w);
}

inline float8 gv_noise_octave8(GV_NOISE_AS const gv_noise *nz, ulong8 x, ulong8 y, ulong8 z, int i)
{
    GV_NOISE_AS const ulong *o = nz->offset + 3 * i;
    return gv_noise_q8(nz->perm, (x << i) + o[0], (y << i) + o[1], (z << i) + o[2]);
}

#endif
