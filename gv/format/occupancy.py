"""Where a file's non-empty nodes are: the box and the sphere a renderer clips rays to."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from gv.format.layout import EMPTY, NONE


def _leaf_cells(nodes: np.ndarray) -> Iterator[tuple[np.ndarray, int]]:
    """(integer cells, level) of the non-empty leaves, level by level (vectorised walk): a
    node's cube at level l is [c, c + 1] / 2^l in the root's unit cube."""
    ids = np.array([0], dtype=np.int64)
    cells = np.zeros((1, 3), dtype=np.int64)
    level = 0
    offsets = np.array([[k & 1, (k >> 1) & 1, (k >> 2) & 1] for k in range(8)], dtype=np.int64)
    while len(ids):
        kind, child = nodes["kind"][ids], nodes["child"][ids].astype(np.int64)
        keep = kind != EMPTY
        ids, cells, child = ids[keep], cells[keep], child[keep]
        leaf = child == NONE
        if leaf.any():
            yield cells[leaf], level
        inner = ~leaf
        ids = (child[inner, None] + np.arange(8)).reshape(-1)
        cells = (2 * cells[inner, None, :] + offsets).reshape(-1, 3)
        level += 1


def _box(leaves: list[tuple[np.ndarray, int]]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for cells, level in leaves:
        n = float(1 << level)
        lo = np.minimum(lo, cells.min(axis=0) / n)
        hi = np.maximum(hi, (cells.max(axis=0) + 1) / n)
    if not np.all(np.isfinite(lo)):
        return np.zeros(3), np.zeros(3)
    return lo, hi


def _radius(leaves: list[tuple[np.ndarray, int]], centre: np.ndarray) -> float:
    radius = 0.0
    c = np.asarray(centre, dtype=np.float64)
    for cells, level in leaves:
        n = float(1 << level)
        far = np.maximum(np.abs(cells / n - c), np.abs((cells + 1) / n - c))
        radius = max(radius, float(np.sqrt((far * far).sum(axis=1)).max()))
    return radius


def occupied_box(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) in the root's unit cube of the union of the non-empty leaves' cubes.

    Boxes are exact multiples of node sizes, so clipping a ray to them drops only empty
    space. An all-empty file gives lo = hi = 0 (every ray misses).
    """
    return _box(list(_leaf_cells(nodes)))


def occupied_radius(nodes: np.ndarray, centre: np.ndarray) -> float:
    """Radius of the sphere about ``centre`` (unit cube) holding every non-empty leaf's cube:
    its farthest corner. With the box it bounds round objects far tighter than the box
    alone (a ray through a corner of a sphere's box meets only empty nodes). 0 when empty."""
    return _radius(list(_leaf_cells(nodes)), centre)


def occupied_bounds(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(lo, hi, radius): the occupied box and the sphere about its centre, from one walk."""
    leaves = list(_leaf_cells(nodes))
    lo, hi = _box(leaves)
    return lo, hi, _radius(leaves, 0.5 * (lo + hi))
