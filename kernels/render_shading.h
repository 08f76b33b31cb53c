/* What a sample adds to its ray (OpenCL C 1.2; part of kernels/render.cl): the Lambert factor
 * of lit instances, front-to-back compositing (whole rays and segments of split ones) and the
 * --pixel ray's trace records. */
#ifndef GV_RENDER_SHADING_H
#define GV_RENDER_SHADING_H

/* Lambert factor from the density gradient in one brick (central differences over one voxel,
 * which stay inside the brick's border wherever lc is in the node). */
inline float gv_shade(GV_POOL_PARAMS, uint slot, float3 lc, float3 light, float ambient)
{
    float h = 0.5f / (float)GV_RES;
    float3 g;
    g.x = gv_sample_density(GV_POOL_ARGS, slot, lc + (float3)(h, 0, 0)) -
          gv_sample_density(GV_POOL_ARGS, slot, lc - (float3)(h, 0, 0));
    g.y = gv_sample_density(GV_POOL_ARGS, slot, lc + (float3)(0, h, 0)) -
          gv_sample_density(GV_POOL_ARGS, slot, lc - (float3)(0, h, 0));
    g.z = gv_sample_density(GV_POOL_ARGS, slot, lc + (float3)(0, 0, h)) -
          gv_sample_density(GV_POOL_ARGS, slot, lc - (float3)(0, 0, h));
    /* a flat field has no normal: fade the lighting out below a density step of 0.02 per
     * voxel, or rounding noise in near-constant regions would flip normals into speckle */
    float len = sqrt(g.x * g.x + g.y * g.y + g.z * g.z); /* length() and dot() are calls on PoCL */
    float lambert = len > 0.0f ? fmax(dot(-g / len, light), 0.0f) : 1.0f;
    return GV_LERP(1.0f, ambient + (1.0f - ambient) * lambert, clamp(len / 0.02f, 0.0f, 1.0f));
}

typedef struct {
    float T;      /* transmittance so far */
    float3 C;     /* premultiplied colour so far */
    float depth;  /* distance where 1 - T first reached the threshold, or +inf */
#ifdef GV_SPLIT_RAYS
    /* a segment of a split ray: its optical depth and rungs (gv_segment, render_types.h) */
    float tau, tau_end, rung_unit; /* rung_unit: -ln(1 - threshold) / GV_RUNGS */
    float rung[GV_RUNGS + 1];
#endif
} gv_accum;

/* Composite a segment of constant extinction sigma and transmittance trans = exp(-sigma ds):
 * exact for the segment, whatever its length. */
inline void gv_composite_seg(gv_accum *acc, float sigma, float ds, float trans, float3 c, float t_start, float thr)
{
    float alpha = 1.0f - trans;
    if (isinf(acc->depth) && 1.0f - acc->T * (1.0f - alpha) >= thr) {
        float x = sigma > 0.0f ? log(acc->T / (1.0f - thr)) / sigma : 0.0f;
        acc->depth = t_start + clamp(x, 0.0f, ds);
    }
    acc->C += acc->T * alpha * c;
    acc->T *= 1.0f - alpha;
#ifdef GV_SPLIT_RAYS
    float before = acc->tau, after = before + sigma * ds;
    if (after > before) {
        if (before == 0.0f)
            acc->rung[0] = t_start;
        /* the rungs this step climbs, each where the optical depth reaches it inside the step */
        for (uint m = (uint)fmin(before / acc->rung_unit, (float)GV_RUNGS) + 1u;
             m <= GV_RUNGS && (float)m * acc->rung_unit <= after; ++m)
            if ((float)m * acc->rung_unit > before) /* not climbed already (the division rounds) */
                acc->rung[m] = t_start + clamp(((float)m * acc->rung_unit - before) / sigma, 0.0f, ds);
        acc->tau = after;
        acc->tau_end = t_start + ds;
    }
#endif
}

inline void gv_composite(gv_accum *acc, float sigma, float ds, float3 c, float t_start, float thr)
{
    gv_composite_seg(acc, sigma, ds, exp(-sigma * ds), c, t_start, thr);
}

inline void gv_trace(__global float *trace, uint *count, float ev, float t, float lf, uint level, float3 x,
                     float d, float alpha, float ds)
{
    if (*count >= GV_TRACE_MAX)
        return;
    __global float *r = trace + 1 + (size_t)(*count) * GV_TRACE_FIELDS;
    r[0] = ev;
    r[1] = t;
    r[2] = lf;
    r[3] = (float)level;
    r[4] = x.x;
    r[5] = x.y;
    r[6] = x.z;
    r[7] = d;
    r[8] = alpha;
    r[9] = ds;
    ++*count;
}

#endif
