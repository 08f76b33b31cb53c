/* The node table as the renderer sees it on the device (OpenCL C 1.2).
 * Host twin: gv.runtime.structs.RNODE_DTYPE (checked on the device by the tests). */
#ifndef GV_CACHE_TYPES_H
#define GV_CACHE_TYPES_H

#include "gv_common.h"

/* A node whose brick failed its checksum: rendered as missing and never requested again. */
#define GV_SLOT_BAD 0xFFFFFFFEu

typedef struct {
    float4 color;    /* terminal: the constant colour; brick: the brick's mean (last-resort fallback) */
    float density;   /* likewise for density */
    uint child;      /* first of 8 children, or GV_NONE; leaves: their runs (GV_NODE_RUN) */
    uint slot;       /* brick pool slot holding this node's brick, GV_NONE or GV_SLOT_BAD */
    uint kind_level; /* kind | level << 8 */
} gv_rnode;

#define GV_NODE_KIND(n) ((n).kind_level & 0xFFu)
#define GV_NODE_LEVEL(n) ((n).kind_level >> 8)
/* An empty node's run towards octant o (0..7: [dx < 0] | [dy < 0] << 1 | [dz < 0] << 2): the
 * cube of (run + 1)^3 cells of its level from its cell towards o is empty (runtime/empty_runs.py). */
#define GV_NODE_RUN(n, o) (((n).child >> (4u * (o))) & 15u)

#endif
