"""Signed distance of a closed mesh, one sparse OpenVDB level set per octree level.

Transfer from distance to density (used for meshes and for OpenVDB level sets alike):

    density(φ) = clamp(½ − φ/h, 0, 1)

with h the voxel size of the level: a linear ramp one voxel wide centred on the surface,
so each level sees an anti-aliased surface as sharp as its voxels allow, and the volume
integral of the density equals the enclosed volume up to O(h²) curvature terms.

Level d of a cube of edge ``size`` with ``brick_res`` B has voxel size h = size/(B·2^d);
its level set uses that voxel size and is aligned so that VDB voxel (i, j, k) is the
octree's global voxel (i, j, k) of that level (centre origin + h·(i + ½)). The narrow band
is ``HALF_WIDTH`` voxels each side: wider than the ½h ramp plus the √3/2·h by which a point
of a node can be away from its nearest brick voxel, so a brick whose voxels all read
beyond ``CLASSIFY_MARGIN`` voxels can be classified empty or core exactly (the distance is
1-Lipschitz). Only the band is stored: memory follows the surface area, not the bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pyopenvdb as vdb

from gv.errors import GvInputError
from gv.tools.vdb_io import linear_transform

HALF_WIDTH = 3.0
CLASSIFY_MARGIN = 0.5 + math.sqrt(3.0) / 2.0  # voxels; must stay below HALF_WIDTH


def density_from_distance(phi: np.ndarray, voxel_size: float) -> np.ndarray:
    return np.clip(0.5 - np.asarray(phi, dtype=np.float32) / np.float32(voxel_size), 0.0, 1.0).astype(np.float32)


def level_voxel_size(size: float, brick_res: int, level: int) -> float:
    return size / (brick_res * (1 << level))


def level_set(
    vertices: np.ndarray,
    faces: np.ndarray,
    origin: np.ndarray,
    voxel_size: float,
    half_width: float = HALF_WIDTH,
) -> vdb.FloatGrid:
    """Narrow-band signed distance (world units, negative inside) on the level's lattice;
    ``half_width`` voxels each side of the surface, ±half_width·h beyond."""
    h = float(voxel_size)
    transform = linear_transform(h, np.asarray(origin, dtype=np.float64) + h / 2)
    grid = vdb.FloatGrid.createLevelSetFromPolygons(
        np.ascontiguousarray(vertices, dtype=np.float32),
        triangles=np.ascontiguousarray(faces, dtype=np.int32),
        transform=transform,
        halfWidth=float(half_width),
    )
    if grid.activeVoxelCount() == 0:
        raise GvInputError("the mesh gives an empty level set (no faces, or smaller than a voxel)")
    return grid


def read_block(grid: vdb.FloatGrid, ijk0: tuple[int, int, int], side: int) -> np.ndarray:
    """The grid's values on the cube of ``side`` voxels from index ``ijk0``, as [z, y, x]."""
    arr = np.zeros((side, side, side), dtype=np.float32)
    grid.copyToArray(arr, ijk=tuple(int(c) for c in ijk0))
    return np.ascontiguousarray(arr.transpose(2, 1, 0))  # pyopenvdb arrays are [x, y, z]
