/* Trilinear sampling of one resident brick (OpenCL C 1.2).
 *
 * Compile-time defines (from gv.runtime.cache.BrickPool.defines()):
 *   GV_RES          interior voxels per brick side;  GV_SIDE = GV_RES + 2 (1-voxel border)
 *   GV_FILTER_SW    software trilinear over a byte buffer; otherwise 3D images + CLK_FILTER_LINEAR
 *   GV_POOL_GX/GY   slots per pool row / layer (image pools)
 *   GV_SLOT_STRIDE  bytes per slot (buffer pools); GV_COLOR_OFFSET: start of the colour block
 *   GV_DENSITY_TYPE, GV_COLOR_TYPE  channel storage: 1 u8, 2 s8, 3 f16, 4 f32 (colour 0: none)
 *
 * Both pools come with `zmask`, the zero-block mask of each slot (gv.runtime.zero_blocks).
 *
 * `lc` is the position inside the node's cube, [0, 1]^3 (up to half a voxel beyond, for
 * gradients). Voxel v of the brick has its centre at lc (v + 1/2) / GV_RES and the border
 * voxels v = -1 and v = GV_RES continue the neighbour's lattice, so reading only this brick
 * is seamless across brick faces.
 */
#ifndef GV_RENDER_SAMPLE_H
#define GV_RENDER_SAMPLE_H

typedef struct {
    float d;  /* density */
    float3 c; /* emission colour (linear RGB) */
} gv_samp;

/* mix(a, b, t) by its definition: PoCL makes mix() a call */
#define GV_LERP(a, b, t) ((a) + ((b) - (a)) * (t))

#ifdef GV_FILTER_SW

#define GV_POOL_PARAMS __global const uchar *pool, __global const uint2 *zmask
#define GV_POOL_ARGS pool, zmask

#if GV_DENSITY_TYPE == 1
#define GV_LOAD_D(b, i) ((float)(b)[i] * (1.0f / 255.0f))
#elif GV_DENSITY_TYPE == 2
#define GV_LOAD_D(b, i) fmax((float)((__global const char *)(b))[i] * (1.0f / 127.0f), -1.0f)
#elif GV_DENSITY_TYPE == 3 && defined(GV_HALF_BITS)
/* on CPUs (PoCL) vload_half is a call: 9 % of a frame at step 2 */
#define GV_LOAD_D(b, i) gv_half_to_float(((__global const ushort *)(b))[i])
#elif GV_DENSITY_TYPE == 3
#define GV_LOAD_D(b, i) vload_half((i), (__global const half *)(b))
#else
#define GV_LOAD_D(b, i) (((__global const float *)(b))[i])
#endif

/* byte colours are read a byte at a time: PoCL makes vload3 a call (8 % of a frame) */
#define GV_BYTES3(p) ((float3)((float)(p)[0], (float)(p)[1], (float)(p)[2]))
#if GV_COLOR_TYPE == 1
#define GV_LOAD_C(b, i) (GV_BYTES3((b) + GV_COLOR_OFFSET + 4 * (i)) * (1.0f / 255.0f))
#elif GV_COLOR_TYPE == 2
#define GV_LOAD_C(b, i) \
    fmax(GV_BYTES3((__global const char *)(b) + GV_COLOR_OFFSET + 4 * (i)) * (1.0f / 127.0f), -1.0f)
#elif GV_COLOR_TYPE == 3
#define GV_LOAD_C(b, i) vload_half4((i), (__global const half *)((b) + GV_COLOR_OFFSET)).xyz
#elif GV_COLOR_TYPE == 4
#define GV_LOAD_C(b, i) vload4((i), (__global const float *)((b) + GV_COLOR_OFFSET)).xyz
#else
#define GV_LOAD_C(b, i) ((float3)(1.0f))
#endif

/* Trilinear from the 8 voxels LOAD(b, i + ...) about a point: seven linear interpolations (x,
 * then y, then z) rather than eight weights of three factors, a quarter of the arithmetic. */
#define GV_DY GV_SIDE
#define GV_DZ (GV_SIDE * GV_SIDE)
#define GV_TRILERP(LOAD, b, i, f)                                                                \
    GV_LERP(GV_LERP(GV_LERP(LOAD(b, i), LOAD(b, i + 1), f.x),                                      \
                    GV_LERP(LOAD(b, i + GV_DY), LOAD(b, i + GV_DY + 1), f.x), f.y),                \
            GV_LERP(GV_LERP(LOAD(b, i + GV_DZ), LOAD(b, i + GV_DZ + 1), f.x),                      \
                    GV_LERP(LOAD(b, i + GV_DZ + GV_DY), LOAD(b, i + GV_DZ + GV_DY + 1), f.x), f.y), \
            f.z)

/* Index of the first of the 8 voxels about lc in a slot, and the fractions towards the others. */
inline int gv_voxel_corner(float3 lc, float3 *f)
{
    /* index space: voxel index i (border included) has its centre at q = i */
    float3 q = gv_clamp3f(lc, -0.5f / GV_RES, 1.0f + 0.5f / GV_RES) * (float)GV_RES + 0.5f;
    int3 i0 = gv_clamp3i(convert_int3(q), 0, GV_SIDE - 2);
    *f = q - convert_float3(i0);
    return (i0.z * GV_SIDE + i0.y) * GV_SIDE + i0.x;
}

inline gv_samp gv_sample_brick(GV_POOL_PARAMS, uint slot, float3 lc)
{
    __global const uchar *b = pool + (size_t)slot * GV_SLOT_STRIDE;
    float3 f;
    int i = gv_voxel_corner(lc, &f);
    gv_samp s;
    s.d = GV_TRILERP(GV_LOAD_D, b, i, f);
    s.c = GV_TRILERP(GV_LOAD_C, b, i, f);
    return s;
}

/* The density alone (gradients for shading): PoCL does not drop the unused colour reads of
 * gv_sample_brick, which it keeps as a call. */
inline float gv_sample_density(GV_POOL_PARAMS, uint slot, float3 lc)
{
    __global const uchar *b = pool + (size_t)slot * GV_SLOT_STRIDE;
    float3 f;
    int i = gv_voxel_corner(lc, &f);
    return GV_TRILERP(GV_LOAD_D, b, i, f);
}

#else /* hardware trilinear filtering of 3D images */

#define GV_POOL_PARAMS __read_only image3d_t dens_img, __read_only image3d_t color_img, __global const uint2 *zmask
#define GV_POOL_ARGS dens_img, color_img, zmask

__constant sampler_t gv_linear = CLK_NORMALIZED_COORDS_FALSE | CLK_ADDRESS_CLAMP_TO_EDGE | CLK_FILTER_LINEAR;

/* Image coordinates of lc in a slot: texel i holds voxel i - 1 and has its centre at i + 1/2. */
inline float4 gv_image_coord(uint slot, float3 lc)
{
    float3 base = (float3)((float)(slot % GV_POOL_GX), (float)((slot / GV_POOL_GX) % GV_POOL_GY),
                           (float)(slot / (GV_POOL_GX * GV_POOL_GY))) * (float)GV_SIDE;
    float3 p = base + clamp(lc, -0.5f / GV_RES, 1.0f + 0.5f / GV_RES) * (float)GV_RES + 1.0f;
    return (float4)(p, 0.0f);
}

inline gv_samp gv_sample_brick(GV_POOL_PARAMS, uint slot, float3 lc)
{
    float4 coord = gv_image_coord(slot, lc);
    gv_samp s;
    s.d = read_imagef(dens_img, gv_linear, coord).x;
#if GV_COLOR_TYPE != 0
    s.c = read_imagef(color_img, gv_linear, coord).xyz;
#else
    s.c = (float3)(1.0f);
#endif
    return s;
}

inline float gv_sample_density(GV_POOL_PARAMS, uint slot, float3 lc)
{
    return read_imagef(dens_img, gv_linear, gv_image_coord(slot, lc)).x;
}

#endif

#endif
