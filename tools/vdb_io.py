"""Reading grids from and writing grids to ``.vdb`` files, with gv's refusals.

OpenVDB's conventions that the rest of gv relies on: voxel (i, j, k) of a grid with a linear
transform T has its centre at world position T(i, j, k); a level set (class ``level set``)
stores signed distance in world units, negative inside, ±background outside its narrow
band; a fog volume (class ``fog volume``) stores density, background 0. Houdini and Blender
look for the names ``density`` and ``surface`` (else take the first float grid), and for
colour in a vec3 grid ``Cd`` (Houdini) or ``color``.

Float grids are baked, vec3 grids read as colour. gv's octree is a cube of cubic voxels: a grid whose
linear transform is rotated, sheared or non-uniform is resampled first, trilinearly, onto an
axis-aligned lattice whose voxel is the grid's smallest voxel edge, through a dense copy of
its active bounding box (refused beyond MAX_RESAMPLE_VOXELS, with a message saying so).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyopenvdb as vdb

from gv.atomic import atomic_output
from gv.errors import GvInputError

DEFAULT_GRIDS = ("density", "surface")  # tried in this order when no name is given, then the first float grid
COLOUR_GRIDS = ("Cd", "color")  # Houdini's name, then Blender's and gv's
MAX_RESAMPLE_VOXELS = 256**3  # a dense float32 copy of 64 MiB on each side of the resampling


@dataclass(frozen=True)
class VdbSource:
    grid: vdb.FloatGrid
    name: str
    level_set: bool
    voxel_size: float
    translation: np.ndarray  # world position of voxel (0, 0, 0)'s centre
    fallback: bool = False  # taken as the first float grid, for want of density or surface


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
    """Open one float grid: ``name``, else ``density``, else ``surface``, else the first float
    grid in the file (as Houdini and Blender do; ``fallback`` says so)."""
    grids = list_grids(path)
    names = [g[0] for g in grids]
    fallback = False
    if name is None:
        name = next((n for n in DEFAULT_GRIDS if n in names), None)
        if name is None:
            name = next((n for n, t, _ in grids if t == "float"), None)
            fallback = True
        if name is None:
            raise GvInputError(f"{path}: no float grid to bake; {_describe(grids)}")
    elif name not in names:
        raise GvInputError(f"{path}: no grid named {name!r}; {_describe(grids)}")
    value_type = grids[names.index(name)][1]
    if value_type != "float":
        raise GvInputError(f"{path}: grid {name!r} holds {value_type} values; only float grids can be baked")
    grid = vdb.read(str(path), name)
    what = f"{path}: grid {name!r}"
    if not grid.transform.isLinear:
        raise GvInputError(f"{what}: a {grid.transform.typeName} transform is not linear; it cannot be resampled")
    if not _is_axis_aligned(grid.transform):
        grid = resample_axis_aligned(grid, what)
    h, t = _uniform_transform(grid.transform, what)
    return VdbSource(grid, name, grid.gridClass == vdb.GridClass.LEVEL_SET, h, t, fallback)


def read_colour(path: str | os.PathLike[str], name: str | None = None) -> vdb.Vec3SGrid | None:
    """The vec3 colour grid: ``name``, else ``Cd``, else ``color``; None if the file has neither."""
    grids = list_grids(path)
    names = [g[0] for g in grids]
    if name is None:
        name = next((n for n in COLOUR_GRIDS if n in names), None)
        if name is None:
            return None
    elif name not in names:
        raise GvInputError(f"{path}: no colour grid named {name!r}; {_describe(grids)}")
    value_type = grids[names.index(name)][1]
    if value_type != "vec3s":
        raise GvInputError(f"{path}: colour grid {name!r} holds {value_type} values, not vec3s")
    grid = vdb.read(str(path), name)
    if not grid.transform.isLinear:
        raise GvInputError(f"{path}: colour grid {name!r} has a {grid.transform.typeName} transform, not linear")
    return grid


def index_of_world(transform: vdb.Transform):
    """world (N, 3) → fractional index (N, 3) of a linear transform, vectorised."""
    t, axes = _axes(transform)
    inverse = np.linalg.inv(axes)
    return lambda world: (np.asarray(world, dtype=np.float64) - t) @ inverse


def _axes(transform: vdb.Transform) -> tuple[np.ndarray, np.ndarray]:
    """(world position of voxel (0,0,0), rows = world offsets of one step along i, j, k)."""
    t = np.asarray(transform.indexToWorld((0, 0, 0)), dtype=np.float64)
    return t, np.array([transform.indexToWorld(e) for e in np.eye(3)], dtype=np.float64) - t


def _is_axis_aligned(transform: vdb.Transform) -> bool:
    _, axes = _axes(transform)
    h = float(transform.voxelSize()[0])
    return bool(np.isfinite(h) and h > 0 and np.allclose(axes, h * np.eye(3), rtol=1e-6, atol=0.0))


def trilinear(values: np.ndarray, ijk: np.ndarray, outside) -> np.ndarray:
    """Trilinear samples of ``values`` [i, j, k(, c)] at fractional indices (N, 3); ``outside`` beyond."""
    base = np.floor(ijk).astype(np.int64)
    w = ijk - base
    n = np.array(values.shape[:3])
    tail = values.shape[3:]  # components of a vector grid
    out = np.zeros((len(ijk), *tail), dtype=np.float64)
    for corner in range(8):
        off = np.array([(corner >> a) & 1 for a in range(3)])
        idx = base + off
        inside = np.all((idx >= 0) & (idx < n), axis=1)
        v = np.zeros((len(ijk), *tail), dtype=np.float64) + outside
        v[inside] = values[idx[inside, 0], idx[inside, 1], idx[inside, 2]]
        weight = np.prod(np.where(off == 1, w, 1.0 - w), axis=1)
        out += weight.reshape(-1, *(1,) * len(tail)) * v
    return out


def resample_axis_aligned(grid: vdb.FloatGrid, what: str) -> vdb.FloatGrid:
    """The grid on an axis-aligned lattice of cubic voxels (its smallest voxel edge)."""
    t, axes = _axes(grid.transform)
    h = float(np.min(np.linalg.norm(axes, axis=1)))
    if not (np.isfinite(h) and h > 0) or abs(np.linalg.det(axes)) < 1e-300:
        raise GvInputError(f"{what}: the transform is singular")
    lo, hi = (np.asarray(c, dtype=np.int64) for c in grid.evalActiveVoxelBoundingBox())
    shape = tuple(int(x) for x in hi - lo + 1)
    background = float(grid.background)
    source = np.full(shape, background, dtype=np.float32)
    if min(shape) <= 0:
        raise GvInputError(f"{what}: the grid has no active voxels")
    corners = np.array([[(c >> a) & 1 for a in range(3)] for c in range(8)], dtype=np.float64)
    world = t + ((lo - 0.5) + corners * (hi - lo + 1)) @ axes
    w_lo, w_hi = world.min(axis=0), world.max(axis=0)
    n = np.ceil((w_hi - w_lo) / h).astype(np.int64)
    if int(np.prod(n)) > MAX_RESAMPLE_VOXELS or int(np.prod(shape)) > MAX_RESAMPLE_VOXELS:
        raise GvInputError(
            f"{what}: resampling this rotated grid needs a dense {tuple(n.tolist())} lattice, over the "
            f"{MAX_RESAMPLE_VOXELS}-voxel limit; give an axis-aligned grid"
        )
    grid.copyToArray(source, ijk=tuple(int(c) for c in lo))
    i, j, k = np.meshgrid(*(np.arange(m) for m in n), indexing="ij")
    centres = w_lo + (np.stack([i, j, k], axis=-1).reshape(-1, 3) + 0.5) * h
    ijk = np.linalg.solve(axes.T, (centres - t).T).T - lo
    values = trilinear(source, ijk, background).reshape(tuple(n)).astype(np.float32)
    out = vdb.FloatGrid(background=background)
    out.name = grid.name
    out.gridClass = grid.gridClass
    out.transform = linear_transform(h, w_lo + 0.5 * h)
    out.copyFromArray(values, ijk=(0, 0, 0), tolerance=0.0)
    return out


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


def write_grids_atomic(path: str | os.PathLike[str], grids: list, metadata: dict) -> Path:
    """Write through a temporary file in the target's folder, renamed over it when complete."""
    with atomic_output(path) as tmp:
        vdb.write(str(tmp), grids=grids, metadata=metadata)
    return Path(path)
