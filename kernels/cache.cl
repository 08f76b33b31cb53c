/* The brick cache's small kernels (OpenCL C 1.2), run after each frame's uploads and
 * evictions (runtime/cache.py): they need the node table's layout, nothing of the tracer. */
#include "cache_types.h"

/* After uploads: the zero-block masks of the slots filled. */
__kernel void set_zero_masks(__global uint2 *zmask, __global const uint *slots, __global const uint2 *masks, uint n)
{
    uint i = get_global_id(0);
    if (i < n)
        zmask[slots[i]] = masks[i];
}

/* After uploads and evictions: point nodes at their new slots (GV_NONE when evicted). */
__kernel void set_slots(__global gv_rnode *nodes, __global const uint *node_ids, __global const uint *slots, uint n)
{
    uint i = get_global_id(0);
    if (i < n)
        nodes[node_ids[i]].slot = slots[i];
}
