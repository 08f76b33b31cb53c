/* Per-frame parameters of the cone tracer (OpenCL C 1.2).
 * Host twin: gv.runtime.structs.PARAMS_DTYPE (checked on the device by the tests). */
#ifndef GV_RENDER_TYPES_H
#define GV_RENDER_TYPES_H

typedef struct {
    float4 cam_pos;   /* 0 in the camera-relative world space of the kernel (instances carry the offset) */
    float4 cam_fwd;   /* unit view direction */
    float4 cam_right; /* scaled so that pixel x in [-1, 1] maps onto the image extent */
    float4 cam_up;    /* likewise for y */
    float4 light_dir; /* xyz: unit direction towards the light; w > 0: lighting on */
    float spread;     /* cone diameter growth per unit distance (0 for orthographic) */
    float diam0;      /* cone diameter at distance 0 (orthographic: the pixel size) */
    uint ortho;
    uint width;
    uint height;
    float step_factor;
    float lod_bias;
    float opacity_cutoff;
    float density_scale; /* extinction = density * density_scale, in 1 / world units */
    float depth_threshold;
    float ambient;
    uint frame;       /* written into the slot timestamps; starts at 1 (0 = never used) */
    uint debug_pixel; /* y * width + x of the traced pixel, or GV_NONE */
    uint max_steps;
    uint lod_min;     /* levels used are clamped to [lod_min, lod_max] */
    uint lod_max;
    uint n_instances; /* instances of the object (at least 1) */
    uint n_bvh;       /* BVH nodes over them, 0: loop over every instance (the reference) */
    uint has_limit;   /* a per-pixel ray limit (occluder distance, world units) is given */
    uint has_color_in; /* a premultiplied colour behind the volume is given */
    uint lod_nearest; /* 1: sample the nearest level only; 0: blend the two about lf */
    uint pad0, pad1, pad2; /* the float4 members align the struct to 16 bytes on every device */
} gv_render_params;

/* One segment of a split ray (runtime/segments.py), as the compositing pass reads it. A
 * segment does not know the transmittance in front of it, so besides its own depth crossing
 * it keeps where its optical depth first reached each of GV_RUNGS even parts of the depth
 * threshold's, -ln(1 - depth_threshold): the depth for any transmittance in front is read off
 * them. Host twin: gv.runtime.structs.SEGMENT_DTYPE. */
#define GV_RUNGS 32
typedef struct {
    float4 part;   /* premultiplied colour, transmittance */
    float depth;   /* where its own opacity reached the threshold (nothing in front), or +inf */
    float tau;     /* its optical depth */
    float tau_end; /* where its last absorbing step ended */
    float rung[GV_RUNGS + 1]; /* rung[m]: where its optical depth first reached m / GV_RUNGS of the
                                * threshold's; rung[0]: where it first rose above 0 (written only
                                * for the rungs reached: m <= tau / unit) */
} gv_segment;

/* --pixel trace: one record of GV_TRACE_FIELDS floats per event, the count in element 0. */
#define GV_TRACE_FIELDS 10
#define GV_TRACE_MAX 4096
#define GV_EV_SAMPLE 0.0f
#define GV_EV_EMPTY 1.0f
#define GV_EV_TERMINAL 2.0f
#define GV_EV_ZERO 3.0f /* zero blocks of a brick crossed */

#endif
