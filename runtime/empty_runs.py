"""Runs: how far the octree stays empty, or one constant, ahead of each node without a brick.

A ray moving towards octant o (o = [dx < 0] | [dy < 0] << 1 | [dz < 0] << 2) through an empty
node at level l stays in the cube of (k + 1)^3 cells of level l that starts at the node's cell
and extends k cells in the ray's direction along each axis, up to the face of that cube. The
run of the node towards o is the largest such k <= MAX_RUN for which every cell of that cube
is empty: covered by an empty node of level <= l, or outside the volume (rays never march
there: their span is clipped to the occupied box). At every level the ray samples there
(>= l, as the node was found at l) the nodes are empty, so one step across the cube composites
what crossing them one by one would have: nothing. Near a surface that the ray heads for the
run is 0 and nodes are crossed one at a time, as without runs.

A terminal node gets the same runs over the cells covered by terminal nodes of its value
(density and colour, bit for bit): the constant medium of a solid interior, composited across
the cube in one step exactly as node by node (the optical depth of a constant density adds up).

The 8 runs of a node, 4 bits each (run towards o in bits 4o..4o+3), go in the ``child`` field
of its gv_rnode record, which leaves do not use. Levels deeper than MAX_LEVEL keep runs of 0:
their dense grids would take too much memory.
"""

from __future__ import annotations

import numpy as np

from gv.format.layout import BRICK, NONE, TERMINAL

MAX_RUN = 15  # 4 bits; a ray leaving the cube simply takes the next run
MAX_LEVEL = 7  # a level-7 grid has 2^21 cells


def _slices(n: int, axis: int, sign: int) -> tuple[tuple[slice, ...], tuple[slice, ...]]:
    """Index of the cells that have a neighbour towards sign along axis, and of those neighbours."""
    here = [slice(None)] * 3
    ahead = [slice(None)] * 3
    if sign > 0:
        here[axis], ahead[axis] = slice(0, n - 1), slice(1, n)
    else:
        here[axis], ahead[axis] = slice(1, n), slice(0, n - 1)
    return tuple(here), tuple(ahead)


def _shift_and(grid: np.ndarray, axis: int, sign: int, same: np.ndarray | None = None) -> np.ndarray:
    """grid & grid shifted one cell along -sign (each cell and its neighbour towards sign; outside:
    True), and, with ``same``, only where that neighbour is of the cell's class (``same`` indexed as
    the cells that have a neighbour)."""
    out = grid.copy()
    here, ahead = _slices(grid.shape[axis], axis, sign)
    out[here] &= grid[ahead]
    if same is not None:
        out[here] &= same
    return out


def forward_runs(
    uniform: np.ndarray, signs: tuple[int, int, int], cap: int = MAX_RUN, cls: np.ndarray | None = None
) -> np.ndarray:
    """Per cell of a boolean [z, y, x] grid, the largest k <= cap such that the cube of (k + 1)^3
    cells from the cell towards signs (x, y, z each +1 or -1) is all True (and, with ``cls``, all
    of the cell's class); 0 where the cell is not True."""
    steps = ((2, signs[0]), (1, signs[1]), (0, signs[2]))
    same: dict[int, np.ndarray | None] = {axis: None for axis, _ in steps}
    if cls is not None:  # once, not at every step of the cube's growth
        for axis, sign in steps:
            here, ahead = _slices(cls.shape[axis], axis, sign)
            same[axis] = cls[here] == cls[ahead]
    runs = np.zeros(uniform.shape, dtype=np.uint8)
    box = uniform
    for _ in range(cap):
        for axis, sign in steps:
            box = _shift_and(box, axis, sign, same[axis])
        if not box.any():
            break
        runs += box
    return runs


OCTANTS = [(-1 if o & 1 else 1, -1 if o & 2 else 1, -1 if o & 4 else 1) for o in range(8)]


def octant_runs(
    kind: np.ndarray, child: np.ndarray, max_level: int = MAX_LEVEL, value_class: np.ndarray | None = None
) -> np.ndarray:
    """(n, 8) runs of every node of a tree (node 0 the root, children at child + 0..7, x fastest)
    towards each octant: for empty nodes over empty cells; with ``value_class`` (per node, equal
    for terminal nodes of one value) also for terminal nodes over the cells of their class; 0 for
    the other nodes."""
    runs = np.zeros((len(kind), 8), dtype=np.uint8)
    if len(kind) == 0:
        return runs
    kind = np.asarray(kind)
    child = np.asarray(child).astype(np.int64)
    terminal_class = None if value_class is None else np.asarray(value_class).astype(np.int64) + 1
    ids = np.zeros((1, 1, 1), dtype=np.int64)  # [z, y, x] node of each cell of this level, -1 below a leaf
    # class of each cell, from the node of this level or above covering it: 0 empty, -1 a brick
    # (never uniform), 1 + value_class a terminal (-1 when terminals get no runs)
    cls = np.zeros((1, 1, 1), dtype=np.int64)
    for level in range(max_level + 1):
        here = ids >= 0
        if not here.any():
            break
        nodes = ids[here]
        k = kind[nodes]
        terminal = -1 if terminal_class is None else terminal_class[nodes]
        cls[here] = np.where(k == TERMINAL, terminal, np.where(k == BRICK, -1, 0))
        uniform = cls >= 0
        at_level = here & uniform
        if at_level.any():
            # without terminal classes the uniform cells are all empty: no class to compare
            grid_cls = None if terminal_class is None else cls
            for o, signs in enumerate(OCTANTS):
                runs[ids[at_level], o] = forward_runs(uniform, signs, cls=grid_cls)[at_level]
        if level == max_level:
            break
        # the next level: each cell splits in 2 x 2 x 2, brick nodes with children hand them down
        parent = np.repeat(np.repeat(np.repeat(ids, 2, 0), 2, 1), 2, 2)
        cls = np.repeat(np.repeat(np.repeat(cls, 2, 0), 2, 1), 2, 2)
        first = np.where(parent >= 0, child[np.maximum(parent, 0)], NONE)
        odd = np.arange(2 << level) & 1
        offset = odd[None, None, :] | (odd[None, :, None] << 1) | (odd[:, None, None] << 2)
        ids = np.where((parent >= 0) & (first != NONE), first + offset, -1)
    return runs


def pack_runs(runs: np.ndarray) -> np.ndarray:
    """(n, 8) runs as one uint32 per node, the run towards octant o in bits 4o..4o+3."""
    shifts = np.arange(8, dtype=np.uint32) * 4
    return (runs.astype(np.uint32) << shifts).sum(axis=1, dtype=np.uint32)
