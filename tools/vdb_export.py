"""Export one level of a ``.gvo`` octree's ``density`` as an OpenVDB fog volume.

The grid is named ``density``, has class ``fog volume``, background 0, and a transform
with voxel size h = size/(brick_res·2^L) whose voxel (i, j, k) is the octree's global
voxel (i, j, k) of level L, centred at origin + h·(i + ½) as in docs/FILESPEC.md. Bricks of
level L are copied as stored; terminal nodes above L are filled with their constant (as
active tiles, not voxel by voxel); a brick with no children above L (the finest data
there) is upsampled to level L by trilinear interpolation inside the brick, which is what
a renderer would sample. Empty nodes stay inactive.

With ``surface=True`` a second grid, ``surface``, of class ``level set`` comes along, as
Houdini and Blender expect for surfaces: φ = (½ − density)·h inverts the transfer density =
clamp(½ − φ/h, 0, 1) of the mesh and level-set bakers, exact where 0 < density < 1; voxels
beyond the transition are clamped to the band ±BAND·h, the background is BAND·h, and
terminal (dense) regions are inactive inside tiles of value −BAND·h.
"""

from __future__ import annotations

import os

import numpy as np
import pyopenvdb as vdb

from gv.errors import GvInputError
from gv.format.builder import CHILD_OFFSETS
from gv.format.layout import BRICK, NONE, TERMINAL
from gv.format.reader import GvoFile
from gv.tools.vdb_io import linear_transform, write_grids_atomic
from gv.version import __version__

BAND = 3  # half-width of the exported level set's narrow band, in voxels


def _upsample(brick: np.ndarray, brick_res: int, factor: int) -> np.ndarray:
    """Trilinear samples of a bordered brick [z, y, x] at the centres of a factor× finer lattice."""
    n = brick_res * factor
    # Fine voxel u of the node sits at (u + ½)/factor in interior-voxel units; + border − ½.
    t = (np.arange(n, dtype=np.float64) + 0.5) / factor + 0.5
    i0 = np.clip(np.floor(t).astype(np.int64), 0, brick_res)
    w = (t - i0).astype(np.float32)
    out = brick
    for axis in range(3):
        lo = np.take(out, i0, axis=axis)
        hi = np.take(out, i0 + 1, axis=axis)
        shape = [1, 1, 1]
        shape[axis] = n
        ww = w.reshape(shape)
        out = lo * (1 - ww) + hi * ww
    return out.astype(np.float32)


def _surface_grid(h: float, transform) -> vdb.FloatGrid:
    grid = vdb.FloatGrid(background=BAND * h)
    grid.name = "surface"
    grid.gridClass = vdb.GridClass.LEVEL_SET
    grid.transform = transform
    return grid


def export_level(
    path_in: str | os.PathLike[str],
    path_out: str | os.PathLike[str],
    level: int | None = None,
    *,
    surface: bool = False,
) -> dict:
    """Write the level (default: the deepest) to ``path_out``; returns a summary."""
    with GvoFile(path_in) as f:
        if "density" not in [c.name for c in f.layout.channels]:
            raise GvInputError(f"{path_in}: no density channel to export")
        level = f.max_depth if level is None else int(level)
        if not 0 <= level <= f.max_depth:
            raise GvInputError(f"level {level} is not in 0..{f.max_depth} (the file's levels)")
        sl = f.layout.component_slices()["density"]
        b, border = f.layout.brick_res, f.layout.border
        h = f.size / (b << level)
        grid = vdb.FloatGrid(background=0.0)
        grid.name = "density"
        grid.gridClass = vdb.GridClass.FOG_VOLUME
        grid.transform = linear_transform(h, np.asarray(f.origin) + h / 2)
        level_set = _surface_grid(h, linear_transform(h, np.asarray(f.origin) + h / 2)) if surface else None
        nodes = f.nodes
        stack = [(0, np.zeros(3, dtype=np.int64))]
        bricks_copied = 0
        while stack:
            index, coords = stack.pop()
            rec = nodes[index]
            d = int(rec["level"])
            span = b << (level - d)  # level-L voxels per side of this node
            lo = coords * span
            if rec["kind"] == TERMINAL:
                value = float(rec["value"][sl][0])
                if value != 0.0:
                    grid.fill(tuple(int(c) for c in lo), tuple(int(c) for c in lo + span - 1), value, True)
                if level_set is not None and value >= 0.5:
                    corner, far = tuple(int(c) for c in lo), tuple(int(c) for c in lo + span - 1)
                    level_set.fill(corner, far, -BAND * h, False)
            elif rec["kind"] == BRICK:
                if d < level and rec["child"] != NONE:
                    first = int(rec["child"])
                    stack.extend((first + c, 2 * coords + CHILD_OFFSETS[c]) for c in range(8))
                    continue
                dens = f.read_brick(int(rec["brick"]))["density"][..., 0]
                if d == level:
                    block = dens[border : border + b, border : border + b, border : border + b]
                else:
                    block = _upsample(dens, b, 1 << (level - d))
                grid.copyFromArray(np.ascontiguousarray(block.transpose(2, 1, 0)), ijk=tuple(int(c) for c in lo))
                if level_set is not None:
                    phi = np.clip((0.5 - block) * h, -BAND * h, BAND * h).astype(np.float32)
                    level_set.copyFromArray(np.ascontiguousarray(phi.transpose(2, 1, 0)), ijk=tuple(int(c) for c in lo))
                bricks_copied += 1
        origin, size = f.origin, f.size
    meta = {"creator": f"gv-bake export-vdb {__version__}", "gv_level": level}
    write_grids_atomic(path_out, [grid] + ([level_set] if level_set is not None else []), meta)
    return {
        "output": str(path_out),
        "level": level,
        "voxel_size": h,
        "origin": origin,
        "size": size,
        "active_voxels": int(grid.activeVoxelCount()),
        "bricks": bricks_copied,
    }
