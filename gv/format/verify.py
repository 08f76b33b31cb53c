"""Deep check of a ``.gvo`` file: every checksum and every structural invariant.

Opening a file (gv.format.reader) already checks the header, the tables' checksums and
that every index is in range. ``verify`` goes further, like ``nanovdb_validate``:
- the nodes form one tree rooted at node 0: every other node has exactly one parent, each
  child is one level below its parent, children come after their parent (so no cycles);
- every brick belongs to exactly one brick node and records that node and its level;
- brick byte ranges do not overlap;
- terminal nodes are constant (value = min = max), empty nodes are zero;
- every brick's checksum holds, it decodes to finite values, and the node's min/max
  bound its voxels;
- max_depth is the deepest level present.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gv.errors import GvoFormatError
from gv.format.layout import BRICK, EMPTY, NONE, TERMINAL
from gv.format.reader import GvoFile

MAX_PROBLEMS = 20


@dataclass
class VerifyReport:
    path: str
    problems: list[str] = field(default_factory=list)
    bricks_checked: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems

    def add(self, message: str) -> None:
        if len(self.problems) < MAX_PROBLEMS:
            self.problems.append(message)
        elif len(self.problems) == MAX_PROBLEMS:
            self.problems.append("... (further problems not listed)")


def _structure(f: GvoFile, report: VerifyReport) -> None:
    nodes, bricks = f.nodes, f.bricks
    n = len(nodes)
    if nodes["level"][0] != 0:
        report.add("nodes[0] (the root) is not at level 0")
    parents = np.zeros(n, dtype=np.int64)
    parent_level = np.full(n, -1, dtype=np.int64)
    for parent in np.flatnonzero(nodes["child"] != NONE):
        first = int(nodes["child"][parent])
        parents[first : first + 8] += 1
        parent_level[first : first + 8] = nodes["level"][parent]
    if parents[0] != 0:
        report.add("the root (node 0) is listed as somebody's child")
    orphans = np.flatnonzero(parents[1:] != 1) + 1
    for i in orphans[:5]:
        report.add(f"nodes[{int(i)}] has {int(parents[i])} parents (expected exactly 1)")
    has_parent = parents == 1
    wrong_level = np.flatnonzero(has_parent & (nodes["level"].astype(np.int64) != parent_level + 1))
    for i in wrong_level[:5]:
        report.add(f"nodes[{int(i)}] is at level {int(nodes['level'][i])}, its parent at {int(parent_level[i])}")
    if n and int(nodes["level"].max()) != f.max_depth:
        report.add(f"header max_depth {f.max_depth} but the deepest node is at level {int(nodes['level'].max())}")

    owners = np.flatnonzero(nodes["brick"] != NONE)
    refs = np.bincount(nodes["brick"][owners].astype(np.int64), minlength=len(bricks))
    for b in np.flatnonzero(refs != 1)[:5]:
        report.add(f"bricks[{int(b)}] is used by {int(refs[b])} nodes (expected exactly 1)")
    for node in owners:
        b = int(nodes["brick"][node])
        if int(bricks["node"][b]) != node:
            report.add(f"bricks[{b}].node is {int(bricks['node'][b])}, but nodes[{int(node)}] owns it")
        if int(bricks["level"][b]) != int(nodes["level"][node]):
            report.add(
                f"bricks[{b}].level {int(bricks['level'][b])} differs from its node's {int(nodes['level'][node])}"
            )

    order = np.argsort(bricks["offset"], kind="stable")
    starts = bricks["offset"][order].astype(np.int64)
    ends = starts + bricks["stored_size"][order].astype(np.int64)
    for i in np.flatnonzero(starts[1:] < ends[:-1])[:5]:
        report.add(f"bricks[{int(order[i])}] and bricks[{int(order[i + 1])}] overlap in the data section")

    term = np.flatnonzero(nodes["kind"] == TERMINAL)
    bad = term[
        np.any(
            (nodes["min"][term] != nodes["value"][term]) | (nodes["max"][term] != nodes["value"][term]),
            axis=1,
        )
    ]
    for i in bad[:5]:
        report.add(f"nodes[{int(i)}] is terminal but min/value/max differ")
    empty = np.flatnonzero(nodes["kind"] == EMPTY)
    bad = empty[
        np.any(
            (nodes["value"][empty] != 0) | (nodes["min"][empty] != 0) | (nodes["max"][empty] != 0),
            axis=1,
        )
    ]
    for i in bad[:5]:
        report.add(f"nodes[{int(i)}] is empty but holds non-zero values")


def _bricks(f: GvoFile, report: VerifyReport, progress: Callable[[int, int], None] | None) -> None:
    nodes = f.nodes
    slices = f.layout.component_slices()
    total = len(f.bricks)
    for b in range(total):
        try:
            voxels = f.read_brick(b)
        except GvoFormatError as exc:
            report.add(str(exc))
            continue
        report.bricks_checked += 1
        node = int(f.bricks["node"][b])
        for name, v in voxels.items():
            flat = v.reshape(-1, v.shape[-1])
            if not np.all(np.isfinite(flat)):
                report.add(f"bricks[{b}] channel {name} holds non-finite values")
                continue
            sl = slices[name]
            lo, hi = nodes["min"][node][sl], nodes["max"][node][sl]
            if np.any(flat.min(axis=0) < lo) or np.any(flat.max(axis=0) > hi):
                report.add(f"bricks[{b}] channel {name} exceeds nodes[{node}]'s min/max")
        if progress is not None:
            progress(b + 1, total)


def verify(path: str, progress: Callable[[int, int], None] | None = None) -> VerifyReport:
    """Check ``path`` completely. A file that does not even open raises GvoFormatError."""
    with GvoFile(path) as f:
        report = VerifyReport(str(path))
        _structure(f, report)
        if np.count_nonzero(f.nodes["kind"] == BRICK) != len(f.bricks):
            report.add(f"{np.count_nonzero(f.nodes['kind'] == BRICK)} brick nodes but {len(f.bricks)} bricks")
        _bricks(f, report, progress)
        return report
