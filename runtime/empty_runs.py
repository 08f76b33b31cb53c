"""Empty runs: how far the octree stays empty ahead of each empty node, so rays cross many in one step.

A ray moving towards octant o (o = [dx < 0] | [dy < 0] << 1 | [dz < 0] << 2) through an empty
node at level l stays in the cube of (k + 1)^3 cells of level l that starts at the node's cell
and extends k cells in the ray's direction along each axis, up to the face of that cube. The
run of the node towards o is the largest such k <= MAX_RUN for which every cell of that cube
is empty: covered by an empty node of level <= l, or outside the volume (rays never march
there: their span is clipped to the occupied box). At every level the ray samples there
(>= l, as the node was found at l) the nodes are empty, so one step across the cube composites
what crossing them one by one would have: nothing. Near a surface that the ray heads for the
run is 0 and nodes are crossed one at a time, as without runs.

The 8 runs of a node, 4 bits each (run towards o in bits 4o..4o+3), go in the ``child`` field
of its gv_rnode record, which empty nodes do not use. Levels deeper than MAX_LEVEL keep runs
of 0: their dense grids would take too much memory.
"""

from __future__ import annotations

import numpy as np

from gv.format.layout import BRICK, NONE, TERMINAL

MAX_RUN = 15  # 4 bits; a ray leaving the cube simply takes the next run
MAX_LEVEL = 7  # a level-7 grid has 2^21 cells


def _shift_and(grid: np.ndarray, axis: int, sign: int) -> np.ndarray:
    """grid & grid shifted one cell along -sign (each cell and its neighbour towards sign; outside: True)."""
    out = grid.copy()
    n = grid.shape[axis]
    here = [slice(None)] * 3
    ahead = [slice(None)] * 3
    if sign > 0:
        here[axis], ahead[axis] = slice(0, n - 1), slice(1, n)
    else:
        here[axis], ahead[axis] = slice(1, n), slice(0, n - 1)
    out[tuple(here)] &= grid[tuple(ahead)]
    return out


def forward_runs(empty: np.ndarray, signs: tuple[int, int, int], cap: int = MAX_RUN) -> np.ndarray:
    """Per cell of a boolean [z, y, x] grid, the largest k <= cap such that the cube of (k + 1)^3
    cells from the cell towards signs (x, y, z each +1 or -1) is all True; 0 where the cell is not."""
    runs = np.zeros(empty.shape, dtype=np.uint8)
    box = empty
    for _ in range(cap):
        for axis, sign in ((2, signs[0]), (1, signs[1]), (0, signs[2])):
            box = _shift_and(box, axis, sign)
        if not box.any():
            break
        runs += box
    return runs


OCTANTS = [(-1 if o & 1 else 1, -1 if o & 2 else 1, -1 if o & 4 else 1) for o in range(8)]


def octant_runs(kind: np.ndarray, child: np.ndarray, max_level: int = MAX_LEVEL) -> np.ndarray:
    """(n, 8) runs of every node of a tree (node 0 the root, children at child + 0..7, x fastest)
    towards each octant; 0 for nodes that are not empty."""
    runs = np.zeros((len(kind), 8), dtype=np.uint8)
    if len(kind) == 0:
        return runs
    kind = np.asarray(kind)
    child = np.asarray(child).astype(np.int64)
    ids = np.zeros((1, 1, 1), dtype=np.int64)  # [z, y, x] node of each cell of this level, -1 below a leaf
    empty = np.zeros((1, 1, 1), dtype=bool)  # cells covered by an empty node of this level or above
    for level in range(max_level + 1):
        here = ids >= 0
        if not here.any():
            break
        k = kind[ids[here]]
        empty[here] = (k != BRICK) & (k != TERMINAL)
        at_level = here & empty
        if at_level.any():
            for o, signs in enumerate(OCTANTS):
                runs[ids[at_level], o] = forward_runs(empty, signs)[at_level]
        if level == max_level:
            break
        # the next level: each cell splits in 2 x 2 x 2, brick nodes with children hand them down
        parent = np.repeat(np.repeat(np.repeat(ids, 2, 0), 2, 1), 2, 2)
        empty = np.repeat(np.repeat(np.repeat(empty, 2, 0), 2, 1), 2, 2)
        first = np.where(parent >= 0, child[np.maximum(parent, 0)], NONE)
        odd = np.arange(2 << level) & 1
        offset = odd[None, None, :] | (odd[None, :, None] << 1) | (odd[:, None, None] << 2)
        ids = np.where((parent >= 0) & (first != NONE), first + offset, -1)
    return runs


def pack_runs(runs: np.ndarray) -> np.ndarray:
    """(n, 8) runs as one uint32 per node, the run towards octant o in bits 4o..4o+3."""
    shifts = np.arange(8, dtype=np.uint32) * 4
    return (runs.astype(np.uint32) << shifts).sum(axis=1, dtype=np.uint32)
