"""Bake an OpenVDB float grid (fog volume or level set) into a ``.gvo`` octree.

The finest octree level is the grid's own lattice: voxel size = the grid's, and gvo global
voxel v is VDB voxel v + I0 (I0 chosen so the active bounding box sits centred in the root
cube), so no resampling happens at the finest level. Level sets become density with the
mesh transfer (``gv.tools.mesh_sdf.density_from_distance``).

Only blocks (one brick's interior, B³ voxels) that overlap the grid's leaf nodes or active
tiles are read; the rest of the grid is inactive tiles or background, hence constant
(background, or −background inside a level set), and is probed with one voxel. The pyramid
is built sparse and bottom-up: each coarser block is the 2× box filter of its 8 children,
and a block whose 8 children are the same constant is that constant. Then the tree is
emitted top-down, a level at a time, through the builder: constant blocks become terminal
(or empty for zero), the others bricks, whose border comes from the neighbouring blocks of
the same level. A vec3 colour grid (``Cd`` or ``color``) comes along in the ``color``
channel, on the same blocks (``gv.tools.vdb_colour``).
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np

from gv.errors import GvInputError
from gv.format.builder import CHILD_OFFSETS, BrickQueue, OctreeBuilder
from gv.format.channels import COLOR, DENSITY, BrickLayout
from gv.format.layout import MAX_DEPTH
from gv.tools.mesh_sdf import density_from_distance, read_block
from gv.tools.vdb_io import VdbSource, read_colour, read_source
from gv.version import __version__

Key = tuple[int, int, int]


class SparsePyramid:
    """Per level: ``bricks`` (block → B³ [z, y, x] densities) and ``const`` (block → value).

    A block in neither map is untouched: constant, its value probed from the grid.
    """

    def __init__(self, src: VdbSource, brick_res: int) -> None:
        self.src, self.b = src, brick_res
        lo, hi = src.grid.evalActiveVoxelBoundingBox()
        lo, hi = np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)
        self.active_lo, self.active_hi = lo, hi
        if src.grid.activeVoxelCount() == 0 or np.any(hi < lo):
            raise GvInputError(f"grid {src.name!r} has no active voxels")
        extent = int((hi - lo + 1).max())
        self.depth = max(0, int(np.ceil(np.log2(extent / brick_res)))) if extent > brick_res else 0
        if self.depth > MAX_DEPTH:
            raise GvInputError(f"grid {src.name!r} spans {extent} voxels: deeper than the format's {MAX_DEPTH} levels")
        side = brick_res << self.depth
        self.index0 = lo - (side - (hi - lo + 1)) // 2
        h = src.voxel_size
        self.origin = src.translation + (self.index0 - 0.5) * h
        self.size = side * h
        self.bricks: list[dict[Key, np.ndarray]] = [{} for _ in range(self.depth + 1)]
        self.const: list[dict[Key, float]] = [{} for _ in range(self.depth + 1)]
        self._probes: dict[tuple[int, Key], float] = {}
        self._accessor = src.grid.getConstAccessor()
        self.colour = None  # the ColourPyramid baked alongside, if any
        self._build_finest()
        for level in range(self.depth - 1, -1, -1):
            self._build_coarser(level)

    def _density(self, values: np.ndarray) -> np.ndarray:
        if self.src.level_set:
            return density_from_distance(values, self.src.voxel_size)
        return np.asarray(values, dtype=np.float32)

    def _touched_blocks(self) -> set[Key]:
        """Blocks that overlap a leaf node or an active tile of the grid.

        The tree is probed one node at a time, from the root's children down, rather than
        iterated voxel by voxel: a level set of a million active voxels has only a few
        thousand leaves. Leaves can hold inactive voxels too; blocks made only of those
        come out constant when read, as an untouched block would."""
        acc, lo, hi = self._accessor, self.active_lo, self.active_hi
        b, top = self.b, (self.b << self.depth) - 1
        spans = [1 << bits for bits in itertools.accumulate(reversed(self.src.grid.nodeLog2Dims()[1:]))]
        spans.reverse()  # cell span of each tree depth's values: 4096, 128, 8 for the usual 5-4-3 tree
        out: set[Key] = set()

        def cover(c_lo: np.ndarray, c_hi: np.ndarray) -> None:
            k_lo = (np.maximum(c_lo, lo) - self.index0).clip(0, top) // b
            k_hi = (np.minimum(c_hi, hi) - self.index0).clip(0, top) // b
            xs, ys, zs = (range(int(a), int(z) + 1) for a, z in zip(k_lo, k_hi, strict=True))
            out.update(itertools.product(xs, ys, zs))

        def visit(depth: int, box_lo: np.ndarray, box_hi: np.ndarray) -> None:
            span = spans[depth]
            first, last = np.maximum(box_lo, lo) // span, np.minimum(box_hi, hi) // span
            for cell in itertools.product(*(range(int(a), int(z) + 1) for a, z in zip(first, last, strict=True))):
                c_lo = np.asarray(cell, dtype=np.int64) * span
                c_hi = c_lo + span - 1
                probe = tuple(int(v) for v in np.maximum(c_lo, lo))
                held_at = acc.getValueDepth(probe)
                if held_at > depth and depth + 1 < len(spans):
                    visit(depth + 1, c_lo, c_hi)  # a child node: look inside
                elif held_at > depth or (held_at == depth and acc.isValueOn(probe)):
                    cover(c_lo, c_hi)  # a leaf, or an active tile of this cell's size

        visit(0, lo, hi)
        return out

    def _build_finest(self) -> None:
        d, b = self.depth, self.b
        for key in sorted(self._touched_blocks()):
            values = self._density(read_block(self.src.grid, tuple(self.index0 + b * np.asarray(key)), b))
            self._store(d, key, values)

    def _store(self, level: int, key: Key, values: np.ndarray) -> None:
        first = values.flat[0]
        if np.all(values == first):
            self.const[level][key] = float(first)
        else:
            self.bricks[level][key] = values

    def _build_coarser(self, level: int) -> None:
        b = self.b
        fine = level + 1
        parents = sorted({(k[0] >> 1, k[1] >> 1, k[2] >> 1) for k in (*self.bricks[fine], *self.const[fine])})
        for key in parents:
            children: list[Key] = [
                (2 * key[0] + int(o[0]), 2 * key[1] + int(o[1]), 2 * key[2] + int(o[2])) for o in CHILD_OFFSETS
            ]
            if not any(c in self.bricks[fine] for c in children):
                values = {self.block_value(fine, c) for c in children}
                if len(values) == 1:
                    self.const[level][key] = values.pop()
                    continue
            big = np.zeros((2 * b, 2 * b, 2 * b), dtype=np.float32)
            for c, off in zip(children, CHILD_OFFSETS, strict=True):
                x, y, z = (int(o) * b for o in off)
                big[z : z + b, y : y + b, x : x + b] = self.block(fine, c)
            # A filtered block is a brick even if it comes out constant: its children are not.
            self.bricks[level][key] = big.reshape(b, 2, b, 2, b, 2).mean(axis=(1, 3, 5))

    def block_value(self, level: int, key: Key) -> float:
        """The constant of a block that is not a brick."""
        if key in self.const[level]:
            return self.const[level][key]
        cached = self._probes.get((level, key))
        if cached is None:
            span = self.b << (self.depth - level)
            centre = self.index0 + span * np.asarray(key) + span // 2
            raw = np.float32(self._accessor.getValue(tuple(int(c) for c in centre)))
            cached = float(self._density(np.asarray([raw]))[0])
            self._probes[(level, key)] = cached
        return cached

    def block(self, level: int, key: Key) -> np.ndarray:
        arr = self.bricks[level].get(key)
        if arr is not None:
            return arr
        return np.full((self.b,) * 3, self.block_value(level, key), dtype=np.float32)

    def padded(self, level: int, key: Key) -> np.ndarray:
        """The block with its 1-voxel border from the 26 neighbours, (B+2)³ [z, y, x]."""

        def block_of(k: Key):
            arr = self.bricks[level].get(k)
            return self.block_value(level, k) if arr is None else arr

        return pad_block(key, self.b, block_of)


def pad_block(key: Key, b: int, block_of) -> np.ndarray:
    """(B+2)³[×C] [z, y, x(, c)]: ``block_of(key)`` and a 1-voxel border from its 26
    neighbours; ``block_of`` gives a B³[×C] array or, for a constant block, its value."""
    centre = np.asarray(block_of(key), dtype=np.float32)
    out = np.zeros((b + 2,) * 3 + centre.shape[3:], dtype=np.float32)
    src_sl = {-1: slice(b - 1, b), 0: slice(0, b), 1: slice(0, 1)}
    dst_sl = {-1: slice(0, 1), 0: slice(1, b + 1), 1: slice(b + 1, b + 2)}
    for dz, dy, dx in itertools.product((-1, 0, 1), repeat=3):
        arr = centre if dz == dy == dx == 0 else np.asarray(block_of((key[0] + dx, key[1] + dy, key[2] + dz)))
        dst = (dst_sl[dz], dst_sl[dy], dst_sl[dx])
        out[dst] = arr[src_sl[dz], src_sl[dy], src_sl[dx]] if arr.ndim >= 3 else arr
    return out


def bake_vdb(
    path_in: str | os.PathLike[str],
    path_out: str | os.PathLike[str],
    *,
    grid: str | None = None,
    colour_grid: str | None = None,
    brick_res: int = 8,
    codec: str = "zstd",
) -> tuple[Path, SparsePyramid]:
    """Bake the float grid ``grid`` (default: see ``read_source``) and, where the file has
    one, the vec3 colour grid ``colour_grid`` (default ``Cd``, else ``color``) into its
    ``color`` channel; returns the output path and the density pyramid (``.colour`` set)."""
    from gv.tools.vdb_colour import ColourPyramid  # builds on SparsePyramid, defined above

    src = read_source(path_in, grid)
    colour_src = read_colour(path_in, colour_grid)
    layout = BrickLayout(brick_res, 1, (DENSITY, COLOR) if colour_src is not None else (DENSITY,))
    pyr = SparsePyramid(src, brick_res)
    colour = ColourPyramid(colour_src, pyr) if colour_src is not None else None
    pyr.colour = colour
    with OctreeBuilder(path_out, layout, origin=tuple(pyr.origin), size=pyr.size, codec=codec) as b:
        frontier = [b.root]
        for level in range(pyr.depth + 1):  # a level at a time, so that bricks are stored in batches
            queue = BrickQueue(b, subdivide=level < pyr.depth)
            for node, ijk in zip(frontier, b.coords_many(frontier).tolist(), strict=True):
                key = (ijk[0], ijk[1], ijk[2])
                if key in pyr.bricks[level]:
                    voxels = {"density": pyr.padded(level, key)}
                    if colour is not None:
                        voxels["color"] = colour.padded(level, key)
                    queue.add(node, voxels)
                    continue
                value = pyr.block_value(level, key)
                if value == 0.0:
                    b.set_empty(node)
                else:
                    values: dict[str, object] = {"density": value}
                    if colour is not None:
                        values["color"] = colour.mean(level, key)
                    b.set_terminal(node, values)
            frontier = queue.finish()
        prov = {
            "tool": "gv-bake vdb",
            "version": __version__,
            "parameters": {
                "input": Path(path_in).name,
                "grid": src.name,
                "colour_grid": colour_src.name if colour_src is not None else None,
                "class": "level set" if src.level_set else "fog volume",
                "voxel_size": src.voxel_size,
                "index_origin": [int(c) for c in pyr.index0],
                "brick_res": brick_res,
            },
        }
        return b.finish(prov), pyr
