/* Voxel cone tracing of a sparse brick octree (OpenCL C 1.2).
 *
 * One work item per pixel. Positions are in the volume's unit cube u = (x - origin) / size;
 * distances t are in model units along a unit direction. At each step the cone diameter
 * picks a continuous level lf: the level whose voxel (size / (res * 2^l)) matches the
 * diameter times the LOD bias. The sample is trilinear in the brick of level floor(lf) and in
 * that of the next level, blended linearly by the fraction (quadrilinear: no popping), or, with
 * level_filter "nearest", in the brick of the nearest level only.
 * Empty nodes are crossed in one step, with the empty cube ahead of them where the host found
 * one (GV_NODE_RUN), and terminal (constant) nodes in closed form; so are
 * the zero blocks of a brick (its cells two levels down where every sample is <= 0). Missing
 * bricks fall back to the deepest resident ancestor (else the node's mean) and request the
 * missing bricks of their path, coarse first (gv_request_path);
 * every slot sampled gets this frame's timestamp, which drives the LRU replacement.
 */
#include "gv_common.h"
#include "cache_types.h"
#include "render_types.h"
#include "render_sample.h"
#include "instance_types.h"

/* Settings the host can fix at build time, for the frames whose settings have them (the
 * renderer builds one program per such set, runtime/specialize.py): their code is then left
 * out of the march, and the build holds fewer registers (80 against 127 on an H200).
 * GV_ONLY_NEAREST: level_filter "nearest"; GV_UNLIT: no light; GV_NO_TRACE: no --pixel ray
 * traced; GV_NO_BVH: the instances are looped over, not a BVH (few instances). */
#ifdef GV_ONLY_NEAREST
#define GV_LOD_NEAREST(P) true
#else
#define GV_LOD_NEAREST(P) ((P)->lod_nearest != 0u)
#endif
#ifdef GV_UNLIT
#define GV_LIT(P, I) false
#else
#define GV_LIT(P, I) ((P)->light_dir.w > 0.0f && (I)->shading == 1u)
#endif
#ifdef GV_NO_TRACE
#define GV_TRACING(R) false
#else
#define GV_TRACING(R) ((R)->tracing)
#endif
#ifdef GV_NO_BVH
#define GV_USE_BVH(P) false
#else
#define GV_USE_BVH(P) ((P)->n_bvh != 0u)
#endif

typedef struct {
    uint region; /* an empty or terminal node covering u at a level <= la, else GV_NONE */
    uint na, nb; /* nodes sampled at levels la and lb (nb == na where na is the finest data) */
    uint ba, bb; /* deepest resident brick node at or above na / nb, or GV_NONE */
    uint level_b; /* level of nb (of region when region is set) */
} gv_path;

/* Cell indices here are truncations clamped at 0, which equal the floors for every u (the
 * clamp takes the negatives where they differ): PoCL makes floor a function call. */

/* Index 0..7 of the child of a level-`level` node that contains u (x fastest). */
inline uint gv_child_index(float3 u, uint level)
{
    int n = 1 << (level + 1);
    int3 c = gv_clamp3i(convert_int3(u * (float)n), 0, n - 1);
    return (uint)((c.x & 1) | ((c.y & 1) << 1) | ((c.z & 1) << 2));
}

inline int3 gv_cell(float3 u, uint level)
{
    int n = 1 << level;
    return gv_clamp3i(convert_int3(u * (float)n), 0, n - 1);
}

/* Component by component: PoCL makes all() and any() calls. */
inline bool gv_same_cell(int3 a, int3 b)
{
    return a.x == b.x && a.y == b.y && a.z == b.z;
}

/* The brick nodes of the last descent above the level it sampled, to restart the next one
 * from the deepest of them whose cell still holds u: a ray leaving a node's cube mostly stays
 * in its parent's or grandparent's, and a restart from the root read every level again.
 * GV_PATH_LEVELS, from the host, is the file's deepest level + 1. */
typedef struct {
    uint level;  /* node[0..level] hold the path (GV_NONE: no descent yet) */
    int3 cell;   /* the cell of node[level] at that level */
    uint node[GV_PATH_LEVELS];
    uint best[GV_PATH_LEVELS]; /* deepest resident brick node strictly above node[l], or GV_NONE */
} gv_anchor;

/* The nodes sampled at u for levels la <= lb: from the deepest node of the last descent, at
 * or above la, whose cell holds u (its cells at coarser levels are its cell's halvings, so the
 * levels to climb are the bits where the two cells differ), else from the root. Records the
 * brick nodes it passes above la. */
inline gv_path gv_descend(__global const gv_rnode *nodes, float3 u, uint la, uint lb, gv_anchor *A)
{
    gv_path p;
    p.region = p.na = p.nb = p.ba = p.bb = GV_NONE;
    uint node = 0u, best = GV_NONE, level = 0u;
    if (A->level != GV_NONE) {
        uint top = min(A->level, la);
        int3 c = gv_cell(u, top), was = A->cell >> (int3)(A->level - top);
        uint diff = (uint)((c.x ^ was.x) | (c.y ^ was.y) | (c.z ^ was.z));
        uint climb = diff ? 32u - clz(diff) : 0u;
        /* the path recorded is u's down to the level restarted from, no further */
        A->level = climb <= top ? top - climb : GV_NONE;
        if (climb <= top) {
            level = top - climb;
            node = A->node[level];
            best = A->best[level];
        }
    }
    for (;; ++level) {
        gv_rnode n = nodes[node];
        p.level_b = level;
        if (GV_NODE_KIND(n) != GV_BRICK) {
            if (level <= la) {
                p.region = node;
            } else {
                p.nb = node;
                p.bb = best;
            }
            break;
        }
        if (level < la) {
            A->node[level] = node;
            A->best[level] = best;
            A->level = level;
        }
        if (n.slot < GV_SLOT_BAD)
            best = node;
        if (level == la) {
            p.na = node;
            p.ba = best;
        }
        if (level == lb || n.child == GV_NONE) {
            if (p.na == GV_NONE) {
                p.na = node;
                p.ba = best;
            }
            p.nb = node;
            p.bb = best;
            break;
        }
        node = n.child + gv_child_index(u, level);
    }
    if (A->level != GV_NONE)
        A->cell = gv_cell(u, A->level);
    return p;
}

/* Position of u inside its level-`level` node's cube, in [0, 1]^3. */
inline float3 gv_local(float3 u, uint level)
{
    float n = (float)(1u << level);
    float3 c = convert_float3(convert_int3(gv_clamp3f(u * n, 0.0f, n - 1.0f)));
    return u * n - c;
}

/* Distance along the ray (model units) from u to the exit of its level-`level` node. */
inline float gv_exit(float3 u, float3 inv_ud, uint level)
{
    float n = (float)(1u << level);
    float3 lo = convert_float3(convert_int3(gv_clamp3f(u * n, 0.0f, n - 1.0f))) / n;
    float3 hi = lo + 1.0f / n;
    float3 t = fmax((lo - u) * inv_ud, (hi - u) * inv_ud);
    return fmax(fmin(fmin(t.x, t.y), t.z), 0.0f);
}

/* Distance along the ray from u to the exit of the cube of (run + 1)^3 level-`level` cells
 * that starts at u's cell and extends run cells along the ray's direction on each axis (the
 * run of an empty node, GV_NODE_RUN): only its far faces can be where the ray leaves it. */
inline float gv_exit_run(float3 u, float3 ud, float3 inv_ud, uint level, float run)
{
    float n = (float)(1u << level);
    float3 c = convert_float3(convert_int3(gv_clamp3f(u * n, 0.0f, n - 1.0f)));
    float3 far = select(c - run, c + 1.0f + run, ud > 0.0f) / n;
    float3 t = (far - u) * inv_ud;
    return fmax(fmin(fmin(t.x, t.y), t.z), 0.0f);
}

inline gv_samp gv_const(gv_rnode n)
{
    gv_samp s;
    s.d = n.density;
#if GV_COLOR_TYPE != 0
    s.c = n.color.xyz;
#else
    s.c = (float3)(1.0f);
#endif
    return s;
}

/* Request counts saturate here: enough to rank requests, and past it most samples only read. */
#define GV_REQUEST_CAP 65535u

/* A miss at `node` (whose deepest resident ancestor is `best`, GV_NONE: none) requests every
 * missing brick on the path from below `best` down to `node`, so one frame asks for the whole
 * chain and the host serves it coarse to fine. The first of them, the one whose parent is
 * resident (the frontier), counts the samples that wanted it (capped, see the host: min(count,
 * GV_REQUEST_CAP) is the same whatever the order of the atomics); the rest are only flagged
 * (one value, so plain writes). Bad bricks are skipped, never requested. */
inline void gv_request_path(__global const gv_rnode *nodes, __global uint *requests, uint best, uint node, float3 u)
{
    uint level = GV_NODE_LEVEL(nodes[node]);
    uint k = 0u, lk = 0u;
    if (best != GV_NONE) {
        gv_rnode b = nodes[best];
        lk = GV_NODE_LEVEL(b) + 1u;
        k = b.child + gv_child_index(u, lk - 1u);
    }
    bool frontier = true;
    for (;; ++lk) {
        uint at = lk < level ? k : node;
        gv_rnode n = nodes[at];
        if (GV_NODE_KIND(n) != GV_BRICK)
            return;
        if (n.slot == GV_NONE) {
            uint r = requests[at];
            if (frontier) {
                if (r < GV_REQUEST_CAP)
                    atomic_inc(requests + at);
            } else if (r == 0u) {
                requests[at] = 1u;
            }
            frontier = false;
        }
        if (at == node || n.child == GV_NONE)
            return;
        k = n.child + gv_child_index(u, lk);
    }
}

/* The sample of `node` at u: its brick if resident, else the fallback (and a request). */
inline gv_samp gv_node_sample(__global const gv_rnode *nodes, GV_POOL_PARAMS, uint node, uint best, float3 u,
                              uint frame, __global uint *slot_time, __global uint *requests, uint *hits,
                              uint *misses, uint *used_slot)
{
    gv_rnode n = nodes[node];
    *used_slot = GV_NONE;
    if (GV_NODE_KIND(n) != GV_BRICK)
        return gv_const(n);
    if (n.slot < GV_SLOT_BAD) {
        ++*hits;
        slot_time[n.slot] = frame;
        *used_slot = n.slot;
        return gv_sample_brick(GV_POOL_ARGS, n.slot, gv_local(u, GV_NODE_LEVEL(n)));
    }
    ++*misses;
    gv_request_path(nodes, requests, best, node, u);
    if (best != GV_NONE) {
        gv_rnode b = nodes[best];
        slot_time[b.slot] = frame;
        *used_slot = b.slot;
        return gv_sample_brick(GV_POOL_ARGS, b.slot, gv_local(u, GV_NODE_LEVEL(b)));
    }
    return gv_const(n);
}

/* Whether u is in a zero block of the brick in `slot`, that of a level-`level` node: the
 * blocks are the node's cells two levels down (gv.runtime.zero_blocks). */
inline bool gv_in_zero_block(GV_POOL_PARAMS, uint slot, float3 u, uint level)
{
    int3 k = gv_cell(u, level + 2u) & 3;
    uint b = (uint)((k.z * 4 + k.y) * 4 + k.x);
    uint2 m = zmask[slot];
    return (((b < 32u ? m.x : m.y) >> (b & 31u)) & 1u) != 0u;
}

/* How far the march can jump from s: across the zero blocks, one after the other, of the
 * resident bricks that the sample at u would read (both levels when it blends two), within
 * the finest node sampled and the span L; 0 when u is not in one. Every sample in a zero
 * block is <= 0, so the jump composites exactly what the steps would have (nothing). */
inline float gv_zero_run(__global const gv_rnode *nodes, GV_POOL_PARAMS, gv_path path, float frac, float3 ub,
                         float3 ud, float3 inv_ud, float s, float eps, float L, uint frame,
                         __global uint *slot_time, uint *hits)
{
    gv_rnode na = nodes[path.na];
    if (GV_NODE_KIND(na) != GV_BRICK || na.slot >= GV_SLOT_BAD)
        return 0.0f;
    bool two = frac > 0.0f && path.nb != path.na;
    gv_rnode nb = two ? nodes[path.nb] : na;
    /* a finer level that is an empty node reads zero all through it (leaves of a shallow
     * bake by the surface: without this, its coarser level's zero blocks were stepped
     * through one sample at a time) */
    bool b_brick = two && GV_NODE_KIND(nb) == GV_BRICK;
    if (two && (b_brick ? nb.slot >= GV_SLOT_BAD : GV_NODE_KIND(nb) != GV_EMPTY))
        return 0.0f;
    uint lva = GV_NODE_LEVEL(na), lvb = GV_NODE_LEVEL(nb);
    /* each jump ends on the face of a block of the finest brick read (the coarser one's where
     * the finer level is an empty node) */
    uint lvj = (b_brick ? lvb : lva) + 2u;
    int3 node_cell = gv_cell(ub + ud * (s + eps), lvb);
    float run = 0.0f;
    /* a ray crosses at most 10 of a node's 4 x 4 x 4 blocks */
    for (uint i = 0u; i < 12u && s + run < L; ++i) {
        float3 u = ub + ud * (s + run + eps);
        if (!gv_same_cell(gv_cell(u, lvb), node_cell) || !gv_in_zero_block(GV_POOL_ARGS, na.slot, u, lva) ||
            (b_brick && !gv_in_zero_block(GV_POOL_ARGS, nb.slot, u, lvb)))
            break;
        /* the blocks of the finer level lie inside those of the coarser */
        run += eps + gv_exit(u, inv_ud, lvj);
    }
    if (run > 0.0f) {
        slot_time[na.slot] = frame;
        ++*hits;
        if (b_brick) {
            slot_time[nb.slot] = frame;
            ++*hits;
        }
    }
    return fmin(run, L - s);
}

/* Whether the sample at u reads only zero blocks of resident bricks (of both levels when it
 * blends two, or a finer level that is an empty node): it is then <= 0 and nothing needs
 * fetching (at step factor 8, 43 % of the samples of the fast preset's views are <= 0).
 * The bricks are marked used and counted as hits, as the fetch would have. */
inline bool gv_zero_sample(__global const gv_rnode *nodes, GV_POOL_PARAMS, gv_path p, float frac, float3 u,
                           uint frame, __global uint *slot_time, uint *hits)
{
    gv_rnode na = nodes[p.na];
    if (GV_NODE_KIND(na) != GV_BRICK || na.slot >= GV_SLOT_BAD ||
        !gv_in_zero_block(GV_POOL_ARGS, na.slot, u, GV_NODE_LEVEL(na)))
        return false;
    if (frac > 0.0f && p.nb != p.na) {
        gv_rnode nb = nodes[p.nb];
        if (GV_NODE_KIND(nb) == GV_BRICK) {
            if (nb.slot >= GV_SLOT_BAD || !gv_in_zero_block(GV_POOL_ARGS, nb.slot, u, GV_NODE_LEVEL(nb)))
                return false;
            slot_time[nb.slot] = frame;
            ++*hits;
        } else if (GV_NODE_KIND(nb) != GV_EMPTY) {
            return false;
        }
    }
    slot_time[na.slot] = frame;
    ++*hits;
    return true;
}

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

/* A pass traces one ray per work item, or, built with GV_SPLIT_RAYS (runtime/segments.py),
 * where it has too few rays to fill the device, splits each along its length into up to
 * `segments` pieces traced side by side: on GPUs a pass lasts at least as long as its longest
 * ray. Split, the pass runs as two launches over the same work items (a 1D range): the
 * segments into seg, then (resolve) one work item per ray composites them into the frame. The split is a build of its own: in the whole rays' kernel its code would
 * cost registers, and large frames rays in flight. */
#ifdef GV_SPLIT_RAYS
#define GV_SPLIT_PARAMS , uint segments, uint resolve, __global gv_segment *seg
#else
#define GV_SPLIT_PARAMS
#endif
__kernel void render(__constant gv_render_params *P, __constant gv_volume *V, __global const gv_rnode *nodes,
                     GV_POOL_PARAMS, __global const gv_instance *instances, __global const gv_bvh_node *bvh,
                     __global const float *limit, __global const float4 *color_in, __global float4 *rgba,
                     __global float *depth, __global uint *slot_time, __global uint *requests,
                     __global uint *counters, __global float *trace, __global const uint *pixel_list,
                     uint pixel_stride, uint from_list GV_SPLIT_PARAMS)
{
    /* Hit/miss counters: GPUs sum them per work group first (one global atomic per group);
     * on CPUs (PoCL) a barrier costs more than the atomics it saves, twice the frame time. */
#ifdef GV_LOCAL_COUNTERS
    __local uint l_hits, l_misses, l_steps, l_traced, l_missed;
    if (get_local_id(0) == 0 && get_local_id(1) == 0) {
        l_hits = 0u;
        l_misses = 0u;
        l_steps = 0u;
        l_traced = 0u;
        l_missed = 0u;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
#endif
    /* rays (or segments of split rays) that sampled bricks, and those of them that fell back to
     * a coarser level than they asked for somewhere (counters 4 and 5) */
    uint traced = 0u, missed = 0u;
    gv_ray_state R;
    R.hits = 0u;
    R.misses = 0u;
    R.steps = 0u;
    R.tracing = false;
    R.n_trace = 0u;
#ifndef GV_SPLIT_RAYS
    {
        /* which pixel: one of the grid, or one of the list */
        uint x, y;
        bool active;
        if (from_list) {
#ifdef GV_SPREAD_LIST
            /* list entry j to lane j / G of work group j mod G: CPUs hand each thread a run of
             * consecutive groups, so a list packed into the first groups would run on one thread
             * (on PoCL, 2 cores, the fast preset's frames took 1.4x as long) */
            uint groups = (uint)(get_num_groups(0) * get_num_groups(1));
            uint group = (uint)(get_group_id(1) * get_num_groups(0) + get_group_id(0));
            uint i = (uint)(get_local_id(1) * get_local_size(0) + get_local_id(0)) * groups + group;
#else
            /* GPUs: the list packed into the first groups, whose warps are then full */
            uint i = (uint)(get_global_id(1) * get_global_size(0) + get_global_id(0));
#endif
            active = i < pixel_list[0];
            uint listed = active ? pixel_list[1u + i] : 0u;
            x = listed % P->width;
            y = listed / P->width;
        } else {
            x = get_global_id(0) * pixel_stride;
            y = get_global_id(1) * pixel_stride;
            active = x < P->width && y < P->height;
        }
        if (active) {
            uint pixel = y * P->width + x;
            R.tracing = pixel == P->debug_pixel;
            gv_pixel_ray(GV_SCENE_ARGS, limit, color_in, rgba, depth, pixel, &R);
            if (R.tracing)
                trace[0] = (float)R.n_trace;
            traced = R.hits + R.misses != 0u;
            missed = R.misses != 0u;
        }
    }
#else
    {
        /* the split is decided here, where the count of a listed pass is known: as many
         * segments a ray as the work items allow, none where the rays alone outnumber them
         * (then each work item traces whole rays, one after another) */
        uint item = (uint)get_global_id(0), items = (uint)get_global_size(0);
        uint rays = gv_pass_rays(P, pixel_list, pixel_stride, from_list);
        uint split = clamp(items / max(rays, 1u), 1u, segments);
        if (split == 1u) {
            for (uint r = item; !resolve && r < rays; r += items) {
                uint was = R.misses, lookups = R.hits + R.misses;
                gv_pixel_ray(GV_SCENE_ARGS, limit, color_in, rgba, depth,
                             gv_ray_pixel(P, pixel_list, pixel_stride, from_list, r), &R);
                traced += R.hits + R.misses != lookups;
                missed += R.misses != was;
            }
        } else if (!resolve) {
            uint r = item / split, k = item % split;
            if (r < rays) {
                gv_segment_ray(GV_SCENE_ARGS, limit, gv_ray_pixel(P, pixel_list, pixel_stride, from_list, r), k,
                               split, seg + item, &R);
                traced = R.hits + R.misses != 0u;
                missed = R.misses != 0u;
            }
        } else if (item < rays) {
            gv_resolve_ray(P, limit, color_in, rgba, depth, seg + item * split,
                           gv_ray_pixel(P, pixel_list, pixel_stride, from_list, item), split);
        }
    }
#endif
    uint hits = R.hits, misses = R.misses, steps = R.steps;

#ifdef GV_LOCAL_COUNTERS
    if (hits)
        atomic_add(&l_hits, hits);
    if (misses)
        atomic_add(&l_misses, misses);
    if (steps)
        atomic_add(&l_steps, steps);
    if (traced)
        atomic_add(&l_traced, traced);
    if (missed)
        atomic_add(&l_missed, missed);
    barrier(CLK_LOCAL_MEM_FENCE);
    if (get_local_id(0) == 0 && get_local_id(1) == 0) {
        if (l_hits)
            atomic_add(&counters[0], l_hits);
        if (l_misses)
            atomic_add(&counters[1], l_misses);
        if (l_steps)
            gv_add_wide(counters + 2, l_steps);
        if (l_traced)
            atomic_add(&counters[4], l_traced);
        if (l_missed)
            atomic_add(&counters[5], l_missed);
    }
#else
    if (hits)
        atomic_add(&counters[0], hits);
    if (misses)
        atomic_add(&counters[1], misses);
    if (steps)
        gv_add_wide(counters + 2, steps);
    if (traced)
        atomic_add(&counters[4], traced);
    if (missed)
        atomic_add(&counters[5], missed);
#endif
}
