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
 *
 * Where each part is: render_traversal.h (the octree's descent, fallbacks, requests, zero
 * blocks), render_sample.h (brick samples, software or 3D-image filter), render_shading.h
 * (shading, compositing, trace records), render_march.h (the march in an instance, the
 * instances along a ray), render_rays.h (camera rays, pixels, split rays' segments); this file:
 * the build flags and the pass entry point, the kernel `render`.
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

#include "render_traversal.h"
#include "render_shading.h"
#include "render_march.h"
#include "render_rays.h"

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
