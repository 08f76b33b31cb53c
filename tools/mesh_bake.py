"""Bake a closed triangle mesh into a ``.gvo`` octree, level by level, top-down.

For each level d (voxel size h = size/(B·2^d)) the mesh's signed distance is built as a
sparse narrow-band OpenVDB level set on that level's lattice (``gv.tools.mesh_sdf``); the
nodes of the level's frontier read their (B+2)³ voxels from it. A node whose voxels are
all farther than ``CLASSIFY_MARGIN``·h outside the surface is empty, all that far inside
is terminal (density 1, the mean surface colour); the rest get a brick (density from the
distance, colour from ``gv.tools.mesh_color``) and, above the deepest level, 8 children.
Only one level's level set lives at a time, and only the band around the surface is
stored, so memory follows the surface area at the finest level, never its bounds.

The root cube is the mesh's bounding cube, centred, grown by one level-0 voxel on each
side so that the half-voxel ramp of the coarsest surface stays inside it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gv.errors import GvInputError
from gv.format.builder import BrickQueue, OctreeBuilder
from gv.format.channels import COLOR, DENSITY, BrickLayout
from gv.format.layout import MAX_DEPTH
from gv.tools.mesh_color import LevelColour, SurfaceSamples
from gv.tools.mesh_io import Mesh
from gv.tools.mesh_sdf import CLASSIFY_MARGIN, density_from_distance, level_set, level_voxel_size, read_block

DEFAULT_COLOUR = (0.8, 0.8, 0.8, 1.0)


@dataclass
class BakeReport:
    path: Path
    origin: np.ndarray
    size: float
    per_level: list[dict[str, int]] = field(default_factory=list)  # empty/terminal/brick counts


def bounding_cube(vertices: np.ndarray, brick_res: int) -> tuple[np.ndarray, float]:
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    extent = float((hi - lo).max())
    if not extent > 0:
        raise GvInputError("the mesh is flat or a point: its bounding box has no extent")
    size = extent / (1.0 - 2.0 / brick_res)
    return (lo + hi) / 2 - size / 2, size


def bake_mesh(
    path: str | os.PathLike[str],
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    colour_mesh: Mesh | None = None,
    depth: int = 5,
    brick_res: int = 8,
    codec: str = "zstd",
    colour: tuple[float, float, float, float] = DEFAULT_COLOUR,
    provenance: dict | None = None,
    progress: Callable[[str], None] | None = None,
) -> BakeReport:
    """Bake a closed mesh with outward faces (see ``gv.tools.mesh_repair``) down to ``depth``.

    Colour comes from ``colour_mesh`` (the mesh as loaded, before repair renumbered it) if
    it has any, else it is the constant ``colour``.
    """
    if not 0 <= depth <= MAX_DEPTH:
        raise GvInputError(f"depth {depth} is not in 0..{MAX_DEPTH}")
    layout = BrickLayout(brick_res, 1, (DENSITY, COLOR))
    origin, size = bounding_cube(vertices, brick_res)
    side = layout.side
    samples = None
    if colour_mesh is not None and colour_mesh.has_colour:
        samples = SurfaceSamples(colour_mesh, level_voxel_size(size, brick_res, depth))
    base = np.asarray(samples.mean if samples is not None else colour, dtype=np.float32)
    report = BakeReport(Path(path), origin, size)
    with OctreeBuilder(path, layout, origin=tuple(origin), size=size, codec=codec) as b:
        frontier = [b.root]
        for level in range(depth + 1):
            if not frontier:
                break
            h = level_voxel_size(size, brick_res, level)
            grid = level_set(vertices, faces, origin, h)
            colours = LevelColour(samples, origin, h, brick_res << level) if samples is not None else None
            counts = {"empty": 0, "terminal": 0, "brick": 0}
            queue = BrickQueue(b, subdivide=level < depth)
            margin = CLASSIFY_MARGIN * h
            for node in frontier:
                ijk0 = np.asarray(b.coords(node), dtype=np.int64) * brick_res - layout.border
                phi = read_block(grid, tuple(ijk0), side)
                if phi.min() > margin:
                    b.set_empty(node)
                    counts["empty"] += 1
                elif phi.max() < -margin:
                    b.set_terminal(node, {"density": 1.0, "color": base})
                    counts["terminal"] += 1
                else:
                    rgba = (
                        colours.block(ijk0, side) if colours is not None else np.broadcast_to(base, (side,) * 3 + (4,))
                    )
                    queue.add(node, {"density": density_from_distance(phi, h), "color": rgba})
                    counts["brick"] += 1
            next_frontier = queue.finish()
            del grid, colours
            report.per_level.append(counts)
            if progress is not None:
                progress(
                    f"level {level}: voxel size {h:.4g}, {counts['brick']} bricks, "
                    f"{counts['terminal']} terminal, {counts['empty']} empty"
                )
            frontier = next_frontier
        b.finish(provenance or {"tool": "gv-bake mesh"})
    return report
