"""Which brick each pool slot holds, which requests are served first and which slots are given up.

The pool keeps a tree: a brick is uploaded only with (or after) its parent, because a ray that
misses a brick samples the deepest resident ancestor instead (kernels/render.cl) and asks for
every missing brick of its path at once. So that this fallback is always there:

- requests are served coarse to fine: by level, then by how many samples asked for the brick
  (the frontier bricks, whose parent is resident, carry that count), then by node id;
- a slot is given up only if its brick was not sampled in the frame just drawn (a pool smaller
  than a frame's working set then settles instead of thrashing) and no child of it is resident
  or about to be (the coarse bricks finer ones fall back to go last);
- among those, free slots first, then the least recently used, the deepest level first among
  equals, then the lowest slot.
"""

from __future__ import annotations

import numpy as np

from gv.format.layout import BRICK, NONE

REQUEST_CAP = 65535  # kernels/render.cl GV_REQUEST_CAP: counts rank up to this


def parents_of(nodes: np.ndarray) -> np.ndarray:
    """The parent of every node of a file's node table (-1 for the root)."""
    parent = np.full(len(nodes), -1, dtype=np.int64)
    child = nodes["child"].astype(np.int64)
    inner = np.flatnonzero((nodes["kind"] == BRICK) & (child != NONE))
    kids = (child[inner][:, None] + np.arange(8)).reshape(-1)
    ok = kids < len(nodes)
    parent[kids[ok]] = np.repeat(inner, 8)[ok]
    return parent


def coarse_levels(levels: np.ndarray, budget: int) -> np.ndarray:
    """Brick nodes of the coarsest whole levels whose bricks together number at most ``budget``
    (the coarsest level's always), coarse first; ``levels`` holds each brick node's level, -1 for
    nodes without a brick."""
    has = levels >= 0
    if not has.any():
        return np.zeros(0, dtype=np.int64)
    counts = np.bincount(levels[has])
    first = int(np.flatnonzero(counts)[0])
    total = np.cumsum(counts)
    last = max(first, int(np.searchsorted(total, budget, side="right")) - 1)
    nodes = np.flatnonzero(has & (levels <= last))
    return nodes[np.argsort(levels[nodes], kind="stable")]


def smallest_pool(levels: np.ndarray) -> tuple[int, int]:
    """(bricks, level) of the coarsest level that holds bricks: the smallest pool that draws a
    whole image; (0, -1) for a file without bricks."""
    has = levels >= 0
    if not has.any():
        return 0, -1
    counts = np.bincount(levels[has])
    level = int(np.flatnonzero(counts)[0])
    return int(counts[level]), level


class Replacement:
    """Slot ownership and the orders above, on the host; the slot timestamps come from the device."""

    def __init__(self, capacity: int, node_levels: np.ndarray, parent: np.ndarray) -> None:
        self.capacity = capacity
        self.level = node_levels
        self.parent = parent
        self.slot_owner = np.full(capacity, -1, dtype=np.int64)  # node held by each slot
        self.slot_loaded = np.zeros(capacity, dtype=np.int64)  # frame each slot was filled
        self.resident: dict[int, int] = {}  # node -> slot
        self.is_resident = np.zeros(len(parent), dtype=bool)
        self.resident_children = np.zeros(len(parent), dtype=np.int32)

    def serve_order(self, nodes: np.ndarray, counts: np.ndarray) -> np.ndarray:
        """``nodes`` (requested, with their counts) in the order they are served."""
        nodes = np.asarray(nodes, dtype=np.int64)
        counts = np.minimum(np.asarray(counts, dtype=np.int64), REQUEST_CAP)
        return nodes[np.lexsort((nodes, -counts, self.level[nodes]))]

    def victims(self, k: int, frame: int, slot_time: np.ndarray, serving: np.ndarray | None = None) -> np.ndarray:
        """Up to k slots to fill, in order; ``slot_time`` holds the last frame each slot was
        sampled; the parents of the nodes ``serving`` (about to be placed) are kept too."""
        last = np.maximum(slot_time.astype(np.int64), self.slot_loaded)
        free = self.slot_owner < 0
        owner = np.where(free, 0, self.slot_owner)
        leaf = self.resident_children[owner] == 0
        if serving is not None and len(serving):
            parents = self.parent[np.asarray(serving, dtype=np.int64)]
            leaf &= ~np.isin(owner, parents[parents >= 0])
        candidates = np.flatnonzero(free | ((last < frame) & leaf))
        key = np.where(free, -1, last)[candidates]
        depth = np.where(free, 0, self.level[owner])[candidates]
        order = candidates[np.lexsort((candidates, -depth, key))]
        return order[:k]

    def place(self, node: int, slot: int, frame: int) -> int:
        """``node`` into ``slot``; returns the node evicted from it, or -1."""
        owner = int(self.slot_owner[slot])
        if owner >= 0:
            del self.resident[owner]
            self.is_resident[owner] = False
            if self.parent[owner] >= 0:
                self.resident_children[self.parent[owner]] -= 1
        self.slot_owner[slot] = node
        self.slot_loaded[slot] = frame
        self.resident[node] = slot
        self.is_resident[node] = True
        if self.parent[node] >= 0:
            self.resident_children[self.parent[node]] += 1
        return owner

    def per_level(self) -> np.ndarray:
        """Resident bricks per level, levels 0..deepest of the file."""
        held = self.slot_owner[self.slot_owner >= 0]
        return np.bincount(self.level[held], minlength=int(self.level.max(initial=0)) + 1)
