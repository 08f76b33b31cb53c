"""Host twins of the renderer's device structs and constants (``kernels/cache_types.h``, ``render_types.h``)."""

from __future__ import annotations

import numpy as np

from gv.cl.structs import DeviceStruct

RNODE_DTYPE = np.dtype(
    [
        ("color", np.float32, (4,)),
        ("density", np.float32),
        ("child", np.uint32),  # empty and terminal nodes: their runs (runtime/empty_runs.py)
        ("slot", np.uint32),
        ("kind_level", np.uint32),
    ]
)
RNODE = DeviceStruct("gv_rnode", "cache_types.h", RNODE_DTYPE)

_VEC = (np.float32, (4,))
PARAMS_DTYPE = np.dtype(
    [
        ("cam_pos", *_VEC),
        ("cam_fwd", *_VEC),
        ("cam_right", *_VEC),
        ("cam_up", *_VEC),
        ("light_dir", *_VEC),
        ("spread", np.float32),
        ("diam0", np.float32),
        ("ortho", np.uint32),
        ("width", np.uint32),
        ("height", np.uint32),
        ("step_factor", np.float32),
        ("lod_bias", np.float32),
        ("opacity_cutoff", np.float32),
        ("density_scale", np.float32),
        ("depth_threshold", np.float32),
        ("ambient", np.float32),
        ("frame", np.uint32),
        ("debug_pixel", np.uint32),
        ("max_steps", np.uint32),
        ("lod_min", np.uint32),
        ("lod_max", np.uint32),
        ("n_instances", np.uint32),
        ("n_bvh", np.uint32),
        ("has_limit", np.uint32),
        ("has_color_in", np.uint32),
        ("lod_nearest", np.uint32),
        ("pad0", np.uint32),
        ("pad1", np.uint32),
        ("pad2", np.uint32),
    ]
)
PARAMS = DeviceStruct("gv_render_params", "render_types.h", PARAMS_DTYPE)

RUNGS = 32  # GV_RUNGS (render_types.h): optical-depth rungs a segment of a split ray keeps
SEGMENT_DTYPE = np.dtype(
    [
        ("part", np.float32, (4,)),
        ("depth", np.float32),
        ("tau", np.float32),
        ("tau_end", np.float32),
        ("rung", np.float32, (RUNGS + 1,)),
    ]
)
SEGMENT = DeviceStruct("gv_segment", "render_types.h", SEGMENT_DTYPE)

# Host twins of the headers' macros; tests/test_device.py reads each macro back from the
# device, since a header edit alone would otherwise go unnoticed until a frame came out wrong.
SLOT_BAD = 0xFFFFFFFE  # GV_SLOT_BAD (cache_types.h): a brick that failed its checksum
TRACE_FIELDS = 10  # GV_TRACE_FIELDS (render_types.h): floats per --pixel trace record
TRACE_MAX = 4096  # GV_TRACE_MAX: records the trace buffer holds
# GV_EV_*: the ``event`` field of a trace record
EV_SAMPLE, EV_EMPTY, EV_TERMINAL, EV_ZERO = 0.0, 1.0, 2.0, 3.0

# one --pixel trace record, in the order gv_trace (render.cl) writes its floats
TRACE_DTYPE = np.dtype(
    [
        ("event", np.float32),  # 0 sample, 1 empty node skipped, 2 terminal node integrated, 3 zero blocks crossed
        ("t", np.float32),  # ray distance of the sample (of the segment start for nodes)
        ("lod", np.float32),  # continuous level from the cone diameter
        ("level", np.float32),  # finest node level reached there
        ("x", np.float32),
        ("y", np.float32),
        ("z", np.float32),
        ("density", np.float32),  # the (quadrilinear) sample, or the terminal's constant
        ("opacity", np.float32),  # accumulated after this event
        ("dt", np.float32),  # segment length
    ]
)
assert TRACE_DTYPE.itemsize == 4 * TRACE_FIELDS
