"""Export one level of a ``.gvo`` octree as OpenVDB grids, named and classed as Houdini and
Blender expect.

``density`` (class ``fog volume``, background 0) has a transform with voxel size
h = size/(brick_res·2^L) whose voxel (i, j, k) is the octree's global voxel (i, j, k) of
level L, centred at origin + h·(i + ½) as in docs/FILESPEC.md. Bricks of level L are copied
as stored; terminal nodes above L are filled with their constant (as active tiles, not voxel
by voxel); a brick with no children above L (the finest data there) is upsampled to level L
by trilinear interpolation inside the brick, which is what a renderer would sample. Empty
nodes stay inactive. The other grids share that transform and that tree walk:

- ``Cd``: the ``color`` channel's RGB as a vec3 grid of vector type ``invariant`` (the
  name Houdini gives point and volume colour; Blender reads any vec3 grid as colour).
- ``N`` (with ``normals=True``): unit normals, vector type ``covariant normalize``, from the
  file's ``normal`` channel, or where it has none from −∇density.
- ``surface`` (with ``surface=True``): a level set, the true signed distance to the
  density's ½ isosurface over a narrow band of ``band`` voxels each side (OpenVDB's and
  Houdini's standard 3), background band·h, negative and inactive inside. The isosurface is
  meshed and the mesh turned back into a level set by OpenVDB itself, because the density
  only encodes distance inside its one-voxel ramp (clamp(½ − φ/h, 0, 1)), not beyond.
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

BAND = 3.0  # half-width of the exported level set's narrow band, in voxels (vdb.LEVEL_SET_HALF_WIDTH)


def _upsample(brick: np.ndarray, brick_res: int, factor: int) -> np.ndarray:
    """Trilinear samples of a bordered brick [z, y, x(, c)] at the centres of a factor× finer lattice."""
    n = brick_res * factor
    # Fine voxel u of the node sits at (u + ½)/factor in interior-voxel units; + border − ½.
    t = (np.arange(n, dtype=np.float64) + 0.5) / factor + 0.5
    i0 = np.clip(np.floor(t).astype(np.int64), 0, brick_res)
    w = (t - i0).astype(np.float32)
    out = brick
    for axis in range(3):
        lo = np.take(out, i0, axis=axis)
        hi = np.take(out, i0 + 1, axis=axis)
        shape = [1] * out.ndim
        shape[axis] = n
        ww = w.reshape(shape)
        out = lo * (1 - ww) + hi * ww
    return out.astype(np.float32)


def _normalised(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(length > 1e-12, v / np.maximum(length, 1e-12), 0.0).astype(np.float32)


def _new_grid(kind, name: str, transform, grid_class=None, vector_type=None, background=None):
    grid = kind() if background is None else kind(background=background)
    grid.name = name
    grid.transform = transform
    grid.creator = f"gv {__version__}"
    if grid_class is not None:
        grid.gridClass = grid_class
    if vector_type is not None:
        grid.vectorType = vector_type
    return grid


def level_set_from_density(density: vdb.FloatGrid, band: float = BAND) -> vdb.FloatGrid:
    """The signed distance to the ½ isosurface of a fog grid, over ±band voxels."""
    points, triangles, quads = density.convertToPolygons(isovalue=0.5, adaptivity=0.0)
    if len(points) == 0:
        raise GvInputError("the density never crosses 1/2: there is no surface to export as a level set")
    grid = vdb.FloatGrid.createLevelSetFromPolygons(
        points, triangles=triangles, quads=quads, transform=density.transform, halfWidth=float(band)
    )
    grid.name = "surface"
    grid.creator = f"gv {__version__}"
    return grid


def export_level(
    path_in: str | os.PathLike[str],
    path_out: str | os.PathLike[str],
    level: int | None = None,
    *,
    surface: bool = False,
    normals: bool = False,
    band: float = BAND,
) -> dict:
    """Write the level (default: the deepest) to ``path_out``; returns a summary."""
    if not band >= 1.0:
        raise GvInputError(f"narrow band {band} voxels: it must be at least 1")
    with GvoFile(path_in) as f:
        channels = [c.name for c in f.layout.channels]
        if "density" not in channels:
            raise GvInputError(f"{path_in}: no density channel to export")
        level = f.max_depth if level is None else int(level)
        if not 0 <= level <= f.max_depth:
            raise GvInputError(f"level {level} is not in 0..{f.max_depth} (the file's levels)")
        slices = f.layout.component_slices()
        b, border = f.layout.brick_res, f.layout.border
        h = f.size / (b << level)
        xf = linear_transform(h, np.asarray(f.origin) + h / 2)
        grids = {"density": _new_grid(vdb.FloatGrid, "density", xf, vdb.GridClass.FOG_VOLUME, background=0.0)}
        if "color" in channels:
            grids["color"] = _new_grid(vdb.Vec3SGrid, "Cd", xf, vector_type=vdb.VectorType.INVARIANT)
        if normals:
            grids["normal"] = _new_grid(vdb.Vec3SGrid, "N", xf, vector_type=vdb.VectorType.COVARIANT_NORMALIZE)
        has_normals = "normal" in channels
        nodes = f.nodes
        stack = [(0, np.zeros(3, dtype=np.int64))]
        bricks_copied = 0
        while stack:
            index, coords = stack.pop()
            rec = nodes[index]
            d = int(rec["level"])
            span = b << (level - d)  # level-L voxels per side of this node
            lo = tuple(int(c) for c in coords * span)
            if rec["kind"] == TERMINAL:
                far = tuple(c + span - 1 for c in lo)
                value = rec["value"]
                density = float(value[slices["density"]][0])
                if density != 0.0:
                    grids["density"].fill(lo, far, density, True)
                if "color" in grids:
                    grids["color"].fill(lo, far, tuple(float(v) for v in value[slices["color"]][:3]), True)
                if "normal" in grids and has_normals:  # a constant has no gradient: only a stored normal
                    unit = _normalised(value[slices["normal"]][:3])
                    grids["normal"].fill(lo, far, tuple(float(v) for v in unit), True)
            elif rec["kind"] == BRICK:
                if d < level and rec["child"] != NONE:
                    first = int(rec["child"])
                    stack.extend((first + c, 2 * coords + CHILD_OFFSETS[c]) for c in range(8))
                    continue
                voxels = f.read_brick(int(rec["brick"]))
                blocks = {}
                if normals and not has_normals:
                    # −∇density over the bordered brick, so that its edges get central differences
                    # too; [z, y, x] axes reversed into (x, y, z) components.
                    grad = np.gradient(voxels["density"][..., 0])
                    voxels["normal"] = -np.stack(grad[::-1], axis=-1).astype(np.float32)
                for name in grids:
                    source = voxels[name]
                    if d == level:
                        block = source[border : border + b, border : border + b, border : border + b]
                    else:
                        block = _upsample(source, b, 1 << (level - d))
                    blocks[name] = _normalised(block[..., :3]) if name == "normal" else block
                grids["density"].copyFromArray(
                    np.ascontiguousarray(blocks["density"][..., 0].transpose(2, 1, 0)), ijk=lo
                )
                for name in ("color", "normal"):
                    if name in grids:
                        vec = np.ascontiguousarray(blocks[name][..., :3].transpose(2, 1, 0, 3))
                        grids[name].copyFromArray(vec, ijk=lo)
                bricks_copied += 1
        origin, size = f.origin, f.size
    out = list(grids.values())
    if surface:
        out.append(level_set_from_density(grids["density"], band))
    meta = {"creator": f"gv-bake export-vdb {__version__}", "gv_level": level}
    write_grids_atomic(path_out, out, meta)
    return {
        "output": str(path_out),
        "level": level,
        "voxel_size": h,
        "origin": origin,
        "size": size,
        "grids": [g.name for g in out],
        "active_voxels": int(grids["density"].activeVoxelCount()),
        "bricks": bricks_copied,
    }
