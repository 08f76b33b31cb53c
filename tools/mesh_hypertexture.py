"""A closed mesh as the base shape of a hypertexture (``gv.tools.hypertexture``).

The hypertexture wants the signed distance at arbitrary points: node centres (to bound a
node from the distance's Lipschitz constant) and brick voxels. It gets it from one sparse
narrow-band OpenVDB level set at the bake's finest voxel size, interpolated trilinearly.

Why this is safe for the bake's empty/terminal rule: the level set's samples are exact
distances inside the band and ±band beyond it, a clamp of a 1-Lipschitz function, hence
1-Lipschitz; a trilinear interpolant of such samples has each partial derivative within
[−1, 1], so it is √3-Lipschitz (declared to the bake). The clamp only moves values beyond
the band, and the band is wider than the shell plus the largest displacement, so every
voxel the density depends on reads the true distance.

The mesh is centred on the origin (hypertexture shapes are): the baked cube sits around
the mesh's bounding-box centre, recorded in the provenance as ``mesh_offset``.
"""

from __future__ import annotations

import math

import numpy as np

from gv.tools.mesh_sdf import level_set

GROUP = 16  # index cells per dense block fetched from the grid for interpolation
FEW = 16  # groups with at most this many points read voxels one by one instead


class MeshDistance:
    """Callable signed distance (world units, negative inside) of a mesh centred on the origin."""

    lipschitz = math.sqrt(3.0)

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, voxel_size: float, band: float) -> None:
        self.h = float(voxel_size)
        self.radius = float(np.linalg.norm(vertices, axis=1).max())
        # origin −h/2 puts voxel (0, 0, 0)'s centre at the world origin: index = position / h.
        half_width = band / self.h + 2.0
        self.grid = level_set(vertices, faces, np.full(3, -self.h / 2), self.h, half_width=half_width)
        self._acc = self.grid.getConstAccessor()

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        flat = p.reshape(-1, 3) / self.h
        base = np.floor(flat).astype(np.int64)
        frac = (flat - base).astype(np.float32)
        corners = np.zeros((len(flat), 8), dtype=np.float32)
        cell = base // GROUP
        order = np.lexsort(cell.T[::-1])
        cell_sorted = cell[order]
        splits = np.flatnonzero(np.any(np.diff(cell_sorted, axis=0) != 0, axis=1)) + 1
        for idx in np.split(order, splits):
            corners[idx] = self._corners(base[idx])
        out = np.zeros(len(flat), dtype=np.float64)
        for c in range(8):
            dx, dy, dz = c & 1, (c >> 1) & 1, (c >> 2) & 1
            w = (
                (frac[:, 0] if dx else 1 - frac[:, 0])
                * (frac[:, 1] if dy else 1 - frac[:, 1])
                * (frac[:, 2] if dz else 1 - frac[:, 2])
            )
            out += w * corners[:, c]
        return out.reshape(p.shape[:-1])

    def _corners(self, base: np.ndarray) -> np.ndarray:
        """Values at the 8 lattice corners (x fastest) above each base index."""
        offsets = np.array([(c & 1, (c >> 1) & 1, (c >> 2) & 1) for c in range(8)], dtype=np.int64)
        ijk = base[:, None, :] + offsets[None, :, :]
        if len(base) <= FEW:
            get = self._acc.getValue
            vals = [get((int(a), int(b), int(c))) for a, b, c in ijk.reshape(-1, 3)]
            return np.asarray(vals, dtype=np.float32).reshape(-1, 8)
        lo = ijk.reshape(-1, 3).min(axis=0)
        shape = tuple(int(x) for x in ijk.reshape(-1, 3).max(axis=0) - lo + 1)
        block = np.zeros(shape, dtype=np.float32)  # [x, y, z], as pyopenvdb copies it
        self.grid.copyToArray(block, ijk=tuple(int(c) for c in lo))
        rel = ijk - lo
        return block[rel[..., 0], rel[..., 1], rel[..., 2]]


def mesh_shape(vertices: np.ndarray, faces: np.ndarray, params, depth: int | None = None):
    """(hypertexture Shape for the mesh, offset that centred it) for ``params``' bake."""
    from gv.tools.hypertexture import extent
    from gv.tools.shapes import Shape

    centre = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
    centred = vertices - centre
    radius = float(np.linalg.norm(centred, axis=1).max())
    probe = Shape.from_callable(lambda q: np.zeros(q.shape[:-1]), radius=radius)
    half = extent(params, probe)
    d = params.max_depth if depth is None else depth
    h = 2.0 * half / (params.brick << d)
    band = params.shell + params.amplitude * params.noise.max_abs()
    dist = MeshDistance(centred, faces, h, band)
    return Shape.from_callable(dist, radius=radius, lipschitz=MeshDistance.lipschitz), centre
