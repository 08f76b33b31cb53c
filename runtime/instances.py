"""Instances of one baked object (seed §3), and the BVH over their bounds.

An instance is a model matrix (rotation · uniform scale · translation) plus its shading:
a colour multiplier, a shading mode (emissive or lit) and an opacity (extinction) scale. All
instances share one cache and one request stream. Non-uniform scales and singular or
non-finite matrices are refused before any device work.

The BVH (a binary tree over the instances' world boxes, median split on the longest axis,
leaves of up to LEAF_SIZE) lets each ray visit only the instances its path meets, nearest
box first, so forests of thousands of instances render; with ``bvh=False`` the kernel loops
over every instance per ray instead, as the seed's prototype did (the reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gv.cl.structs import DeviceStruct
from gv.errors import GvInputError

LEAF_SIZE = 4
SHADING = {"emissive": 0, "lit": 1}
SCALE_TOLERANCE = 1e-6  # relative spread of the axis scales still called uniform

_V4 = (np.float32, (4,))
INSTANCE_DTYPE = np.dtype(
    [
        ("inv_rot0", *_V4),
        ("inv_rot1", *_V4),
        ("inv_rot2", *_V4),
        ("translate", *_V4),
        ("color", *_V4),
        ("shading", np.uint32),
        ("pad0", np.uint32),
        ("pad1", np.uint32),
        ("pad2", np.uint32),
    ]
)
INSTANCE = DeviceStruct("gv_instance", "instance_types.h", INSTANCE_DTYPE)
BVH_NODE_DTYPE = np.dtype(
    [("lo", *_V4), ("hi", *_V4), ("first", np.uint32), ("count", np.uint32), ("pad0", np.uint32), ("pad1", np.uint32)]
)
BVH_NODE = DeviceStruct("gv_bvh_node", "instance_types.h", BVH_NODE_DTYPE)


@dataclass(frozen=True)
class Instance:
    """One drawing of the object: ``model_matrix`` (4×4, column vectors) and shading."""

    model_matrix: np.ndarray
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    shading: str = "emissive"
    opacity: float = 1.0

    def __post_init__(self) -> None:
        decompose(self.model_matrix)  # refuses what cannot be drawn
        if self.shading not in SHADING:
            raise GvInputError(f"instance shading {self.shading!r} is not one of {', '.join(SHADING)}")
        if not all(math.isfinite(c) for c in self.color) or not (math.isfinite(self.opacity) and self.opacity >= 0):
            raise GvInputError("instance colour and opacity must be finite (opacity >= 0)")


def decompose(matrix: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """(rotation 3×3, uniform scale, translation) of a model matrix, or GvInputError."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise GvInputError("a model matrix is a finite 4×4 matrix")
    if not np.allclose(m[3], (0, 0, 0, 1)):
        raise GvInputError("a model matrix has (0, 0, 0, 1) as its last row (no projection)")
    a = m[:3, :3]
    scales = np.linalg.norm(a, axis=0)
    s = float(scales.mean())
    if not (s > 0 and np.isfinite(s)) or abs(np.linalg.det(a)) < 1e-300:
        raise GvInputError("the model matrix is singular")
    if np.max(np.abs(scales - s)) > SCALE_TOLERANCE * s:
        raise GvInputError(
            f"non-uniform scale {scales.round(6).tolist()} is not supported: the model-space ray stays "
            "normalised and one scale factor travels with it (seed §2.3)"
        )
    r = a / s
    if np.max(np.abs(r.T @ r - np.eye(3))) > 1e-5 or np.linalg.det(r) < 0:
        raise GvInputError("the model matrix must be a rotation times a uniform scale (no shear, no mirror)")
    return r, s, m[:3, 3].copy()


def instance_records(instances: list[Instance], origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(device records, float64 world positions of each instance's root-cube corner).

    The translations in the records are left for :func:`place_records`, which makes them
    relative to the camera each frame (vectorised: forests are redrawn every frame).
    """
    out = np.zeros(len(instances), dtype=INSTANCE_DTYPE)
    corners = np.zeros((len(instances), 3))
    origin = np.asarray(origin, dtype=np.float64)
    for i, inst in enumerate(instances):
        r, s, t = decompose(inst.model_matrix)
        inv = r.T
        out[i]["inv_rot0"][:3], out[i]["inv_rot1"][:3], out[i]["inv_rot2"][:3] = inv[0], inv[1], inv[2]
        out[i]["translate"][3] = s
        out[i]["color"] = (*inst.color, inst.opacity)
        out[i]["shading"] = SHADING[inst.shading]
        corners[i] = t + (r * s) @ origin
    return out, corners


def place_records(records: np.ndarray, corners: np.ndarray, camera_position: np.ndarray) -> None:
    """Set the records' translations (in place) to the corners relative to the camera,
    subtracted in float64 before rounding: the kernel never subtracts two large float32
    numbers, however far from the world origin the scene is."""
    records["translate"][:, :3] = corners - np.asarray(camera_position, dtype=np.float64)


def world_boxes(
    instances: list[Instance],
    origin: np.ndarray,
    size: float,
    eye: np.ndarray,
    occupied: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """(N, 2, 3) camera-relative world boxes of each instance's occupied box (``occupied``:
    (lo, hi) in the root's unit cube; default the whole root cube)."""
    lo, hi = (np.zeros(3), np.ones(3)) if occupied is None else (np.asarray(occupied[0]), np.asarray(occupied[1]))
    unit = np.array([[(c >> k) & 1 for k in range(3)] for c in range(8)], dtype=np.float64)
    corners = (lo + unit * (hi - lo)) * size + origin
    boxes = np.zeros((len(instances), 2, 3))
    for i, inst in enumerate(instances):
        r, s, t = decompose(inst.model_matrix)
        world = corners @ (r * s).T + (t - eye)
        boxes[i, 0], boxes[i, 1] = world.min(axis=0), world.max(axis=0)
    return boxes


def build_bvh(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(BVH nodes, order): ``order[k]`` is the instance stored at position k of the BVH's array."""
    n = len(boxes)
    nodes: list[tuple[np.ndarray, np.ndarray, int, int]] = []
    order = np.arange(n)
    centres = boxes.mean(axis=1)
    # iterative: (node index, start, end) of the slice of `order` it covers
    nodes.append((np.zeros(3), np.zeros(3), 0, 0))
    todo = [(0, 0, n)]
    while todo:
        index, start, end = todo.pop()
        ids = order[start:end]
        lo, hi = boxes[ids, 0].min(axis=0), boxes[ids, 1].max(axis=0)
        if end - start <= LEAF_SIZE:
            nodes[index] = (lo, hi, start, end - start)
            continue
        axis = int(np.argmax(np.ptp(centres[ids], axis=0)))
        mid = (end - start) // 2
        part = np.argpartition(centres[ids, axis], mid)
        order[start:end] = ids[part]
        left = len(nodes)
        nodes.append((np.zeros(3), np.zeros(3), 0, 0))
        nodes.append((np.zeros(3), np.zeros(3), 0, 0))
        nodes[index] = (lo, hi, left, 0)
        todo.append((left, start, start + mid))
        todo.append((left + 1, start + mid, end))
    out = np.zeros(len(nodes), dtype=BVH_NODE_DTYPE)
    for i, (lo, hi, first, count) in enumerate(nodes):
        # round outwards: float32 boxes must still contain what they bound
        out[i]["lo"][:3] = np.nextafter(lo.astype(np.float32), np.float32(-np.inf))
        out[i]["hi"][:3] = np.nextafter(hi.astype(np.float32), np.float32(np.inf))
        out[i]["first"], out[i]["count"] = first, count
    return out, order


class InstanceSet:
    """The instances one renderer draws, and their device buffers (rebuilt when they change).

    The BVH is built once in float64 world space; each frame only subtracts the camera
    position and rounds to float32, so moving the camera costs no rebuild.
    """

    def __init__(
        self,
        ctx,
        origin: tuple[float, float, float],
        size: float,
        occupied: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.ctx = ctx
        self.origin = np.asarray(origin, dtype=np.float64)
        self.size = float(size)
        self.occupied = occupied  # the boxes bound what the kernel clips rays to
        self.set([Instance(np.eye(4), shading="lit")], bvh=False)

    def set(self, instances: list[Instance], *, bvh: bool = True) -> None:
        """Draw these instances (at least one); ``bvh=False``: loop over all of them per ray."""
        if not instances:
            raise GvInputError("at least one instance is needed")
        if not all(isinstance(i, Instance) for i in instances):
            raise GvInputError("instances must be gv.runtime.instances.Instance objects")
        boxes = world_boxes(instances, self.origin, self.size, np.zeros(3), self.occupied)
        if bvh:
            nodes, order = build_bvh(boxes)
            self._lo = np.array([n["lo"][:3] for n in nodes], dtype=np.float64)
            self._hi = np.array([n["hi"][:3] for n in nodes], dtype=np.float64)
            self._bvh = nodes
            self.instances = [instances[k] for k in order]
        else:
            self._bvh = np.zeros(1, dtype=BVH_NODE_DTYPE)  # a placeholder the kernel never reads
            self.instances = list(instances)
        self.use_bvh = bool(bvh)
        self._boxes = boxes
        records, self._corners = instance_records(self.instances, self.origin)
        # Device buffers made once per instance set; each frame writes the camera-relative
        # records into one of two host copies in place (a forest's records are a megabyte)
        # while the other may still be read by the last frame's copy to the device.
        import pyopencl as cl

        mf = cl.mem_flags
        self._inst_buf = cl.Buffer(self.ctx.context, mf.READ_ONLY, records.nbytes)
        self._bvh_buf = cl.Buffer(self.ctx.context, mf.READ_ONLY, self._bvh.nbytes)
        self._staged: list[tuple[np.ndarray, np.ndarray, list]] = [
            (records.copy(), self._bvh.copy(), []) for _ in range(2)
        ]
        self._next = 0

    def __len__(self) -> int:
        return len(self.instances)

    def device_buffers(self, eye: np.ndarray):
        """(instances, BVH nodes, n_bvh) for a frame whose camera sits at ``eye`` (world)."""
        import pyopencl as cl

        eye = np.asarray(eye, dtype=np.float64)
        records, nodes, copies = self._staged[self._next]
        self._next ^= 1
        if copies:
            cl.wait_for_events(copies)  # the frame before last has read this pair
        place_records(records, self._corners, eye)
        if self.use_bvh:
            # round outwards: the float32 boxes must still contain what they bound
            nodes["lo"][:, :3] = np.nextafter((self._lo - eye).astype(np.float32), np.float32(-np.inf))
            nodes["hi"][:, :3] = np.nextafter((self._hi - eye).astype(np.float32), np.float32(np.inf))
        q = self.ctx.queue
        copies[:] = [
            cl.enqueue_copy(q, self._inst_buf, records, is_blocking=False),  # in order before the render
            cl.enqueue_copy(q, self._bvh_buf, nodes, is_blocking=False),
        ]
        return self._inst_buf, self._bvh_buf, len(nodes) if self.use_bvh else 0
