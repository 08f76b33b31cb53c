"""Reading grids from and writing grids to ``.vdb`` files, with gv's refusals.

OpenVDB's conventions that the rest of gv relies on: voxel (i, j, k) of a grid with a linear
transform T has its centre at world position T(i, j, k); a level set (class ``level set``)
stores signed distance in world units, negative inside, ±background outside its narrow
band; a fog volume (class ``fog volume``) stores density, background 0. Houdini and Blender
look for the names ``density`` and ``surface``.

Only grids of float values with an axis-aligned, uniform-scale transform are read: gv's
octree is a cube of cubic voxels, and resampling a rotated grid is not done here.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyopenvdb as vdb

from gv.errors import GvInputError

DEFAULT_GRIDS = ("density", "surface")  # tried in this order when no name is given


@dataclass(frozen=True)
class VdbSource:
    grid: vdb.FloatGrid
    name: str
    level_set: bool
    voxel_size: float
    translation: np.ndarray  # world position of voxel (0, 0, 0)'s centre


def list_grids(path: str | os.PathLike[str]) -> list[tuple[str, str, str]]:
    """(name, value type, class) of every grid in the file."""
    p = Path(path)
    if not p.is_file():
        raise GvInputError(f"{p}: no such file")
    try:
        grids = vdb.readAllGridMetadata(str(p))
    except (OSError, RuntimeError, ValueError) as exc:
        raise GvInputError(f"{p}: not a readable .vdb file ({exc})") from None
    return [(g.name, g.valueTypeName, g.gridClass) for g in grids]


def _describe(grids: list[tuple[str, str, str]]) -> str:
    if not grids:
        return "the file has no grids"
    return "the file has: " + ", ".join(f"{n!r} ({t}, {c})" for n, t, c in grids)


def read_source(path: str | os.PathLike[str], name: str | None = None) -> VdbSource:
    """Open one float grid: ``name``, else ``density``, else ``surface``."""
    grids = list_grids(path)
    names = [g[0] for g in grids]
    if name is None:
        name = next((n for n in DEFAULT_GRIDS if n in names), None)
        if name is None:
            raise GvInputError(
                f"{path}: no grid named {' or '.join(DEFAULT_GRIDS)}; pick one with --grid; {_describe(grids)}"
            )
    elif name not in names:
        raise GvInputError(f"{path}: no grid named {name!r}; {_describe(grids)}")
    value_type = grids[names.index(name)][1]
    if value_type != "float":
        raise GvInputError(f"{path}: grid {name!r} holds {value_type} values; only float grids can be baked")
    grid = vdb.read(str(path), name)
    h, t = _uniform_transform(grid.transform, f"{path}: grid {name!r}")
    return VdbSource(grid, name, grid.gridClass == vdb.GridClass.LEVEL_SET, h, t)


def _uniform_transform(transform: vdb.Transform, what: str) -> tuple[float, np.ndarray]:
    if not transform.isLinear:
        raise GvInputError(f"{what}: a {transform.typeName} transform is not linear; only axis-aligned uniform grids")
    t = np.asarray(transform.indexToWorld((0, 0, 0)), dtype=np.float64)
    axes = np.array([transform.indexToWorld(e) for e in np.eye(3)], dtype=np.float64) - t
    h = float(transform.voxelSize()[0])  # exact, unlike a difference of two world positions
    if not (np.isfinite(h) and h > 0 and np.allclose(axes, h * np.eye(3), rtol=1e-6, atol=0.0)):
        raise GvInputError(f"{what}: transform is not axis-aligned with uniform voxels (axes {axes.tolist()})")
    return h, t


def linear_transform(voxel_size: float, translation: np.ndarray) -> vdb.Transform:
    """Uniform scale ``voxel_size``, voxel (0, 0, 0) centred at ``translation``."""
    h = float(voxel_size)
    m = [[h, 0.0, 0.0, 0.0], [0.0, h, 0.0, 0.0], [0.0, 0.0, h, 0.0], [*map(float, translation), 1.0]]
    return vdb.createLinearTransform(m)


def write_grids_atomic(path: str | os.PathLike[str], grids: list[vdb.FloatGrid], metadata: dict) -> Path:
    """Write through a temporary file in the target's folder, renamed over it when complete."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise GvInputError(f"output folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    os.close(fd)
    try:
        vdb.write(tmp, grids=grids, metadata=metadata)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target
