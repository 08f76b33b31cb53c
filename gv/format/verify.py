"""Deep check of a ``.gvo`` file: every checksum and every structural invariant.

Opening a file (gv.format.reader) already checks the header, the tables' checksums and
that every index is in range. ``verify`` goes further, like ``nanovdb_validate``:
- the nodes form one tree rooted at node 0: every other node has exactly one parent, each
  child is one level below its parent, children come after their parent (so no cycles);
- every brick belongs to exactly one brick node and records that node and its level;
- brick byte ranges and sections do not overlap;
- terminal nodes are constant (value = min = max), empty nodes are zero;
- reserved fields of this version's records are zero, and so is every byte no section or
  brick covers (the header's padding, alignment padding, gaps between sections);
- every brick's checksum holds, it decodes to finite values, and the node's min/max
  bound its voxels;
- max_depth is the deepest level present.

The checks over the node and brick tables alone are vectorised and cheap: ``open_checked``
runs them whenever a file is opened to be drawn, so no command uses a file whose tree is
not one.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gv.errors import GvoFormatError
from gv.format.layout import BRICK, EMPTY, HEADER_DTYPE, HEADER_SIZE, NONE, TERMINAL, VERSION, field_offset
from gv.format.reader import GvoFile

# The renderer's float32 ray arithmetic: a sphere baked 1e21 across is drawn right, 1e22
# across only in part and 1e23 not at all (PoCL), so files beyond this are refused for drawing.
MAX_DRAWN_EXTENT = 1e20
MAX_LISTED = 1000  # problems kept word for word; the rest are only counted
ZERO_CHECK_CHUNK = 1 << 20  # bytes looked at per step when checking that padding is zero


@dataclass
class VerifyReport:
    path: str
    problems: list[str] = field(default_factory=list)  # the first MAX_LISTED, without the path
    count: int = 0  # every problem found, listed or not
    bricks_checked: int = 0

    @property
    def ok(self) -> bool:
        return self.count == 0

    def add(self, message: str) -> None:
        self.count += 1
        if len(self.problems) < MAX_LISTED:
            self.problems.append(message)

    def add_each(self, indices: np.ndarray, message: Callable[[int], str]) -> None:
        """One problem per index; messages are only formatted for those that will be listed."""
        hits = np.asarray(indices, dtype=np.int64).reshape(-1)
        room = max(0, MAX_LISTED - len(self.problems))
        self.problems.extend(message(int(i)) for i in hits[:room])
        self.count += len(hits)

    def summary(self) -> str:
        """The first problem, and how many more there are: one line."""
        if self.ok:
            return "ok"
        more = self.count - 1
        return self.problems[0] + (f" (and {more} more problem{'s' if more > 1 else ''})" if more else "")


def check_tables(f: GvoFile, report: VerifyReport) -> None:
    """Every invariant of the node and brick tables (no brick is read)."""
    nodes, bricks = f.nodes, f.bricks
    n = len(nodes)
    tile = int(f.header["tile_res"]) ** 3
    if nodes["level"][0] != 0:
        report.add("nodes[0] (the root) is not at level 0")
    level = nodes["level"].astype(np.int64)
    with_children = np.flatnonzero(nodes["child"] != NONE)
    # the reader checked child + tile <= n for every node that has children
    children = (nodes["child"][with_children].astype(np.int64)[:, None] + np.arange(tile)).ravel()
    parents = np.bincount(children, minlength=n)
    parent_level = np.full(n, -1, dtype=np.int64)
    parent_level[children] = np.repeat(level[with_children], tile)
    if parents[0] != 0:
        report.add("the root (node 0) is listed as somebody's child")
    report.add_each(
        np.flatnonzero(parents[1:] != 1) + 1, lambda i: f"nodes[{i}] has {int(parents[i])} parents (expected exactly 1)"
    )
    wrong_level = np.flatnonzero((parents == 1) & (level != parent_level + 1))
    report.add_each(wrong_level, lambda i: f"nodes[{i}] is at level {int(level[i])}, its parent at {parent_level[i]}")
    if n and int(level.max()) != f.max_depth:
        report.add(f"header max_depth {f.max_depth} but the deepest node is at level {int(level.max())}")

    owners = np.flatnonzero(nodes["brick"] != NONE)
    owned = nodes["brick"][owners].astype(np.int64)
    refs = np.bincount(owned, minlength=len(bricks))
    report.add_each(
        np.flatnonzero(refs != 1), lambda b: f"bricks[{b}] is used by {int(refs[b])} nodes (expected exactly 1)"
    )
    brick_node = bricks["node"].astype(np.int64)
    wrong_owner = np.flatnonzero(brick_node[owned] != owners)
    report.add_each(
        wrong_owner,
        lambda k: f"bricks[{owned[k]}].node is {brick_node[owned[k]]}, but nodes[{owners[k]}] owns it",
    )
    brick_level = bricks["level"].astype(np.int64)
    wrong_brick_level = np.flatnonzero(brick_level[owned] != level[owners])
    report.add_each(
        wrong_brick_level,
        lambda k: f"bricks[{owned[k]}].level {brick_level[owned[k]]} differs from its node's {level[owners[k]]}",
    )
    if np.count_nonzero(nodes["kind"] == BRICK) != len(bricks):
        report.add(f"{np.count_nonzero(nodes['kind'] == BRICK)} brick nodes but {len(bricks)} bricks")

    order = np.argsort(bricks["offset"], kind="stable")
    starts = bricks["offset"][order].astype(np.int64)
    ends = starts + bricks["stored_size"][order].astype(np.int64)
    report.add_each(
        np.flatnonzero(starts[1:] < ends[:-1]),
        lambda i: f"bricks[{int(order[i])}] and bricks[{int(order[i + 1])}] overlap in the data section",
    )

    term = np.flatnonzero(nodes["kind"] == TERMINAL)
    t_value = nodes["value"][term]
    report.add_each(
        term[np.any((nodes["min"][term] != t_value) | (nodes["max"][term] != t_value), axis=1)],
        lambda i: f"nodes[{i}] is terminal but min/value/max differ",
    )
    empty = np.flatnonzero(nodes["kind"] == EMPTY)
    report.add_each(
        empty[np.any((nodes["value"][empty] != 0) | (nodes["min"][empty] != 0) | (nodes["max"][empty] != 0), axis=1)],
        lambda i: f"nodes[{i}] is empty but holds non-zero values",
    )
    if f.version[1] <= VERSION[1]:  # a newer minor version may use reserved fields
        report.add_each(np.flatnonzero(nodes["reserved"] != 0), lambda i: f"nodes[{i}].reserved is not zero")
        report.add_each(
            np.flatnonzero(np.any(bricks["reserved"] != 0, axis=1)), lambda b: f"bricks[{b}].reserved is not zero"
        )


def _sections(f: GvoFile, report: VerifyReport) -> list[tuple[int, int, str]]:
    """The sections as sorted (start, end, name); overlaps are problems."""
    spans = sorted(
        (int(f.header[f"{name}_offset"]), int(f.header[f"{name}_offset"]) + int(f.header[f"{name}_size"]), name)
        for name in ("data", "node_table", "brick_table", "provenance")
    )
    for (_, end, name), (start, _, after) in zip(spans, spans[1:], strict=False):
        if start < end:
            report.add(f"the {name} and the {after} overlap ([{start}, {end}))")
    return spans


def _nonzero_at(f: GvoFile, start: int, end: int) -> int | None:
    """The offset of the first non-zero byte in [start, end), or None."""
    data = f.file_bytes()
    for lo in range(start, end, ZERO_CHECK_CHUNK):
        chunk = data[lo : min(end, lo + ZERO_CHECK_CHUNK)]
        hits = np.flatnonzero(chunk)
        if len(hits):
            return lo + int(hits[0])
    return None


def check_padding(f: GvoFile, report: VerifyReport) -> None:
    """Bytes that no section and no brick covers are zero (FILESPEC: gaps are zero)."""
    gaps: list[tuple[int, int, str]] = []
    position, before = HEADER_SIZE, "the header"
    for start, end, name in _sections(f, report):
        if start > position:
            gaps.append((position, start, f"between {before} and the {name}"))
        position, before = max(position, end), f"the {name}"
    data_start, data_end = int(f.header["data_offset"]), int(f.header["data_offset"]) + int(f.header["data_size"])
    order = np.argsort(f.bricks["offset"], kind="stable")
    starts = f.bricks["offset"][order].astype(np.int64)
    ends = starts + f.bricks["stored_size"][order].astype(np.int64)
    bounds = np.concatenate([[data_start], ends]), np.concatenate([starts, [data_end]])
    starts, ends = (b[bounds[1] > bounds[0]] for b in bounds)
    for lo, hi in zip(starts, ends, strict=True):
        gaps.append((int(lo), int(hi), "in the data section, outside every brick"))
    for lo, hi, where in gaps:
        if (at := _nonzero_at(f, lo, hi)) is not None:
            report.add(f"byte {at} {where} is not zero")


def _sharing_bytes(f: GvoFile) -> np.ndarray:
    """For each brick, whether its stored bytes overlap those of a brick stored before it."""
    order = np.argsort(f.bricks["offset"], kind="stable")
    starts = f.bricks["offset"][order].astype(np.int64)
    ends = starts + f.bricks["stored_size"][order].astype(np.int64)
    reach = np.maximum.accumulate(ends)  # how far the bricks so far extend
    shared = np.zeros(len(order), dtype=bool)
    shared[order[1:]] = starts[1:] < reach[:-1]
    return shared


def _bricks(f: GvoFile, report: VerifyReport, progress: Callable[[int, int], None] | None) -> None:
    nodes = f.nodes
    slices = f.layout.component_slices()
    total = len(f.bricks)
    shared = _sharing_bytes(f)
    for b in range(total):
        if shared[b]:
            continue  # reported as overlapping; decoding shared bytes again and again is a bomb of its own
        try:
            voxels = f.read_brick(b)
        except GvoFormatError as exc:
            report.add(f"{exc.field} at offset {exc.offset}: {exc.detail}")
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


def verify(path: str | os.PathLike[str], progress: Callable[[int, int], None] | None = None) -> VerifyReport:
    """Check ``path`` completely. A file that does not even open raises GvoFormatError."""
    with GvoFile(path) as f:
        report = VerifyReport(str(path))
        check_tables(f, report)
        check_padding(f, report)
        _bricks(f, report, progress)
        return report


def open_checked(path: str | os.PathLike[str]) -> GvoFile:
    """Open ``path`` for use and run the cheap checks over its node and brick tables, so that a
    tree that is not one is refused (GvoFormatError, exit code 2) rather than drawn."""
    f = GvoFile(path)
    try:
        reach = max(abs(c) for c in f.origin) + f.size
        if reach > MAX_DRAWN_EXTENT:
            message = f"the cube reaches {reach:.3g} from 0, beyond {MAX_DRAWN_EXTENT:g}: too far to draw"
            raise GvoFormatError(str(path), "size", field_offset(HEADER_DTYPE, "size"), message)
        report = VerifyReport(str(path))
        check_tables(f, report)
        if not report.ok:
            raise GvoFormatError(
                str(path), "node_table", int(f.header["node_table_offset"]), report.summary() + " (see gv-bake verify)"
            )
    except BaseException:
        f.close()
        raise
    return f
