"""The box holding every non-empty node of a file: what a renderer clips rays to."""

from __future__ import annotations

import numpy as np

from gv.format.layout import EMPTY, NONE


def occupied_box(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) in the root's unit cube of the union of the non-empty leaves' cubes.

    Walks the tree level by level (vectorised): a node's cube at level l is its integer
    cell c / 2^l. Boxes are exact multiples of node sizes, so clipping a ray to them drops
    only empty space. An all-empty file gives lo = hi = 0 (every ray misses).
    """
    ids = np.array([0], dtype=np.int64)
    cells = np.zeros((1, 3), dtype=np.int64)
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    level = 0
    offsets = np.array([[k & 1, (k >> 1) & 1, (k >> 2) & 1] for k in range(8)], dtype=np.int64)
    while len(ids):
        kind, child = nodes["kind"][ids], nodes["child"][ids].astype(np.int64)
        keep = kind != EMPTY
        ids, cells, child = ids[keep], cells[keep], child[keep]
        leaf = child == NONE
        if leaf.any():
            n = float(1 << level)
            lo = np.minimum(lo, cells[leaf].min(axis=0) / n)
            hi = np.maximum(hi, (cells[leaf].max(axis=0) + 1) / n)
        inner = ~leaf
        ids = (child[inner, None] + np.arange(8)).reshape(-1)
        cells = (2 * cells[inner, None, :] + offsets).reshape(-1, 3)
        level += 1
    if not np.all(np.isfinite(lo)):
        return np.zeros(3), np.zeros(3)
    return lo, hi
