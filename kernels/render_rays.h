/* The rays of a pass (OpenCL C 1.2; part of kernels/render.cl): the camera's ray through a
 * pixel, its depth limit and the colour behind it, the pixel written; with GV_SPLIT_RAYS, the
 * pixels of a pass's rays, the segments of each ray and their compositing (gv_resolve_ray). */
#ifndef GV_RENDER_RAYS_H
#define GV_RENDER_RAYS_H

/* The ray through the centre of pixel (x, y), in world space relative to the camera (the eye,
 * or the image plane's centre, is 0); d is a unit vector. */
inline void gv_camera_ray(__constant gv_render_params *P, uint x, uint y, float3 *o, float3 *d)
{
    float px = ((float)x + 0.5f) / (float)P->width * 2.0f - 1.0f;
    float py = 1.0f - ((float)y + 0.5f) / (float)P->height * 2.0f;
    if (P->ortho) {
        *o = P->cam_pos.xyz + px * P->cam_right.xyz + py * P->cam_up.xyz;
        *d = P->cam_fwd.xyz;
    } else {
        *o = P->cam_pos.xyz;
        *d = normalize(P->cam_fwd.xyz + px * P->cam_right.xyz + py * P->cam_up.xyz);
    }
}

/* An occluder's distance along the pixel's ray (world units): NaN, +inf, <= 0 mean none. */
inline float gv_ray_limit(__constant gv_render_params *P, __global const float *limit, uint pixel)
{
    if (!P->has_limit)
        return INFINITY;
    float l = limit[pixel];
    return (isnan(l) || l <= 0.0f) ? INFINITY : l;
}

inline void gv_start(gv_accum *acc)
{
    acc->T = 1.0f;
    acc->C = (float3)(0.0f);
    acc->depth = INFINITY;
}

/* The volume (premultiplied colour C, transmittance T) over what was behind it, if any. */
inline void gv_write_pixel(__constant gv_render_params *P, __global const float4 *color_in, __global float4 *rgba,
                           __global float *depth, uint pixel, float3 C, float T, float dep, float tlim)
{
    float4 behind = P->has_color_in ? color_in[pixel] : (float4)(0.0f);
    rgba[pixel] = (float4)(C + T * behind.xyz, 1.0f - T * (1.0f - behind.w));
    depth[pixel] = isinf(dep) ? tlim : dep;
}

/* One pixel's whole ray, written to the frame. */
inline void gv_pixel_ray(GV_SCENE_PARAMS, __global const float *limit, __global const float4 *color_in,
                         __global float4 *rgba, __global float *depth, uint pixel, gv_ray_state *R)
{
    float3 o, d;
    gv_camera_ray(P, pixel % P->width, pixel / P->width, &o, &d);
    float tlim = gv_ray_limit(P, limit, pixel);
    gv_start(&R->acc);
    R->anchor.level = GV_NONE;
    gv_trace_ray(GV_SCENE_ARGS, o, d, -INFINITY, tlim, R);
    gv_write_pixel(P, color_in, rgba, depth, pixel, R->acc.C, R->acc.T, R->acc.depth, tlim);
}

#ifdef GV_SPLIT_RAYS
/* Rays of a pass: its grid's (every pixel_stride-th pixel of every pixel_stride-th row) or
 * the pixels a fill pass listed (the count first; runtime/subsample.py). */
inline uint gv_pass_rays(__constant gv_render_params *P, __global const uint *pixel_list, uint stride, uint from_list)
{
    if (from_list)
        return pixel_list[0];
    return ((P->width + stride - 1u) / stride) * ((P->height + stride - 1u) / stride);
}

inline uint gv_ray_pixel(__constant gv_render_params *P, __global const uint *pixel_list, uint stride,
                         uint from_list, uint r)
{
    if (from_list)
        return pixel_list[1u + r];
    uint cols = (P->width + stride - 1u) / stride;
    return (r / cols) * stride * P->width + (r % cols) * stride;
}

/* World distances over which the ray can meet an instance before tlim: the hull of the
 * instances' spans (the loop over them), or the BVH's root box. */
inline float2 gv_ray_extent(GV_SCENE_PARAMS, float3 o, float3 d, float tlim)
{
    float2 e;
    if (!GV_USE_BVH(P)) {
        e = (float2)(INFINITY, -INFINITY);
        for (uint i = 0u; i < P->n_instances; ++i) {
            float3 uo, ud;
            float2 span = gv_instance_ray(V, instances + i, o, d, &uo, &ud) * instances[i].translate.w;
            if (span.x < span.y) {
                e.x = fmin(e.x, span.x);
                e.y = fmax(e.y, span.y);
            }
        }
    } else {
        e = gv_box_span(bvh, o, gv_box_inv_dir(d));
    }
    return (float2)(e.x, fmin(e.y, tlim));
}

/* Segment k of `count` of a ray of extent e: [wa, wb) of an even split of the extent, the
 * first from -inf and the last to +inf (together they cover the ray). (+inf, +inf), nothing,
 * for all but the first where the extent is empty. */
inline float2 gv_segment_window(float2 e, uint k, uint count)
{
    if (!(e.x < e.y))
        return k == 0u ? (float2)(-INFINITY, INFINITY) : (float2)(INFINITY);
    float len = e.y - e.x;
    float wa = k == 0u ? -INFINITY : e.x + len * ((float)k / (float)count);
    float wb = k + 1u == count ? INFINITY : e.x + len * ((float)(k + 1u) / (float)count);
    return (float2)(wa, wb);
}

/* Segment k of the pixel's ray split in `count`, into its record. */
inline void gv_segment_ray(GV_SCENE_PARAMS, __global const float *limit, uint pixel, uint k, uint count,
                           __global gv_segment *out, gv_ray_state *R)
{
    float3 o, d;
    gv_camera_ray(P, pixel % P->width, pixel / P->width, &o, &d);
    float tlim = gv_ray_limit(P, limit, pixel);
    float2 w = gv_segment_window(gv_ray_extent(GV_SCENE_ARGS, o, d, tlim), k, count);
    gv_start(&R->acc);
    R->acc.tau = 0.0f;
    R->acc.tau_end = INFINITY;
    R->acc.rung_unit = -log(1.0f - P->depth_threshold) / (float)GV_RUNGS;
    R->anchor.level = GV_NONE;
    if (w.x < w.y)
        gv_trace_ray(GV_SCENE_ARGS, o, d, w.x, fmin(tlim, w.y), R);
    out->part = (float4)(R->acc.C, R->acc.T);
    out->depth = R->acc.depth;
    out->tau = R->acc.tau;
    out->tau_end = R->acc.tau_end;
    /* only the rungs climbed (m * rung_unit <= tau; rung 0 where tau > 0) are written, and read */
    if (R->acc.tau > 0.0f)
        for (uint m = 0u; m <= GV_RUNGS && (float)m * R->acc.rung_unit <= R->acc.tau; ++m)
            out->rung[m] = R->acc.rung[m];
}

/* Where a segment's optical depth reaches tau (in front of it, the rest of the threshold's):
 * between the rungs about it, linear in the optical depth, as within a step of one extinction
 * (exact where both rungs lie in one such stretch; else off by less than their distance). */
inline float gv_rung_depth(__global const gv_segment *g, float tau, float unit)
{
    if (!(g->tau > 0.0f))
        return INFINITY; /* nothing absorbed (not reached: the threshold was met in front) */
    uint m = min((uint)(tau / unit), GV_RUNGS - 1u);
    /* the rungs it climbed, as gv_composite_seg wrote them; above the last one, up to where its
     * optical depth ends */
    bool low = (float)m * unit <= g->tau, top = (float)(m + 1u) * unit > g->tau;
    float lo_t = g->rung[low ? m : 0u], lo_tau = low ? (float)m * unit : 0.0f;
    float hi_t = top ? g->tau_end : g->rung[m + 1u], hi_tau = top ? g->tau : (float)(m + 1u) * unit;
    return lo_t + (hi_t - lo_t) * clamp((tau - lo_tau) / fmax(hi_tau - lo_tau, 1e-30f), 0.0f, 1.0f);
}

/* A pixel's segments composited in order, up to the opacity cutoff. The depth is in the first
 * segment that takes the opacity to the threshold: its own crossing where nothing lay in front
 * of it, else read off its rungs for the transmittance in front. */
inline void gv_resolve_ray(__constant gv_render_params *P, __global const float *limit,
                           __global const float4 *color_in, __global float4 *rgba, __global float *depth,
                           __global const gv_segment *seg, uint pixel, uint count)
{
    float T = 1.0f, dep = INFINITY;
    float3 C = (float3)(0.0f);
    for (uint k = 0u; k < count; ++k) {
        __global const gv_segment *g = seg + k;
        float4 part = g->part;
        if (isinf(dep) && 1.0f - T * part.w >= P->depth_threshold) {
            float unit = -log(1.0f - P->depth_threshold) / (float)GV_RUNGS;
            /* the optical depth left to the threshold: all of it (T = 1) is the segment's own */
            dep = T == 1.0f && !isinf(g->depth) ? g->depth : gv_rung_depth(g, unit * (float)GV_RUNGS + log(T), unit);
        }
        C += T * part.xyz;
        T *= part.w;
        if (1.0f - T >= P->opacity_cutoff)
            break;
    }
    gv_write_pixel(P, color_in, rgba, depth, pixel, C, T, dep, gv_ray_limit(P, limit, pixel));
}
#endif

#endif
