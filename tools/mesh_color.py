"""Colour of a mesh carried into the octree's voxels, sparse at every level.

The surface is sampled once, at a spacing finer than the finest voxel (deterministic
samples: fixed seed), each sample with the mesh's colour there. For a level of voxel size
h the samples are binned into the voxels that hold them (mean colour per voxel), then the
coloured set is grown ``DILATE`` times by one voxel (6-neighbourhood, mean of the coloured
neighbours), so that every voxel within a few voxels of the surface (the ones a renderer
blends through the anti-aliased surface) has a colour. Other voxels, and terminal core
nodes, take the mean surface colour. Everything is stored per coloured voxel in sorted
arrays: memory follows the surface area, not the bounds.
"""

from __future__ import annotations

import numpy as np

from gv.tools.mesh_io import Mesh

DILATE = 3
PAD = DILATE + 2  # keys are made non-negative for voxels from −PAD (border, growth) on
SEED = 0x6776  # fixed: the same mesh gives the same bytes


class SurfaceSamples:
    def __init__(self, mesh: Mesh, spacing: float) -> None:
        v = mesh.vertices[mesh.faces]
        area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
        # Enough points that each face gets about 4 per spacing² of its area, and at least one.
        per_face = np.maximum(1, np.ceil(4.0 * area / spacing**2)).astype(np.int64)
        face = np.repeat(np.arange(len(mesh.faces)), per_face)
        rng = np.random.default_rng(SEED)
        r = rng.random((len(face), 2))
        flip = r.sum(axis=1) > 1.0
        r[flip] = 1.0 - r[flip]
        bary = np.column_stack([1.0 - r[:, 0] - r[:, 1], r[:, 0], r[:, 1]])
        self.points = np.einsum("kc,kcj->kj", bary, v[face])
        self.rgba = mesh.surface_colour(face, bary).astype(np.float32)
        self.mean = (np.repeat(area / per_face, per_face)[:, None] * self.rgba).sum(axis=0) / area.sum()


class LevelColour:
    """Colour per voxel near the surface for one level (global voxel indices of that level)."""

    def __init__(self, samples: SurfaceSamples, origin: np.ndarray, voxel_size: float, side: int) -> None:
        self.n = side + 2 * PAD
        self.mean = samples.mean.astype(np.float32)
        ijk = np.floor((samples.points - origin) / voxel_size).astype(np.int64)
        keys, rgba = self._bin(self._key(ijk), samples.rgba)
        n = self.n
        steps = np.array([1, -1, n, -n, n * n, -n * n], dtype=np.int64)  # the 6 face neighbours
        for _ in range(DILATE):
            grown = (keys[None, :] + steps[:, None]).ravel()
            grown_rgba = np.tile(rgba, (len(steps), 1))
            new_keys, new_rgba = self._bin(grown, grown_rgba)
            fresh = ~np.isin(new_keys, keys, assume_unique=True)
            keys = np.concatenate([keys, new_keys[fresh]])
            rgba = np.concatenate([rgba, new_rgba[fresh]])
            order = np.argsort(keys, kind="stable")
            keys, rgba = keys[order], rgba[order]
        self.keys, self.rgba = keys, rgba

    def _key(self, ijk: np.ndarray) -> np.ndarray:
        p = ijk + PAD
        return p[:, 0] + self.n * (p[:, 1] + self.n * p[:, 2])

    @staticmethod
    def _bin(keys: np.ndarray, rgba: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        uniq, inverse = np.unique(keys, return_inverse=True)
        count = np.bincount(inverse, minlength=len(uniq)).astype(np.float64)
        out = np.zeros((len(uniq), 4), dtype=np.float64)
        for c in range(4):
            out[:, c] = np.bincount(inverse, weights=rgba[:, c], minlength=len(uniq)) / count
        return uniq, out.astype(np.float32)

    def block(self, ijk0: np.ndarray, side: int) -> np.ndarray:
        """RGBA (side, side, side, 4) [z, y, x] for the voxels from global index ``ijk0``."""
        t = np.arange(side, dtype=np.int64)
        z, y, x = np.meshgrid(t, t, t, indexing="ij")
        ijk = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1) + np.asarray(ijk0, dtype=np.int64)
        keys = self._key(ijk)
        pos = np.searchsorted(self.keys, keys).clip(0, max(len(self.keys) - 1, 0))
        out = np.tile(self.mean, (len(keys), 1))
        if len(self.keys):
            hit = self.keys[pos] == keys
            out[hit] = self.rgba[pos[hit]]
        return out.reshape(side, side, side, 4)
