/* A ray through the instances (OpenCL C 1.2; part of kernels/render.cl): the march in one
 * instance's unit cube (steps, their refinement, empty and terminal nodes crossed in one step),
 * and the instances in the order the ray enters them, looped over or through a BVH. */
#ifndef GV_RENDER_MARCH_H
#define GV_RENDER_MARCH_H

#define GV_LONG_STEPS_ABOVE 2.0f /* step factor above which steps cross brick faces */
/* Above that factor, a step is taken again at half its length, down to GV_LONG_STEPS_ABOVE
 * voxels, when its opacity differs from the opacity the previous sample's extinction gives the
 * same length by more than this, weighted by the transmittance in front of it:
 * T * |exp(-sigma_prev * ds) - exp(-sigma * ds)|, about what taking the step at the wrong depth
 * would change in the pixel. The length doubles back, step by step, where the field is smooth.
 * Long steps are then spent where the medium changes little: without it, a step of 8 voxels
 * lands anywhere in a thin shell and its colour is that of a random depth in it. Weighting by
 * what the step can still change leaves deep and saturated steps long (the fast settings took
 * 15 % fewer steps, at 31.00 against 31.11 dB, than with the optical depth jump
 * |sigma - sigma_prev| * ds); 0.05 gave the best trade of the values measured (docs/GUIDE.md). */
#define GV_REFINE_TAU 0.05f

/* Everything one ray carries from instance to instance. Its fields are every work item's
 * registers: the kernel uses 127 (the H100 compiler's report), and two more fields (a step budget
 * and a flag) made the frames that fill an H200 17-19 % slower (bench/RESULTS.md). */
typedef struct {
    gv_accum acc;
    uint hits, misses, n_trace;
    uint steps; /* march iterations: the work of the ray, free of timing noise */
    bool tracing;
    gv_anchor anchor; /* the tree is the same in every instance: it serves them all */
} gv_ray_state;

/* The ray (o, d) (camera-relative world space, d unit) in instance I's unit cube:
 * uo + ud·t for t in model units; returns the model-space span [t0, t1] (empty if t0 >= t1)
 * over which it crosses the occupied box and sphere (outside them every node is empty). */
inline float2 gv_instance_ray(__constant gv_volume *V, __global const gv_instance *I, float3 o, float3 d,
                              float3 *uo, float3 *ud)
{
    float sc = I->translate.w;
    float3 rel = o - I->translate.xyz;
    float3 om = (float3)(dot(I->inv_rot0.xyz, rel), dot(I->inv_rot1.xyz, rel), dot(I->inv_rot2.xyz, rel)) / sc;
    float3 dm = (float3)(dot(I->inv_rot0.xyz, d), dot(I->inv_rot1.xyz, d), dot(I->inv_rot2.xyz, d));
    *uo = om / V->size; /* the host folded the file's origin into the translation, in float64 */
    float3 u_d = dm / V->size;
    /* no zero components: 0 * inf would make the slab test NaN on a face */
    *ud = select(u_d, copysign((float3)(1e-30f), u_d), fabs(u_d) < (float3)(1e-30f));
    float3 inv_ud = 1.0f / *ud;
    float3 ta = (V->occupied_lo.xyz - *uo) * inv_ud, tb = (V->occupied_hi.xyz - *uo) * inv_ud;
    float3 tmin = fmin(ta, tb), tmax = fmax(ta, tb);
    float2 span = (float2)(fmax(fmax(fmax(tmin.x, tmin.y), tmin.z), 0.0f), fmin(fmin(tmax.x, tmax.y), tmax.z));
    /* the sphere, from the ray's closest approach to its centre (no cancellation between
     * large terms); widened by the rounding of that point, which grows with the distance */
    float3 w = *uo - V->occupied_sphere.xyz;
    float a = dot(*ud, *ud);
    float tc = -dot(w, *ud) / a;
    float3 q = w + *ud * tc;
    float r = V->occupied_sphere.w * (1.0f + 1e-5f) + 1e-5f * length(w);
    float h2 = (r * r - dot(q, q)) / a;
    if (!(h2 >= 0.0f))
        return (float2)(1.0f, 0.0f);
    float h = sqrt(h2);
    return (float2)(fmax(span.x, tc - h), fmin(span.y, tc + h));
}

/* World-space entry distance of the ray into instance I, +inf if it misses, starts beyond tlim
 * or leaves it by wa (the start of the ray's segment; -inf for a whole ray). */
inline float gv_instance_entry(__constant gv_volume *V, __global const gv_instance *I, float3 o, float3 d, float tlim,
                               float wa)
{
    float3 uo, ud;
    float2 span = gv_instance_ray(V, I, o, d, &uo, &ud) * I->translate.w;
    return (span.x < span.y && span.x < tlim && span.y > wa) ? span.x : INFINITY;
}

/* March one instance front to back, compositing into R->acc, from world distance wa (-inf:
 * its entry) up to tlim. */
inline void gv_march(__constant gv_render_params *P, __constant gv_volume *V, __global const gv_rnode *nodes,
                     GV_POOL_PARAMS, __global const gv_instance *I, float3 o, float3 d, float wa, float tlim,
                     __global uint *slot_time, __global uint *requests, __global float *trace, gv_ray_state *R)
{
    float3 uo, ud;
    float2 span = gv_instance_ray(V, I, o, d, &uo, &ud);
    float sc = I->translate.w; /* world units per model unit */
    float t0 = fmax(span.x, wa / sc), t1 = fmin(span.y, tlim / sc);
    if (!(t0 < t1))
        return;
    float3 inv_ud = 1.0f / ud;
    uint octant = (ud.x < 0.0f ? 1u : 0u) | (ud.y < 0.0f ? 2u : 0u) | (ud.z < 0.0f ? 4u : 0u);
    float size = V->size;
    float res = (float)V->brick_res;
    float ext = P->density_scale * I->color.w * sc; /* extinction per model unit per unit density */
    float3 tint = I->color.xyz;
    bool lit = GV_LIT(P, I);
    float3 light = (float3)(dot(I->inv_rot0.xyz, P->light_dir.xyz), dot(I->inv_rot1.xyz, P->light_dir.xyz),
                            dot(I->inv_rot2.xyz, P->light_dir.xyz));
    /* march from the entry point: keeps precision when the camera is far away */
    float3 ub = uo + ud * t0;
    float L = t1 - t0;
    float s = 0.0f;
    float thr = P->depth_threshold;
    /* the last descent, reused while the ray stays in the same finest cell at the same
     * levels: consecutive steps mostly do, and the path is a function of that cell */
    gv_path path;
    path.level_b = 0u;
    uint path_la = GV_NONE, path_lb = GV_NONE;
    int3 path_cell = (int3)(-1);
    float shrink = 1.0f;     /* this step's length over the step factor's (refinement) */
    float sigma_prev = 0.0f; /* extinction of the last step composited (0 before the box: empty) */
    /* exp(-sigma_prev * ds_prev) of the last sample composited, ds_prev < 0 when the last step
     * was not a sample: a step as long as the last one reuses it in the refinement test */
    float trans_prev = 1.0f, ds_prev = -1.0f;
    uint step = 0u;
    for (; s < L && step < P->max_steps; ++step) {
        float tcam = t0 + s;
        /* the cone's diameter is a world length; in model units it shrinks with the scale */
        float diam = (P->diam0 + P->spread * tcam * sc) / sc;
        float lf, x = size / (res * P->lod_bias * diam);
        if (GV_LOD_NEAREST(P)) { /* one brick per sample, not two */
            lf = (float)clamp(gv_round_log2(x), (int)P->lod_min, (int)P->lod_max);
        } else {
            lf = log2(x);
            lf = clamp(isnan(lf) ? (float)P->lod_max : lf, (float)P->lod_min, (float)P->lod_max);
        }
        uint la = (uint)lf;
        float frac = GV_LOD_NEAREST(P) ? 0.0f : lf - (float)la; /* lf is whole where nearest */
        uint lb = (frac > 0.0f && la < P->lod_max) ? la + 1u : la;
        if (lb == la)
            frac = 0.0f;
        /* nodes are looked up a hair ahead of s, so that a segment ending exactly on a
         * face finds the next node while segments still start and end exactly on faces */
        float eps = fmax(1e-4f * size / (float)(1u << lb), 2.4e-7f * (s + size));
        float3 u = ub + ud * (s + eps);
        if (la != path_la || lb != path_lb || !gv_same_cell(gv_cell(u, path.level_b), path_cell)) {
            path = gv_descend(nodes, u, la, lb, &R->anchor);
            path_la = la;
            path_lb = lb;
            path_cell = gv_cell(u, path.level_b);
        }

        if (path.region != GV_NONE) {
            gv_rnode n = nodes[path.region];
            sigma_prev = GV_NODE_KIND(n) == GV_TERMINAL ? fmax(n.density, 0.0f) * ext : 0.0f;
            ds_prev = -1.0f;
            /* an empty node crosses the empty cube ahead of it in one step, a terminal node the
             * cube of its value ahead of it */
            uint run = GV_NODE_RUN(n, octant);
            float ds = fmin(eps + (run > 0u ? gv_exit_run(u, ud, inv_ud, path.level_b, (float)run)
                                            : gv_exit(u, inv_ud, path.level_b)),
                            L - s);
            float dens = 0.0f;
            if (GV_NODE_KIND(n) == GV_TERMINAL) {
                gv_samp c = gv_const(n);
                dens = c.d;
                gv_composite(&R->acc, fmax(c.d, 0.0f) * ext / sc, ds * sc, c.c * tint, tcam * sc, thr);
            }
            if (GV_TRACING(R))
                gv_trace(trace, &R->n_trace, GV_NODE_KIND(n) == GV_TERMINAL ? GV_EV_TERMINAL : GV_EV_EMPTY,
                         tcam * sc, lf, path.level_b, V->origin.xyz + (ub + ud * s) * size, dens, 1.0f - R->acc.T,
                         ds * sc);
            s += ds;
        } else {
            float run = 0.0f;
#ifdef GV_ZERO_BLOCKS
            /* only for steps no longer than a block: a longer step gains nothing from the jump
             * (PoCL, step factor 8: 34 ms with steps alone, 42 ms with jumps) */
            if (P->step_factor * shrink <= (float)(GV_RES / 4))
                run = gv_zero_run(nodes, GV_POOL_ARGS, path, frac, ub, ud, inv_ud, s, eps, L, P->frame, slot_time,
                                  &R->hits);
#endif
            if (run > 0.0f) {
                if (GV_TRACING(R))
                    gv_trace(trace, &R->n_trace, GV_EV_ZERO, tcam * sc, lf, path.level_b,
                             V->origin.xyz + (ub + ud * s) * size, 0.0f, 1.0f - R->acc.T, run * sc);
                s += run;
                sigma_prev = 0.0f;
                ds_prev = -1.0f;
                continue;
            }
            /* step from the voxel size of the finest level actually sampled */
            float lev = fmin(lf, (float)path.level_b);
            float factor = P->step_factor * shrink;
            /* lev is a whole level unless it is lf unclamped, whose voxel is the LOD-biased
             * cone diameter: no exp2 (a call on PoCL) */
            uint lev_i = (uint)lev;
            float voxel = (float)lev_i == lev ? size / (res * (float)(1u << lev_i)) : P->lod_bias * diam;
            float ds_want = factor * voxel;
            /* a step ends at the latest on the face of the finest node sampled */
            float ds_face = eps + gv_exit(u, inv_ud, path.level_b);
            float ds = fmin(fmin(ds_want, ds_face), L - s);
            float3 um = ub + ud * (s + 0.5f * ds);
            /* Above step factor 2 (speed settings) a step keeps its length across the face
             * into a neighbouring brick node, sampled at its midpoint: otherwise every step
             * would end on the face of a node of res..2 res voxels, and step factors beyond
             * a few voxels would buy nothing. Where the midpoint lies in an empty or terminal
             * node the step still ends on the face, so those stay exact. */
            gv_path sp = path;
            if (factor > GV_LONG_STEPS_ABOVE && ds_want > ds_face) {
                float dl = fmin(ds_want, L - s);
                float3 um2 = ub + ud * (s + 0.5f * dl);
                /* a midpoint still in the cell of the start has the same nodes */
                bool same = gv_same_cell(gv_cell(um2, path.level_b), path_cell);
                gv_path pm = same ? path : gv_descend(nodes, um2, la, lb, &R->anchor);
                if (pm.region == GV_NONE) {
                    sp = pm;
                    ds = dl;
                    um = um2;
                    /* the next step mostly starts in the cell of this midpoint */
                    path = pm;
                    path_cell = gv_cell(um2, pm.level_b);
                }
            }
            uint slot_a = GV_NONE, slot_b;
            gv_samp sm;
            bool zero = false;
#ifdef GV_ZERO_BLOCKS
            zero = gv_zero_sample(nodes, GV_POOL_ARGS, sp, frac, um, P->frame, slot_time, &R->hits);
#endif
            if (zero) {
                sm.d = 0.0f;
                sm.c = (float3)(0.0f);
            } else {
                gv_samp sa = gv_node_sample(nodes, GV_POOL_ARGS, sp.na, sp.ba, um, P->frame, slot_time, requests,
                                            &R->hits, &R->misses, &slot_a);
                sm = sa;
                if (frac > 0.0f && sp.nb != sp.na) {
                    gv_samp sb = gv_node_sample(nodes, GV_POOL_ARGS, sp.nb, sp.bb, um, P->frame, slot_time,
                                                requests, &R->hits, &R->misses, &slot_b);
                    sm.d = GV_LERP(sa.d, sb.d, frac);
                    sm.c = GV_LERP(sa.c, sb.c, frac);
                }
            }
            float sigma = fmax(sm.d, 0.0f) * ext;
            float trans = sigma > 0.0f ? exp(-sigma * ds) : 1.0f;
            if (factor > GV_LONG_STEPS_ABOVE) {
                float trans_was = sigma_prev > 0.0f ? (ds == ds_prev ? trans_prev : exp(-sigma_prev * ds)) : 1.0f;
                if (R->acc.T * fabs(trans_was - trans) > GV_REFINE_TAU) {
                    shrink *= 0.5f; /* nothing composited: the same start, half the length */
                    continue;
                }
            }
            shrink = fmin(1.0f, 2.0f * shrink);
            sigma_prev = sigma;
            trans_prev = trans;
            ds_prev = ds;
            float3 c = sm.c * tint;
            if (lit && slot_a != GV_NONE && sigma > 0.0f) {
                uint lvl = GV_NODE_LEVEL(nodes[nodes[sp.na].slot == slot_a ? sp.na : sp.ba]);
                c *= gv_shade(GV_POOL_ARGS, slot_a, gv_local(um, lvl), light, P->ambient);
            }
            /* composited in world units: the depth found is a world distance */
            gv_composite_seg(&R->acc, sigma / sc, ds * sc, trans, c, tcam * sc, thr);
            if (GV_TRACING(R))
                gv_trace(trace, &R->n_trace, GV_EV_SAMPLE, (tcam + 0.5f * ds) * sc, lf, path.level_b,
                         V->origin.xyz + um * size, sm.d, 1.0f - R->acc.T, ds * sc);
            s += ds;
        }
        if (1.0f - R->acc.T >= P->opacity_cutoff) {
            ++step;
            break;
        }
    }
    R->steps += step; /* once per instance, not through R at every iteration */
}

/* 1 / d for the slab tests, with no zero components (0 * inf would make them NaN on a face). */
inline float3 gv_box_inv_dir(float3 d)
{
    return 1.0f / select(d, copysign((float3)(1e-30f), d), fabs(d) < (float3)(1e-30f));
}

/* Slab test of a BVH box: (entry, exit) world distances along the ray, entry clamped at 0. */
inline float2 gv_box_span(__global const gv_bvh_node *b, float3 o, float3 inv_d)
{
    float3 ta = (b->lo.xyz - o) * inv_d, tb = (b->hi.xyz - o) * inv_d;
    float3 tmin = fmin(ta, tb), tmax = fmax(ta, tb);
    return (float2)(fmax(fmax(fmax(tmin.x, tmin.y), tmin.z), 0.0f), fmin(fmin(tmax.x, tmax.y), tmax.z));
}

/* Whether a box can hold an instance entered at or after `after` and before `before`
 * (and before tlim). Box and instance distances are rounded differently, so the box is
 * widened by a relative margin: keeping a box too many costs a test, pruning one too many
 * would lose an instance. */
inline bool gv_box_useful(float2 span, float after, float before, float tlim)
{
    float margin = 1e-5f * fabs(span.y) + 1e-30f;
    return span.x <= span.y + margin && span.x < tlim && span.y + margin >= after && span.x - margin <= before;
}

#define GV_BVH_STACK 64
#define GV_BATCH 8 /* instances ordered per BVH pass */

/* What every ray of a frame reads and writes, as parameters and as arguments. */
#define GV_SCENE_PARAMS                                                                                        \
    __constant gv_render_params *P, __constant gv_volume *V, __global const gv_rnode *nodes, GV_POOL_PARAMS,   \
        __global const gv_instance *instances, __global const gv_bvh_node *bvh, __global uint *slot_time,     \
        __global uint *requests, __global float *trace
#define GV_SCENE_ARGS P, V, nodes, GV_POOL_ARGS, instances, bvh, slot_time, requests, trace

/* Trace the ray (o, d) through every instance it meets from world distance wa (-inf: its
 * start) up to tlim, front to back, compositing into R->acc. */
inline void gv_trace_ray(GV_SCENE_PARAMS, float3 o, float3 d, float wa, float tlim, gv_ray_state *R)
{
    bool done = false;
    if (!GV_USE_BVH(P)) {
        /* the seed's prototype: every instance for every ray (the reference), front to
         * back by entry distance, ties in index order */
        float last_t = -1.0f;
        uint last_i = GV_NONE;
        while (!done) {
            float best_t = INFINITY;
            uint best_i = GV_NONE;
            for (uint i = 0u; i < P->n_instances; ++i) {
                float t = gv_instance_entry(V, instances + i, o, d, tlim, wa);
                bool after = t > last_t || (t == last_t && (last_i == GV_NONE || i > last_i));
                if (after && (t < best_t || (t == best_t && i < best_i))) {
                    best_t = t;
                    best_i = i;
                }
            }
            if (best_i == GV_NONE || isinf(best_t))
                break;
            gv_march(P, V, nodes, GV_POOL_ARGS, instances + best_i, o, d, wa, tlim, slot_time, requests, trace, R);
            last_t = best_t;
            last_i = best_i;
            done = 1.0f - R->acc.T >= P->opacity_cutoff;
        }
        return;
    }
    /* BVH over the instance boxes. Sibling boxes may overlap, so the order of the
     * traversal is not the order along the ray: each pass collects the GV_BATCH
     * nearest instances entered after the last one marched (by entry distance, ties
     * by index, as the loop above), pruning boxes that start beyond the batch's
     * farthest, then marches them in order. Rays usually end within the first pass. */
    float3 inv_d = gv_box_inv_dir(d);
    float last_t = -1.0f;
    uint last_i = GV_NONE;
    while (!done) {
        float tl[GV_BATCH];
        uint il[GV_BATCH];
        uint m = 0u;
        /* boxes left before the last instance marched entered, or before wa, hold nothing
         * for this pass */
        float after = fmax(last_t, wa);
        /* nodes to visit and their entry distances, the nearest child on top */
        uint stack[GV_BVH_STACK];
        float stack_t[GV_BVH_STACK];
        uint top = 0u;
        float2 root = gv_box_span(bvh, o, inv_d);
        if (gv_box_useful(root, after, INFINITY, tlim)) {
            stack[0] = 0u;
            stack_t[0] = root.x;
            top = 1u;
        }
        while (top > 0u) {
            --top;
            float bound = m == GV_BATCH ? tl[GV_BATCH - 1u] : INFINITY;
            if (stack_t[top] - 1e-5f * fabs(stack_t[top]) > bound)
                continue; /* the batch filled with nearer instances since the push */
            __global const gv_bvh_node *b = bvh + stack[top];
            if (b->count == 0u) {
                float2 s0 = gv_box_span(bvh + b->first, o, inv_d);
                float2 s1 = gv_box_span(bvh + b->first + 1u, o, inv_d);
                bool use0 = gv_box_useful(s0, after, bound, tlim);
                bool use1 = gv_box_useful(s1, after, bound, tlim);
                /* boxes already passed (exit before the last instance marched) are
                 * skipped: later passes do not walk again what earlier ones did */
                if (top + 2u > GV_BVH_STACK)
                    continue;
                uint near = s0.x <= s1.x ? 0u : 1u;
                float2 sn = near == 0u ? s0 : s1, sf = near == 0u ? s1 : s0;
                bool use_n = near == 0u ? use0 : use1, use_f = near == 0u ? use1 : use0;
                if (use_f) {
                    stack[top] = b->first + 1u - near;
                    stack_t[top++] = sf.x;
                }
                if (use_n) {
                    stack[top] = b->first + near;
                    stack_t[top++] = sn.x;
                }
                continue;
            }
            for (uint k = 0u; k < b->count; ++k) {
                uint i = b->first + k;
                float t = gv_instance_entry(V, instances + i, o, d, tlim, wa);
                bool later = t > last_t || (t == last_t && (last_i == GV_NONE || i > last_i));
                if (isinf(t) || !later)
                    continue;
                if (m == GV_BATCH && !(t < tl[m - 1u] || (t == tl[m - 1u] && i < il[m - 1u])))
                    continue;
                uint j = m < GV_BATCH ? m++ : m - 1u; /* insertion: drop the farthest if full */
                while (j > 0u && (tl[j - 1u] > t || (tl[j - 1u] == t && il[j - 1u] > i))) {
                    tl[j] = tl[j - 1u];
                    il[j] = il[j - 1u];
                    --j;
                }
                tl[j] = t;
                il[j] = i;
            }
        }
        if (m == 0u)
            break;
        for (uint k = 0u; k < m && !done; ++k) {
            gv_march(P, V, nodes, GV_POOL_ARGS, instances + il[k], o, d, wa, tlim, slot_time, requests, trace, R);
            done = 1.0f - R->acc.T >= P->opacity_cutoff;
        }
        /* a batch left short holds every instance entered after the last one: no
         * pass would find more */
        if (m < GV_BATCH)
            break;
        last_t = tl[m - 1u];
        last_i = il[m - 1u];
    }
}

#endif
