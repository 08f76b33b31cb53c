"""In-memory octree builder: the one API through which every baking tool writes a file.

Nodes are decided top-down. The root exists from the start; for each node a tool calls
exactly one of ``set_empty``, ``set_terminal`` or ``set_brick``, and may ``subdivide`` a
brick node into its 2³ children, which must then be decided in turn. Bricks go to the
streaming writer as soon as they are given, so only the node table stays in memory.
``set_bricks``, ``set_empties``, ``set_terminals`` and ``subdivide_many`` do the same for many
nodes in one call (bricks stacked along a first axis), which is how a baker that computes
bricks in batches keeps the host from costing more than the device.

    layout = BrickLayout(8, 1, (DENSITY,))
    with OctreeBuilder("out.gvo", layout, origin=(-1, -1, -1), size=2.0) as b:
        b.set_brick(b.root, {"density": voxels})   # voxels: (10, 10, 10) float32
        for child in b.subdivide(b.root):
            b.set_empty(child)
        b.finish(provenance={"tool": "example"})

Geometry: the root cube is [origin, origin + size]³ in world units. A node at level d with
integer coordinates (i, j, k) covers origin + size·2^-d·([i, i+1] × [j, j+1] × [k, k+1]);
its brick has ``brick_res`` interior voxels per side, voxel centres at
origin + size·2^-d·((i, j, k) + (v + ½)/brick_res) for v in [0, brick_res), and one border
voxel on each side continuing that lattice (so trilinear filtering is seamless across
bricks). Children of a tile are ordered x fastest: child c has offset (c&1, c>>1&1, c>>2&1).
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType

import numpy as np

from gv.errors import GvError, GvInputError
from gv.format.channels import BrickLayout, EncodedBricks
from gv.format.layout import BRICK, EMPTY, MAX_DEPTH, NONE, TERMINAL, node_record_dtype
from gv.format.writer import DEFAULT_PENDING_BYTES, DEFAULT_WORKERS, GvoWriter

UNDECIDED = 255
CHILD_OFFSETS = np.array([(c & 1, (c >> 1) & 1, (c >> 2) & 1) for c in range(8)], dtype=np.int64)


class OctreeBuilder:
    def __init__(
        self,
        path: str | os.PathLike[str],
        layout: BrickLayout,
        *,
        origin: tuple[float, float, float],
        size: float,
        codec: str = "zstd",
        workers: int = DEFAULT_WORKERS,
        max_pending_bytes: int = DEFAULT_PENDING_BYTES,
    ) -> None:
        """``workers`` threads compress the bricks, at most ``max_pending_bytes`` of raw
        bricks waiting for them (see GvoWriter)."""
        self.layout = layout
        self.origin = np.asarray(origin, dtype=np.float64)
        self.size = float(size)
        self._writer = GvoWriter(
            path, layout, origin=origin, size=size, codec=codec, workers=workers, max_pending_bytes=max_pending_bytes
        )
        self._dtype = node_record_dtype(layout.components)
        self._capacity = 0
        self._count = 0
        self._nodes = np.zeros(0, dtype=self._dtype)
        self._coords = np.zeros((0, 3), dtype=np.int32)
        self._new_nodes(1, level=0, coords=np.zeros((1, 3), dtype=np.int64))

    # -- storage --------------------------------------------------------------------------
    def _new_nodes(self, n: int, level: int, coords: np.ndarray) -> np.ndarray:
        if self._count + n > self._capacity:
            cap = max(1024, (3 * (self._count + n)) // 2)
            try:  # in place (realloc): a large table is not held twice while it grows
                self._nodes.resize(cap, refcheck=True)
                self._coords.resize((cap, 3), refcheck=True)
            except ValueError:  # something still views the table: grow by copying
                grown = np.zeros(cap, dtype=self._dtype)
                grown[: self._count] = self._nodes[: self._count]
                grown_coords = np.zeros((cap, 3), dtype=np.int32)  # < 2^MAX_DEPTH
                grown_coords[: self._count] = self._coords[: self._count]
                self._nodes, self._coords = grown, grown_coords
            self._capacity = cap
        ids = np.arange(self._count, self._count + n)
        self._nodes["kind"][ids] = UNDECIDED
        self._nodes["level"][ids] = level
        self._nodes["child"][ids] = NONE
        self._nodes["brick"][ids] = NONE
        self._coords[ids] = coords
        self._count += n
        return ids

    def _existing(self, nodes) -> np.ndarray:
        """The node ids as a flat int64 array; an error names the first that does not exist."""
        nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
        bad = (nodes < 0) | (nodes >= self._count)
        if bad.any():
            raise GvError(f"node {int(nodes[bad][0])} does not exist")
        return nodes

    def _undecided(self, nodes) -> np.ndarray:
        """The node ids, checked to exist, to be undecided and to be given once."""
        nodes = self._existing(nodes)
        decided = self._nodes["kind"][nodes] != UNDECIDED
        if decided.any():
            raise GvError(f"node {int(nodes[decided][0])} was already decided")
        if len(nodes) > 1 and len(np.unique(nodes)) != len(nodes):
            raise GvError("a node is decided twice in one call")
        return nodes

    # -- queries ----------------------------------------------------------------------------
    @property
    def root(self) -> int:
        return 0

    @property
    def node_count(self) -> int:
        return self._count

    @property
    def brick_count(self) -> int:
        return self._writer.brick_count

    @property
    def peak_pending_bytes(self) -> int:
        """The most raw brick bytes that waited for compression at once."""
        return self._writer.peak_pending_bytes

    def level(self, node: int) -> int:
        return int(self._nodes["level"][node])

    def coords(self, node: int) -> tuple[int, int, int]:
        """Integer coordinates (i, j, k) of the node within its level."""
        i, j, k = self.coords_many([node])[0]
        return int(i), int(j), int(k)

    def coords_many(self, nodes) -> np.ndarray:
        """``coords`` of many nodes, (n, 3) int64."""
        return self._coords[self._existing(nodes)].astype(np.int64)

    def node_box(self, node: int) -> tuple[np.ndarray, float]:
        """(world-space min corner, edge length) of the node's cube."""
        lo, edge = self.node_boxes([node])
        return lo[0], float(edge[0])

    def node_boxes(self, nodes) -> tuple[np.ndarray, np.ndarray]:
        """``node_box`` of many nodes: min corners (n, 3) and edge lengths (n,)."""
        nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
        edge = self.size / (1 << self._nodes["level"][nodes].astype(np.int64))
        return self.origin + edge[:, None] * self._coords[nodes].astype(np.float64), edge

    def voxel_centers(self, node: int) -> np.ndarray:
        """World positions (S, S, S, 3) of the node's brick voxels, border included, [z, y, x]."""
        return self.voxel_centers_many([node])[0]

    def voxel_centers_many(self, nodes) -> np.ndarray:
        """``voxel_centers`` of many nodes, (n, S, S, S, 3)."""
        lo, edge = self.node_boxes(nodes)
        b, r = self.layout.border, self.layout.brick_res
        t = (np.arange(-b, r + b, dtype=np.float64) + 0.5) / r
        z, y, x = np.meshgrid(t, t, t, indexing="ij")
        unit = np.stack([x, y, z], axis=-1)
        return lo[:, None, None, None, :] + edge[:, None, None, None, None] * unit[None]

    # -- decisions --------------------------------------------------------------------------
    def _values(self, values: dict[str, object]) -> np.ndarray:
        vec = np.zeros(self.layout.components, dtype=np.float32)
        unknown = sorted(set(values) - {c.name for c in self.layout.channels})
        if unknown:
            raise GvInputError(f"unknown channels {unknown}")
        for name, sl in self.layout.component_slices().items():
            if name in values:
                c = self.layout.channel(name)
                v = np.broadcast_to(np.asarray(values[name], dtype=np.float32), (c.components,))
                if not np.all(np.isfinite(v)):
                    raise GvInputError(f"terminal value of {name} is not finite")
                vec[sl] = c.dequantize(c.quantize(v))  # what a reader would get from a brick
        return vec

    def set_empty(self, node: int) -> None:
        """Nothing there: density and every other channel read as zero."""
        self.set_empties([node])

    def set_empties(self, nodes) -> None:
        """``set_empty`` for many nodes at once."""
        nodes = self._undecided(nodes)
        self._nodes["kind"][nodes] = EMPTY

    def set_terminal(self, node: int, values: dict[str, object]) -> None:
        """Constant over the whole node (e.g. the dense core); channels not given are zero."""
        self.set_terminals([node], values)

    def set_terminals(self, nodes, values: dict[str, object]) -> None:
        """``set_terminal`` for many nodes with the same values."""
        nodes = self._undecided(nodes)
        vec = self._values(values)
        self._nodes["kind"][nodes] = TERMINAL
        for field in ("value", "min", "max"):
            self._nodes[field][nodes] = vec

    def set_brick(self, node: int, voxels: dict[str, np.ndarray]) -> int:
        """Store a brick for the node (streamed to the file now); returns its brick index."""
        return int(self.set_bricks([node], {k: np.asarray(v)[None] for k, v in voxels.items()})[0])

    def set_bricks(self, nodes, voxels: dict[str, np.ndarray]) -> np.ndarray:
        """``set_brick`` for n nodes: ``voxels[name]`` holds their bricks stacked, (n, S, S, S[, C]).
        Encoded in one pass over the batch; returns their brick indices."""
        nodes = self._undecided(nodes)  # before the encoding: a bad node costs nothing
        return self.set_encoded_bricks(nodes, self.layout.encode_many(voxels))

    def set_encoded_bricks(self, nodes, encoded: EncodedBricks) -> np.ndarray:
        """``set_bricks`` for bricks already encoded (e.g. on the device, which must give the
        bytes and statistics ``BrickLayout.encode_many`` gives); ``encoded.raw`` must not
        change afterwards. Returns their brick indices."""
        nodes = self._undecided(nodes)
        if len(encoded.raw) != len(nodes):
            raise GvInputError(f"{len(encoded.raw)} bricks given for {len(nodes)} nodes")
        bricks = self._writer.add_raw_bricks(encoded.raw)
        rec = self._nodes
        rec["kind"][nodes] = BRICK
        rec["brick"][nodes] = bricks
        rec["value"][nodes] = encoded.mean
        rec["min"][nodes] = encoded.min
        rec["max"][nodes] = encoded.max
        return bricks

    def subdivide(self, node: int) -> list[int]:
        """Create the 2³ children of a brick node; returns their ids (x fastest)."""
        return [int(i) for i in self.subdivide_many([node])[0]]

    def subdivide_many(self, nodes) -> np.ndarray:
        """``subdivide`` for many brick nodes of one level: their children's ids, (n, 8)."""
        nodes = self._existing(nodes)
        not_brick = self._nodes["kind"][nodes] != BRICK
        if not_brick.any():
            raise GvError(f"only brick nodes are subdivided (node {int(nodes[not_brick][0])} is not one)")
        done = self._nodes["child"][nodes] != NONE
        if done.any() or len(np.unique(nodes)) != len(nodes):
            raise GvError(f"node {int(nodes[done][0]) if done.any() else int(nodes[0])} is already subdivided")
        levels = self._nodes["level"][nodes]
        if len(nodes) and (levels != levels[0]).any():
            raise GvError("nodes subdivided together must be of one level")
        level = int(levels[0]) + 1 if len(nodes) else 1
        if len(nodes) and level > MAX_DEPTH:
            raise GvInputError(f"depth {level} exceeds the format's maximum {MAX_DEPTH}")
        coords = (2 * self._coords[nodes][:, None, :] + CHILD_OFFSETS[None]).reshape(-1, 3)
        ids = self._new_nodes(8 * len(nodes), level, coords).reshape(-1, 8)
        self._nodes["child"][nodes] = ids[:, 0]
        return ids

    # -- output -----------------------------------------------------------------------------
    def _bfs_order(self) -> np.ndarray:
        """Node ids in breadth-first order, children in child order: one level at a time."""
        child = self._nodes["child"][: self._count].astype(np.int64)
        parts, frontier = [], np.zeros(1, dtype=np.int64)
        while len(frontier):
            parts.append(frontier)
            first = child[frontier]
            first = first[first != NONE]
            frontier = (first[:, None] + np.arange(8)).reshape(-1)
        return np.concatenate(parts)

    def finish(self, provenance: dict | None = None) -> Path:
        """Check that every node is decided, put nodes in breadth-first order, write the file."""
        nodes = self._nodes[: self._count]  # a view: copied only if it must be reordered
        undecided = np.flatnonzero(nodes["kind"] == UNDECIDED)
        if len(undecided):
            self._writer.abort()
            raise GvError(f"{len(undecided)} nodes were never decided (first: node {int(undecided[0])})")
        order = self._bfs_order()
        if not np.array_equal(order, np.arange(len(nodes))):
            new_index = np.zeros(len(nodes), dtype=np.int64)
            new_index[order] = np.arange(len(order))
            nodes = nodes[order]  # a copy
            has_child = nodes["child"] != NONE
            nodes["child"][has_child] = new_index[nodes["child"][has_child].astype(np.int64)]
        return self._writer.finish(nodes, provenance)

    def abort(self) -> None:
        self._writer.abort()

    def __enter__(self) -> OctreeBuilder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is not None:
            self.abort()
        elif not self._writer.finished:
            self.abort()


class BrickQueue:
    """Bricks given one node at a time and stored ``size`` at a time (``set_bricks``), for
    bakers whose nodes come one by one. With ``subdivide`` each stored node is subdivided;
    ``finish()`` stores what is left and returns those children, in the order the nodes came."""

    def __init__(self, builder: OctreeBuilder, *, subdivide: bool, size: int = 1024) -> None:
        self.builder, self.subdivide, self.size = builder, subdivide, size
        self._nodes: list[int] = []
        self._voxels: list[dict[str, np.ndarray]] = []
        self._children: list[np.ndarray] = []

    def add(self, node: int, voxels: dict[str, np.ndarray]) -> None:
        self._nodes.append(node)
        self._voxels.append(voxels)
        if len(self._nodes) >= self.size:
            self._store()

    def _store(self) -> None:
        if not self._nodes:
            return
        stacked = {name: np.stack([v[name] for v in self._voxels]) for name in self._voxels[0]}
        self.builder.set_bricks(self._nodes, stacked)
        if self.subdivide:
            self._children.append(self.builder.subdivide_many(self._nodes).reshape(-1))
        self._nodes, self._voxels = [], []

    def finish(self) -> list[int]:
        self._store()
        return [int(i) for part in self._children for i in part]
