/* Instances of one baked object and the BVH over their bounds (OpenCL C 1.2).
 * Host twins: gv.runtime.instances.INSTANCE_DTYPE and BVH_NODE_DTYPE. */
#ifndef GV_INSTANCE_TYPES_H
#define GV_INSTANCE_TYPES_H

/* World → model space of one instance: p_m = inv_rot · (p_w − translate) / scale, d_m = inv_rot · d_w,
 * with p_m measured from the root cube's corner.
 * World positions are relative to the camera (the host subtracts it in float64), so the
 * precision of a model position is relative to its distance from the eye, wherever the
 * scene sits in the world. The rotation keeps the model direction a unit vector; the
 * uniform scale travels separately (seed §2.3): t_model = t_world / scale. */
typedef struct {
    float4 inv_rot0;  /* rows of the inverse rotation (xyz) */
    float4 inv_rot1;
    float4 inv_rot2;
    float4 translate; /* xyz: the file's root-cube corner (its origin) in camera-relative world
                       * space, so that far-away scenes lose no precision; w: uniform scale */
    float4 color;     /* rgb: multiplies the volume's colour; w: multiplies the extinction */
    uint shading;     /* 0: emissive, 1: lit from the density gradient */
    uint pad0, pad1, pad2;
} gv_instance;

/* A BVH node: children or instances. Leaves have count > 0 and list instances
 * first .. first+count-1 of the (BVH-ordered) instance array; inner nodes have count 0 and
 * children first and first+1. Bounds are camera-relative world space. */
typedef struct {
    float4 lo; /* xyz: box minimum */
    float4 hi; /* xyz: box maximum */
    uint first;
    uint count;
    uint pad0, pad1;
} gv_bvh_node;

#endif
