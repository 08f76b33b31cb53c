"""The colour of a VDB bake: a vec3 grid sampled on the blocks of the density's pyramid.

Colour follows the density's tree rather than its own, so that every brick and terminal node
of the bake has one: each finest-level block the density pyramid holds (brick or constant)
gets the colour grid's trilinear samples at the density's voxel centres (on the same lattice,
which is what Houdini writes, these are the colour grid's own voxels; another lattice or a
rotated one is resampled); a coarser block is the 2× box filter of its eight children, as for
density; a block outside the touched region reads one sample at its centre. The channel is
linear RGBA u8 with alpha 1, so colours are clamped to [0, 1].
"""

from __future__ import annotations

import numpy as np

from gv.format.builder import CHILD_OFFSETS
from gv.tools.vdb_bake import Key, SparsePyramid, pad_block
from gv.tools.vdb_io import index_of_world, trilinear


class ColourPyramid:
    """Per level: block → B³×3 [z, y, x, rgb] colour, on the keys of ``pyr``'s blocks."""

    def __init__(self, grid, pyr: SparsePyramid) -> None:
        self.grid, self.pyr, self.b = grid, pyr, pyr.b
        self._to_index = index_of_world(grid.transform)
        self._background = np.asarray(grid.background, dtype=np.float64)
        self.blocks: list[dict[Key, np.ndarray]] = [{} for _ in range(pyr.depth + 1)]
        self._probes: dict[tuple[int, Key], np.ndarray] = {}
        self._shift = self._lattice_shift()
        self._accessor = grid.getConstAccessor()
        d, b = pyr.depth, self.b
        u = np.arange(b)
        z, y, x = np.meshgrid(u, u, u, indexing="ij")
        self._offsets = np.stack([x, y, z], axis=-1).reshape(-1, 3)  # [z, y, x] order, (x, y, z) values
        for key in sorted({*pyr.bricks[d], *pyr.const[d]}):
            ijk = pyr.index0 + b * np.asarray(key) + self._offsets
            self.blocks[d][key] = self._sample(ijk).reshape(b, b, b, 3)
        for level in range(d - 1, -1, -1):
            fine = level + 1
            for key in sorted({(k[0] >> 1, k[1] >> 1, k[2] >> 1) for k in self.blocks[fine]}):
                big = np.zeros((2 * b, 2 * b, 2 * b, 3), dtype=np.float32)
                for off in CHILD_OFFSETS:
                    child = (2 * key[0] + int(off[0]), 2 * key[1] + int(off[1]), 2 * key[2] + int(off[2]))
                    x0, y0, z0 = (int(o) * b for o in off)
                    big[z0 : z0 + b, y0 : y0 + b, x0 : x0 + b] = self.block(fine, child)
                self.blocks[level][key] = big.reshape(b, 2, b, 2, b, 2, 3).mean(axis=(1, 3, 5))

    def _lattice_shift(self) -> np.ndarray | None:
        """The integer offset from density voxels to colour voxels where both grids share a
        lattice (the usual case: then a block is copied, not interpolated), else None."""
        src = self.pyr.src
        corners = np.vstack([np.zeros(3), np.eye(3)])
        idx = self._to_index(src.translation + src.voxel_size * corners)
        shift = np.rint(idx[0])
        if np.allclose(idx[1:] - idx[0], np.eye(3), atol=1e-6) and np.allclose(idx[0], shift, atol=1e-6):
            return shift.astype(np.int64)
        return None

    def _sample(self, ijk: np.ndarray) -> np.ndarray:
        """Colour at density-lattice voxels (N, 3), through a dense copy of the colour grid
        around them (one copyToArray instead of one accessor call per voxel)."""
        src = self.pyr.src
        if self._shift is not None and len(ijk) == self.b**3:  # a whole block on a shared lattice
            block = np.zeros((self.b,) * 3 + (3,), dtype=np.float32)  # [x, y, z, rgb]
            self.grid.copyToArray(block, ijk=tuple(int(c) for c in ijk[0] + self._shift))
            return np.ascontiguousarray(block.transpose(2, 1, 0, 3)).reshape(-1, 3)  # [z, y, x] order
        if self._shift is not None and len(ijk) == 1:  # one probe on a shared lattice: one voxel
            return np.asarray([self._accessor.getValue(tuple(int(c) for c in ijk[0] + self._shift))], np.float32)
        idx = self._to_index(src.translation + src.voxel_size * np.asarray(ijk, dtype=np.float64))
        lo = np.floor(idx.min(axis=0)).astype(np.int64)
        hi = np.floor(idx.max(axis=0)).astype(np.int64) + 1
        dense = np.zeros((*(int(n) for n in hi - lo + 1), 3), dtype=np.float32)
        self.grid.copyToArray(dense, ijk=tuple(int(c) for c in lo))
        return trilinear(dense, idx - lo, self._background).astype(np.float32)

    def block(self, level: int, key: Key):
        """The B³×3 block, or for a block the density pyramid never touched its centre's colour."""
        arr = self.blocks[level].get(key)
        if arr is not None:
            return arr
        cached = self._probes.get((level, key))
        if cached is None:
            span = self.b << (self.pyr.depth - level)
            centre = self.pyr.index0 + span * np.asarray(key) + span // 2
            cached = self._sample(centre[None])[0]
            self._probes[(level, key)] = cached
        return cached

    def _rgba(self, rgb: np.ndarray) -> np.ndarray:
        return np.concatenate([rgb, np.ones((*rgb.shape[:-1], 1), dtype=np.float32)], axis=-1)

    def padded(self, level: int, key: Key) -> np.ndarray:
        """(B+2)³×4 RGBA with the border from the neighbouring blocks."""
        return self._rgba(pad_block(key, self.b, lambda k: self.block(level, k)))

    def mean(self, level: int, key: Key) -> np.ndarray:
        """RGBA of a terminal node: its block's mean colour."""
        arr = np.asarray(self.block(level, key), dtype=np.float32)
        return self._rgba(arr.reshape(-1, 3).mean(axis=0) if arr.ndim == 4 else arr)
