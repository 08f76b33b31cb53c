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


@dataclass(frozen=True)
class InstanceArray:
    """Many instances as arrays: what the renderer draws, and the way to give it a forest.

    A list of a million :class:`Instance` objects takes a minute of Python to check and
    convert; ``InstanceArray.from_matrices`` checks a million matrices at once, with the
    same refusals. ``rotation`` (N, 3, 3), ``scale`` (N,), ``translation`` (N, 3),
    ``color`` (N, 3), ``opacity`` (N,), ``shading`` (N,) codes of SHADING.
    """

    rotation: np.ndarray
    scale: np.ndarray
    translation: np.ndarray
    color: np.ndarray
    opacity: np.ndarray
    shading: np.ndarray

    @classmethod
    def from_matrices(
        cls, matrices: np.ndarray, *, color=(1.0, 1.0, 1.0), shading: str | list[str] = "emissive", opacity=1.0
    ) -> InstanceArray:
        """(N, 4, 4) model matrices; colour (3,) or (N, 3), shading one name or N, opacity one or N."""
        m = np.asarray(matrices, dtype=np.float64)
        if m.ndim != 3 or len(m) == 0:
            raise GvInputError("model matrices are given as an (N, 4, 4) array, N >= 1")
        r, s, t = decompose_many(m)
        n = len(m)
        names = [shading] * n if isinstance(shading, str) else list(shading)
        unknown = sorted(set(names) - set(SHADING))
        if unknown or len(names) != n:
            raise GvInputError(f"instance shading must be one of {', '.join(SHADING)} for each of {n} instances")
        try:
            colors = np.broadcast_to(np.asarray(color, dtype=np.float64), (n, 3)).copy()
            opacities = np.broadcast_to(np.asarray(opacity, dtype=np.float64), (n,)).copy()
        except ValueError:
            raise GvInputError(f"instance colours are (3,) or ({n}, 3), opacities one or {n}") from None
        if not (np.isfinite(colors).all() and np.isfinite(opacities).all() and (opacities >= 0).all()):
            raise GvInputError("instance colour and opacity must be finite (opacity >= 0)")
        codes = np.array([SHADING[x] for x in names], dtype=np.uint32)
        return cls(r, s, t, colors, opacities, codes)

    @classmethod
    def from_instances(cls, instances: list[Instance]) -> InstanceArray:
        if not all(isinstance(i, Instance) for i in instances):
            raise GvInputError("instances must be gv.runtime.instances.Instance objects")
        return cls.from_matrices(
            np.stack([i.model_matrix for i in instances]),
            color=[i.color for i in instances],
            shading=[i.shading for i in instances],
            opacity=[i.opacity for i in instances],
        )

    def __len__(self) -> int:
        return len(self.scale)

    def take(self, order: np.ndarray) -> InstanceArray:
        return InstanceArray(*(a[order] for a in vars(self).values()))


def decompose(matrix: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """(rotation 3×3, uniform scale, translation) of a model matrix, or GvInputError."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4):
        raise GvInputError("a model matrix is a finite 4×4 matrix")
    r, s, t = decompose_many(m[None])
    return r[0], float(s[0]), t[0]


def decompose_many(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`decompose` of (N, 4, 4) matrices at once: rotations (N, 3, 3), scales (N,),
    translations (N, 3). The error names the first matrix refused when there are several."""

    def refuse(bad: np.ndarray, why: str) -> None:
        if bad.any():
            first = int(np.flatnonzero(bad)[0])
            raise GvInputError(why if len(m) == 1 else f"instance {first}: {why}")

    if m.ndim != 3 or m.shape[1:] != (4, 4):
        raise GvInputError("a model matrix is a finite 4×4 matrix")
    refuse(~np.isfinite(m).all(axis=(1, 2)), "a model matrix is a finite 4×4 matrix")
    refuse(
        ~np.isclose(m[:, 3], (0.0, 0.0, 0.0, 1.0)).all(axis=1),
        "a model matrix has (0, 0, 0, 1) as its last row (no projection)",
    )
    a = m[:, :3, :3]
    scales = np.linalg.norm(a, axis=1)  # of each column
    s = scales.mean(axis=1)
    refuse(~((s > 0) & np.isfinite(s)) | (np.abs(np.linalg.det(a)) < 1e-300), "the model matrix is singular")
    uneven = np.max(np.abs(scales - s[:, None]), axis=1) > SCALE_TOLERANCE * s
    if uneven.any():
        k = int(np.flatnonzero(uneven)[0])
        refuse(
            uneven,
            f"non-uniform scale {scales[k].round(6).tolist()} is not supported: the model-space ray stays "
            "normalised and one scale factor travels with it (seed §2.3)",
        )
    r = a / s[:, None, None]
    off = np.max(np.abs(np.einsum("nji,njk->nik", r, r) - np.eye(3)), axis=(1, 2)) > 1e-5
    refuse(
        off | (np.linalg.det(r) < 0), "the model matrix must be a rotation times a uniform scale (no shear, no mirror)"
    )
    return r, s, m[:, :3, 3].copy()


def instance_records(instances: InstanceArray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(device records, float64 world positions of each instance's root-cube corner).

    The translations in the records are left for :func:`place_records`, which makes them
    relative to the camera each frame (vectorised: forests are redrawn every frame).
    """
    out = np.zeros(len(instances), dtype=INSTANCE_DTYPE)
    inv = np.transpose(instances.rotation, (0, 2, 1))
    for row in range(3):
        out[f"inv_rot{row}"][:, :3] = inv[:, row]
    out["translate"][:, 3] = instances.scale
    out["color"][:, :3] = instances.color
    out["color"][:, 3] = instances.opacity
    out["shading"] = instances.shading
    linear = instances.rotation * instances.scale[:, None, None]
    corners = instances.translation + linear @ np.asarray(origin, dtype=np.float64)
    return out, corners


def place_records(records: np.ndarray, corners: np.ndarray, camera_position: np.ndarray) -> None:
    """Set the records' translations (in place) to the corners relative to the camera,
    subtracted in float64 before rounding: the kernel never subtracts two large float32
    numbers, however far from the world origin the scene is."""
    records["translate"][:, :3] = corners - np.asarray(camera_position, dtype=np.float64)


def world_boxes(
    instances: InstanceArray | list[Instance],
    origin: np.ndarray,
    size: float,
    eye: np.ndarray,
    occupied: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """(N, 2, 3) camera-relative world boxes of each instance's occupied box (``occupied``:
    (lo, hi) in the root's unit cube; default the whole root cube)."""
    if not isinstance(instances, InstanceArray):
        instances = InstanceArray.from_instances(instances)
    lo, hi = (np.zeros(3), np.ones(3)) if occupied is None else (np.asarray(occupied[0]), np.asarray(occupied[1]))
    unit = np.array([[(c >> k) & 1 for k in range(3)] for c in range(8)], dtype=np.float64)
    corners = (lo + unit * (hi - lo)) * size + origin  # (8, 3)
    linear = instances.rotation * instances.scale[:, None, None]
    world = np.einsum("nij,cj->nci", linear, corners) + (instances.translation - eye)[:, None, :]
    return np.stack([world.min(axis=1), world.max(axis=1)], axis=1)


def build_bvh(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(BVH nodes, order): ``order[k]`` is the instance stored at position k of the BVH's array.

    Median split on the longest axis of the centres, built a level at a time: every node of
    a level is split by one sort of the whole array (by node, then by the centre along that
    node's axis), so a million instances take a few sorts rather than a million slices.
    """
    n = len(boxes)
    centres = boxes.mean(axis=1)
    order = np.arange(n)
    # the nodes of the current level, each the slice [start, end) of `order`, and its index
    starts, ends, index = np.array([0]), np.array([n]), np.array([0])
    count_nodes = 1
    lo_all, hi_all, first_all, count_all = [], [], [], []
    ids_all = []
    while len(starts):
        sizes = ends - starts
        owner = np.repeat(np.arange(len(starts)), sizes)  # each position's node, in slice order
        # the positions of every slice, concatenated
        pos = np.arange(int(sizes.sum())) - np.repeat(np.cumsum(sizes) - sizes, sizes) + np.repeat(starts, sizes)
        ids = order[pos]
        bounds_lo = np.minimum.reduceat(boxes[ids, 0], np.cumsum(sizes) - sizes, axis=0)
        bounds_hi = np.maximum.reduceat(boxes[ids, 1], np.cumsum(sizes) - sizes, axis=0)
        leaf = sizes <= LEAF_SIZE
        inner = ~leaf
        n_inner = int(inner.sum())
        children = count_nodes + 2 * np.cumsum(inner) - 2  # first child of each inner node
        count_nodes += 2 * n_inner
        ids_all.append(index)
        lo_all.append(bounds_lo)
        hi_all.append(bounds_hi)
        first_all.append(np.where(leaf, starts, children))
        count_all.append(np.where(leaf, sizes, 0))
        if not n_inner:
            break
        # split each inner node at its median along the longest axis of its centres
        c_lo = np.minimum.reduceat(centres[ids], np.cumsum(sizes) - sizes, axis=0)
        c_hi = np.maximum.reduceat(centres[ids], np.cumsum(sizes) - sizes, axis=0)
        axis = np.argmax(c_hi - c_lo, axis=1)
        keep = inner[owner]
        key = centres[ids, axis[owner]]
        sorted_ids = ids[np.lexsort((key, owner))]  # within each node, by its axis
        order[pos[keep]] = sorted_ids[keep]
        mids = starts + sizes // 2
        s_in, m_in, e_in = starts[inner], mids[inner], ends[inner]
        starts = np.stack([s_in, m_in], axis=1).reshape(-1)
        ends = np.stack([m_in, e_in], axis=1).reshape(-1)
        index = np.stack([children[inner], children[inner] + 1], axis=1).reshape(-1)
    out = np.zeros(count_nodes, dtype=BVH_NODE_DTYPE)
    at = np.concatenate(ids_all)
    # round outwards: float32 boxes must still contain what they bound
    out["lo"][at, :3] = np.nextafter(np.concatenate(lo_all).astype(np.float32), np.float32(-np.inf))
    out["hi"][at, :3] = np.nextafter(np.concatenate(hi_all).astype(np.float32), np.float32(np.inf))
    out["first"][at] = np.concatenate(first_all)
    out["count"][at] = np.concatenate(count_all)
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

    def set(self, instances: list[Instance] | InstanceArray, *, bvh: bool = True) -> None:
        """Draw these instances (at least one); ``bvh=False``: loop over all of them per ray."""
        if not len(instances):
            raise GvInputError("at least one instance is needed")
        if not isinstance(instances, InstanceArray):
            instances = InstanceArray.from_instances(list(instances))
        boxes = world_boxes(instances, self.origin, self.size, np.zeros(3), self.occupied)
        if bvh:
            nodes, order = build_bvh(boxes)
            self._lo = nodes["lo"][:, :3].astype(np.float64)
            self._hi = nodes["hi"][:, :3].astype(np.float64)
            self._bvh = nodes
            self.instances = instances.take(order)
        else:
            self._bvh = np.zeros(1, dtype=BVH_NODE_DTYPE)  # a placeholder the kernel never reads
            self.instances = instances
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
