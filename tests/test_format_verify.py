"""`gv-bake verify` finds each structural damage that the checksums and the reader let through.

Each test damages one invariant of a real baked file, recomputes every checksum (so the file
still opens and only ``verify`` can tell), and expects exactly the problems that damage
makes, from the API and, one line each with exit code 2, from the command line.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from helpers.damage import fix_header_crc, fix_table_crc, sections

from gv.errors import EXIT_BAD_INPUT, EXIT_OK
from gv.format.layout import BRICK_RECORD_DTYPE, EMPTY, HEADER_DTYPE, HEADER_SIZE, NONE, TERMINAL
from gv.format.reader import GvoFile
from gv.format.verify import verify
from gv.tools.sample import bake_sphere


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    # depth 3 at 4³ bricks: empty, terminal and brick nodes on three levels below the root
    path = tmp_path_factory.mktemp("verify") / "good.gvo"
    bake_sphere(path, depth=3, brick_res=4)
    with GvoFile(path) as f:
        assert {EMPTY, TERMINAL} <= set(np.unique(f.nodes["kind"]).tolist())
    return path


def gv_bake_verify(path: Path, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gv.pipelines.cli_bake", "verify", *options, str(path)], capture_output=True, text=True
    )


# damage(the undamaged file, nodes, bricks, header) edits the writable copies of the tables
# and the header in place and returns the problems verify must list, in its order
Damage = Callable[[GvoFile, np.ndarray, np.ndarray, np.ndarray], list[str]]


def damaged(good: Path, tmp_path: Path, damage: Damage) -> tuple[Path, list[str]]:
    """``good`` with ``damage`` applied and every checksum recomputed; (path, expected problems)."""
    data = bytearray(good.read_bytes())
    spans = sections(good)
    (n_off, n_size), (b_off, b_size) = spans["node_table"], spans["brick_table"]
    header = np.frombuffer(bytes(data[:HEADER_SIZE]), dtype=HEADER_DTYPE, count=1).copy().reshape(())
    with GvoFile(good) as f:
        nodes = np.frombuffer(bytes(data[n_off : n_off + n_size]), dtype=f.node_dtype).copy()
        bricks = np.frombuffer(bytes(data[b_off : b_off + b_size]), dtype=BRICK_RECORD_DTYPE).copy()
        expected = damage(f, nodes, bricks, header)
    data[:HEADER_SIZE] = header.tobytes()
    data[n_off : n_off + n_size] = nodes.tobytes()
    data[b_off : b_off + b_size] = bricks.tobytes()
    fix_table_crc(data, "node_table")
    fix_table_crc(data, "brick_table")
    fix_header_crc(data)
    path = tmp_path / "damaged.gvo"
    path.write_bytes(bytes(data))
    return path, expected


def first(mask: np.ndarray) -> int:
    hits = np.flatnonzero(mask)
    assert len(hits), "the sample lacks the node this damage needs"
    return int(hits[0])


def wrong_level(f, nodes, bricks, header) -> list[str]:
    deepest = int(nodes["level"].max())
    i = first((nodes["kind"] == EMPTY) & (nodes["level"] == deepest))  # a leaf without a brick
    nodes["level"][i] = deepest - 1
    return [f"nodes[{i}] is at level {deepest - 1}, its parent at {deepest - 1}"]


def orphans(f, nodes, bricks, header) -> list[str]:
    # a brick node at the next-to-last level drops its children: they keep their bricks
    deepest = int(nodes["level"].max())
    parent = first((nodes["child"] != NONE) & (nodes["level"] == deepest - 1))
    child = int(nodes["child"][parent])
    nodes["child"][parent] = NONE
    return [f"nodes[{child + k}] has 0 parents (expected exactly 1)" for k in range(8)]


def shifted_tile(f, nodes, bricks, header) -> list[str]:
    # the first parent's tile starts one node late: its first child loses its parent, and
    # the first node of the tile that follows it gets a second one
    parent = first(nodes["child"] != NONE)
    child = int(nodes["child"][parent])
    assert child + 8 in nodes["child"]  # another tile starts right after this one
    nodes["child"][parent] = child + 1
    return [
        f"nodes[{child}] has 0 parents (expected exactly 1)",
        f"nodes[{child + 8}] has 2 parents (expected exactly 1)",
    ]


def within(f: GvoFile, b: int, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether every voxel of brick ``b`` lies within the node bounds ``lo``..``hi``."""
    slices = f.layout.component_slices()
    for name, v in f.read_brick(b).items():
        flat = v.reshape(-1, v.shape[-1])
        if np.any(flat.min(axis=0) < lo[slices[name]]) or np.any(flat.max(axis=0) > hi[slices[name]]):
            return False
    return True


def overlapping_bricks(f, nodes, bricks, header) -> list[str]:
    # the last brick is pointed at the bytes of an earlier one whose voxels lie within the
    # last brick's node bounds: it still decodes, within bounds, and only the ranges overlap
    j = len(bricks) - 1
    node = int(bricks["node"][j])
    fits = [i for i in range(j) if within(f, i, nodes["min"][node], nodes["max"][node])]
    assert fits, "no brick fits within the last brick's node bounds"
    i = fits[0]
    freed = int(bricks["offset"][j]) + int(np.flatnonzero(np.frombuffer(f.stored_brick(j), np.uint8))[0])
    for name in ("offset", "stored_size", "crc", "codec"):
        bricks[name][j] = bricks[name][i]
    return [
        f"bricks[{i}] and bricks[{j}] overlap in the data section",
        f"byte {freed} in the data section, outside every brick is not zero",  # the bytes it left
    ]


def max_depth_too_deep(f, nodes, bricks, header) -> list[str]:
    depth = int(header["max_depth"])
    header["max_depth"] = depth + 1  # still passes the reader: every level is <= max_depth
    return [f"header max_depth {depth + 1} but the deepest node is at level {depth}"]


def terminal_not_constant(f, nodes, bricks, header) -> list[str]:
    i = first(nodes["kind"] == TERMINAL)
    nodes["min"][i, 0] = nodes["value"][i, 0] - 0.5
    return [f"nodes[{i}] is terminal but min/value/max differ"]


def empty_not_zero(f, nodes, bricks, header) -> list[str]:
    i = first(nodes["kind"] == EMPTY)
    nodes["value"][i, 0] = 0.5
    return [f"nodes[{i}] is empty but holds non-zero values"]


@pytest.mark.parametrize(
    "damage",
    [
        wrong_level,
        orphans,
        shifted_tile,
        overlapping_bricks,
        max_depth_too_deep,
        terminal_not_constant,
        empty_not_zero,
    ],
)
def test_verify_names_the_damage(good: Path, tmp_path: Path, damage) -> None:
    path, expected = damaged(good, tmp_path, damage)
    GvoFile(path).close()  # the reader accepts it: every field is in range, every checksum holds
    report = verify(str(path))
    assert report.problems == expected
    with GvoFile(path) as f:
        # every brick still reads; one whose bytes another brick has is not decoded twice
        assert report.bricks_checked == len(f.bricks) - (damage is overlapping_bricks)
    out = gv_bake_verify(path)
    assert out.returncode == EXIT_BAD_INPUT
    assert out.stdout == ""
    more = f" (and {len(expected) - 1} more problem{'s' if len(expected) > 2 else ''}); -v lists them all"
    assert out.stderr.splitlines() == [f"{path}: {expected[0]}" + (more if len(expected) > 1 else "")]
    listed = gv_bake_verify(path, "-v")
    assert listed.returncode == EXIT_BAD_INPUT
    assert listed.stderr.splitlines() == [f"{path}: {problem}" for problem in expected]


def test_undamaged_file_verifies_clean(good: Path, tmp_path: Path) -> None:
    path, expected = damaged(good, tmp_path, lambda f, nodes, bricks, header: [])
    assert path.read_bytes() == good.read_bytes()  # rewriting alone changes nothing
    report = verify(str(path))
    assert report.ok and report.problems == expected
    with GvoFile(path) as f:
        assert report.bricks_checked == len(f.bricks) > 0
    out = gv_bake_verify(path)
    assert out.returncode == EXIT_OK
    assert out.stderr == ""
    assert out.stdout == f"{path}: ok ({report.bricks_checked} bricks checked)\n"
