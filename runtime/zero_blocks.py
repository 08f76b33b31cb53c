"""Zero blocks: which parts of a brick hold no density, so that rays cross them in one step.

A brick of R^3 voxels (plus a one-voxel border) is cut into 4 x 4 x 4 blocks of (R/4)^3
voxels, the cells two levels below the brick's node. Bit (z * 4 + y) * 4 + x of the brick's
64-bit mask is set when every voxel that a trilinear sample inside that block can read is
<= 0: the block's own voxels and one more on each side (border voxels included). Every
sample there, in either filter and at any weights, is then <= 0, its extinction is zero, and
skipping the block leaves the image as the sampling would have made it. NaN counts as
density (never skipped). The kernel reads the mask as two 32-bit words (low: z = 0, 1).
"""

from __future__ import annotations

import numpy as np

BLOCKS = 4  # per brick side: the cells of the node's level + 2


def zero_block_masks(density: np.ndarray, brick_res: int) -> np.ndarray:
    """(n, 2) uint32 masks of n bricks' densities, shape (n, S, S, S) indexed [z, y, x], S = R + 2.

    Bricks whose side is not a multiple of 4 voxels get empty masks (nothing skipped)."""
    n = density.shape[0]
    masks = np.zeros((n, 2), dtype=np.uint32)
    if brick_res % BLOCKS or n == 0:
        return masks
    e = brick_res // BLOCKS
    solid = ~(density <= 0)  # density, or NaN
    # block k along an axis reads stored voxels k*e .. k*e + e + 1 (border at 0 and S - 1)
    for axis in (3, 2, 1):
        parts = [np.take(solid, range(k * e, k * e + e + 2), axis=axis).any(axis=axis, keepdims=True) for k in range(4)]
        solid = np.concatenate(parts, axis=axis)
    bits = (~solid).reshape(n, 64).astype(np.uint64)  # bit index (z * 4 + y) * 4 + x
    words = (bits << np.arange(64, dtype=np.uint64)).sum(axis=1, dtype=np.uint64)
    masks[:, 0] = (words & np.uint64(0xFFFFFFFF)).astype(np.uint32)
    masks[:, 1] = (words >> np.uint64(32)).astype(np.uint32)
    return masks
