"""Merge the parts of a bake split by subtrees into the one file a single bake writes.

A split bake (tools/split_bake.py) bakes a file in parts: every part decides the levels
above ``level`` the same way, then bakes only a contiguous range of ``level``'s nodes (in
the file's breadth-first order) and their subtrees, storing the other nodes of that level
empty. Part i of n owns positions [i·N/n, (i+1)·N/n) of the N nodes of ``level``.

A single bake writes its nodes breadth first and its bricks in node order. Below ``level``
the breadth-first order of the whole tree is, level by level, the parts' own orders one
after the other (each part's nodes descend from a contiguous range), so the merged node
table is: the common levels above, ``level`` taken from each node's owner, then each
deeper level concatenated part by part; child and brick indices are renumbered in that
order. Bricks are streamed from the parts to the writer one chunk at a time (memory:
the node table and a chunk), through the writer's own encoding, so their bytes are those
a single bake writes. Each part is checked first: same geometry, layout, provenance and
upper levels, bricks in node order; a part that breaks these is refused.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gv.errors import GvInputError
from gv.format.layout import NONE
from gv.format.reader import GvoFile
from gv.format.writer import GvoWriter

CHUNK_BRICKS = 256  # bricks handed to the writer at a time


def owned_range(position_count: int, part: int, parts: int) -> tuple[int, int]:
    """The positions [start, stop) of a level's ``position_count`` nodes that part ``part`` of
    ``parts`` bakes."""
    return part * position_count // parts, (part + 1) * position_count // parts


def merge_parts(
    parts: Sequence[str | os.PathLike[str]], level: int, path: str | os.PathLike[str], *, codec: str = "zstd"
) -> Path:
    """Write ``path`` (atomically) from the part files, in part order; returns the path."""
    if not parts:
        raise GvInputError("no parts to merge")
    files = [GvoFile(p) for p in parts]
    try:
        nodes, source = _merged_nodes(files, level)
        first = files[0]
        x, y, z = first.origin
        with GvoWriter(path, first.layout, origin=(x, y, z), size=first.size, codec=codec) as writer:
            _copy_bricks(files, nodes, source, writer)
            return writer.finish(nodes, first.provenance)
    finally:
        for f in files:
            f.close()


def _merged_nodes(files: list[GvoFile], level: int) -> tuple[np.ndarray, np.ndarray]:
    """The merged node table (child and brick renumbered) and, for each node, (part, node
    index in that part)."""
    first = files[0]
    levels = [f.nodes["level"] for f in files]
    above = int(np.searchsorted(levels[0], level))
    for f, lv in zip(files, levels, strict=True):
        _check_part(f, first, lv, above, level)
    count = int(np.searchsorted(levels[0], level, side="right")) - above
    pieces = [(0, np.arange(above))]  # the levels above: the same in every part
    for i, lv in enumerate(levels):
        if int(np.searchsorted(lv, level, side="right")) - above != count:
            raise GvInputError(f"{files[i].path}: level {level} has another node count than the first part's")
        start, stop = owned_range(count, i, len(files))
        pieces.append((i, np.arange(above + start, above + stop)))
    deepest = max(int(lv[-1]) for lv in levels)
    for depth in range(level + 1, deepest + 1):
        for i, lv in enumerate(levels):
            pieces.append((i, np.arange(np.searchsorted(lv, depth), np.searchsorted(lv, depth, side="right"))))
    source = np.concatenate(
        [np.stack([np.full(len(idx), i), idx], axis=1) for i, idx in pieces if len(idx)] or [np.zeros((0, 2))]
    ).astype(np.int64)
    nodes = np.concatenate([files[i].nodes[idx] for i, idx in pieces])
    has_child = nodes["child"] != NONE
    nodes["child"][has_child] = 1 + 8 * np.arange(int(has_child.sum()))  # breadth first: blocks of 8 in order
    has_brick = nodes["brick"] != NONE
    nodes["brick"][has_brick] = np.arange(int(has_brick.sum()))  # bricks in node order
    return nodes, source


def _check_part(f: GvoFile, first: GvoFile, levels: np.ndarray, above: int, level: int) -> None:
    """Refuse a part that is not a part of the same bake, or not laid out as a bake lays it."""

    def fail(message: str) -> None:
        raise GvInputError(f"{f.path}: not a part of {first.path}'s bake: {message}")

    if (f.origin, f.size, f.layout.raw_size, f.layout.channels) != (
        first.origin,
        first.size,
        first.layout.raw_size,
        first.layout.channels,
    ):
        fail("another geometry or brick layout")
    if f.provenance != first.provenance:
        fail("another provenance")
    if np.any(np.diff(levels.astype(np.int64)) < 0):
        fail("nodes are not breadth first")
    if int(np.searchsorted(levels, level)) != above or f.nodes[:above].tobytes() != first.nodes[:above].tobytes():
        fail(f"the levels above {level} differ")
    has_child = f.nodes["child"] != NONE
    if not np.array_equal(f.nodes["child"][has_child], 1 + 8 * np.arange(int(has_child.sum()))):
        fail("children are not in breadth-first blocks")
    bricks = f.nodes["brick"][f.nodes["brick"] != NONE]
    if not np.array_equal(bricks, np.arange(len(bricks))):
        fail("bricks are not in node order")


def _copy_bricks(files: list[GvoFile], nodes: np.ndarray, source: np.ndarray, writer: GvoWriter) -> None:
    """Stream the bricks, in the merged order, from the parts to the writer."""
    owners = source[nodes["brick"] != NONE]
    raw_size = writer.layout.raw_size
    for start in range(0, len(owners), CHUNK_BRICKS):
        chunk = owners[start : start + CHUNK_BRICKS]
        raws = np.zeros((len(chunk), raw_size), dtype=np.uint8)
        for row, (part, node) in enumerate(chunk):
            f = files[int(part)]
            raws[row] = np.frombuffer(f.raw_brick(int(f.nodes["brick"][node])), dtype=np.uint8)
        writer.add_raw_bricks(raws)
