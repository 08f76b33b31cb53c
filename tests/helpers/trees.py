"""Trees built voxel by voxel and the NumPy reference ray march of the render tests.

Every scene lives in the unit cube [0, 1]³ (origin 0, size 1) unless said otherwise, so
model units and the cube's u coordinates coincide. The reference is a brute-force march
of the densest lattice: density sampled at the voxel centres of level ``level`` (border
included), trilinear between them, fine midpoint steps, exact exponential per step.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from gv.format.builder import OctreeBuilder
from gv.format.channels import COLOR, BrickLayout, Channel
from gv.runtime.camera import Camera

DENSITY32 = Channel("density", "f32", 1)


Field = Callable[[np.ndarray], np.ndarray]  # (..., 3) positions -> (...) density


def bricks_above(b: OctreeBuilder, field: Field, levels: int) -> list[int]:
    """Bricks of ``field`` (sampled at voxel centres) at levels 0 .. levels - 1 of builder ``b``;
    returns the nodes of level ``levels``, left for the caller to fill."""
    frontier = [b.root]
    for _ in range(levels):
        nxt = []
        for node in frontier:
            b.set_brick(node, {"density": field(b.voxel_centers(node)).astype(np.float32)})
            nxt.extend(b.subdivide(node))
        frontier = nxt
    return frontier


def build_full_tree(path: Path, field: Field, *, depth: int, res: int = 4, color: bool = False) -> Path:
    """Every node a brick down to ``depth``: each level is the field sampled at its voxel centres."""
    channels = (DENSITY32, COLOR) if color else (DENSITY32,)
    with OctreeBuilder(path, BrickLayout(res, 1, channels), origin=(0.0, 0.0, 0.0), size=1.0, codec="none") as b:
        frontier = [b.root]
        while frontier:
            nxt = []
            for node in frontier:
                pts = b.voxel_centers(node)
                voxels = {"density": field(pts).astype(np.float32)}
                if color:
                    rgba = np.ones(pts.shape[:3] + (4,), dtype=np.float32)
                    rgba[..., 0] = np.clip(pts[..., 0], 0, 1)
                    rgba[..., 1] = np.clip(pts[..., 1], 0, 1)
                    rgba[..., 2] = 0.5
                    voxels["color"] = rgba
                b.set_brick(node, voxels)
                if b.level(node) < depth:
                    nxt.extend(b.subdivide(node))
            frontier = nxt
        return b.finish({"tool": "test"})


def build_level2_blocks(path: Path, density: Callable[[tuple[int, int, int]], float | None], *, res: int = 4) -> Path:
    """A depth-2 tree whose level-2 nodes are terminal (density(ijk) a number) or empty (None).

    Levels 0 and 1 are bricks of that piecewise-constant field sampled at their voxel centres.
    """

    def field(pts: np.ndarray) -> np.ndarray:
        ijk = np.clip(np.floor(pts * 4), 0, 3).astype(int).reshape(-1, 3)
        vals = [density((int(i), int(j), int(k))) for i, j, k in ijk]
        return np.array([0.0 if v is None else v for v in vals], dtype=np.float32).reshape(pts.shape[:-1])

    with OctreeBuilder(path, BrickLayout(res, 1, (DENSITY32,)), origin=(0.0, 0.0, 0.0), size=1.0) as b:
        b.set_brick(b.root, {"density": field(b.voxel_centers(b.root))})
        for child in b.subdivide(b.root):
            b.set_brick(child, {"density": field(b.voxel_centers(child))})
            for leaf in b.subdivide(child):
                value = density(b.coords(leaf))
                if value is None:
                    b.set_empty(leaf)
                else:
                    b.set_terminal(leaf, {"density": value})
        return b.finish({"tool": "test"})


def unit_cube_chords(origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t entry clamped to 0, t exit) of each ray with [0, 1]³; exit <= entry where missed."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        ta, tb = (0.0 - origins) * inv, (1.0 - origins) * inv
    lo = np.nan_to_num(np.minimum(ta, tb), nan=-np.inf)
    hi = np.nan_to_num(np.maximum(ta, tb), nan=np.inf)
    return np.maximum(lo.max(axis=-1), 0.0), hi.min(axis=-1)


def dense_lattice(field: Field, level: int, res: int) -> np.ndarray:
    """The field at the voxel centres of ``level`` over the whole cube, one border voxel each side."""
    n = res << level
    c = (np.arange(-1, n + 1) + 0.5) / n
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    return field(np.stack([x, y, z], axis=-1))


def trilinear(grid: np.ndarray, pts: np.ndarray) -> np.ndarray:
    n = grid.shape[0] - 2
    q = np.clip(pts, 0.0, 1.0) * n + 0.5  # lattice index i (border included) has its centre at q = i
    i0 = np.clip(np.floor(q).astype(np.int64), 0, n)
    f = q - i0
    out = np.zeros(pts.shape[:-1])
    for k in range(8):
        o = np.array([k & 1, (k >> 1) & 1, (k >> 2) & 1])
        w = np.prod(np.where(o, f, 1 - f), axis=-1)
        idx = i0 + o
        out += w * grid[idx[..., 2], idx[..., 1], idx[..., 0]]
    return out


def reference_march(camera: Camera, width: int, height: int, grid: np.ndarray, sigma: float, dt: float) -> np.ndarray:
    """Opacity 1 − T per pixel by fine midpoint steps through the dense lattice."""
    o, d = camera.rays(width, height)
    t0, t1 = unit_cube_chords(o, d)
    T = np.ones(t0.shape)
    t = t0.copy()
    while True:
        live = t < t1
        if not live.any():
            break
        step = np.where(live, np.minimum(dt, t1 - t), 0.0)
        mid = o + d * (t + step / 2)[..., None]
        T *= np.exp(-sigma * np.maximum(trilinear(grid, mid), 0.0) * step)
        t = t + step
    return 1.0 - T
