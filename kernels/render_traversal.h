/* The brick octree as a ray walks it (OpenCL C 1.2; part of kernels/render.cl): the descent to
 * the levels a sample wants from the deepest node of the last one (gv_descend), the exits of a
 * node's cube and of an empty run, the fallback to the deepest resident brick and the requests
 * of the bricks missing on the way (gv_request_path), and the bricks' zero blocks. */
#ifndef GV_RENDER_TRAVERSAL_H
#define GV_RENDER_TRAVERSAL_H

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

#endif
