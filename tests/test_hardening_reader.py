"""Hostile ``.gvo`` files with every checksum valid: each is refused with exit code 2 and one
line naming what is wrong, in bounded memory, by the reader, ``verify`` and the renderer.

The files are real bakes rebuilt around one damage (``rebuild``), so only the damaged part
differs from what gv writes. The helpers here also make the fuzz target's seed corpus.
"""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.hostile import RLE_BLOCK_MAX, declared_bomb, rebuild, steal_brick_owner, zstd_rle_frame

from gv.errors import EXIT_BAD_INPUT, GvoFormatError
from gv.format.layout import HEADER_DTYPE, HEADER_SIZE, SECTION_ALIGN
from gv.format.reader import MAX_PROVENANCE_DEPTH, GvoFile
from gv.format.verify import open_checked, verify
from gv.tools.sample import bake_sphere


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("hostile") / "good.gvo"
    bake_sphere(path, depth=2, brick_res=4)
    return path


def gv_bake(*args: str, limit_bytes: int | None = None) -> subprocess.CompletedProcess:
    """``gv-bake ARGS`` in a fresh interpreter, its address space capped at ``limit_bytes``."""
    pre = None
    if limit_bytes is not None:

        def pre() -> None:
            import resource

            resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    return subprocess.run(
        [sys.executable, "-m", "gv.pipelines.cli_bake", *args],
        capture_output=True,
        text=True,
        preexec_fn=pre,
        timeout=120,
    )


def assert_one_line_refusal(out: subprocess.CompletedProcess, *words: str) -> None:
    assert out.returncode == EXIT_BAD_INPUT, out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1, lines
    assert "internal error" not in lines[0] and "Traceback" not in out.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_rebuild_alone_changes_nothing(good: Path, tmp_path: Path) -> None:
    copy = rebuild(good, tmp_path / "copy.gvo")
    assert copy.read_bytes() == good.read_bytes()


@pytest.mark.parametrize(
    "frame, words",
    [
        (declared_bomb(1 << 62), ("bricks[1].raw_size", "declares 4611686018427387904 bytes")),
        (zstd_rle_frame(4, declared=None), ("bricks[1].raw_size", "decodes to more than")),
        (zstd_rle_frame(4, declared=4 * RLE_BLOCK_MAX), ("bricks[1].raw_size", "declares 524288 bytes")),
        (b"\x00" * 16, ("bricks[1].codec", "not a zstd frame")),
    ],
    ids=["claims-2^62", "undeclared-512KiB", "declares-512KiB", "not-zstd"],
)
def test_bomb_brick_is_refused_naming_it(good: Path, tmp_path: Path, frame: bytes, words) -> None:
    path = rebuild(good, tmp_path / "bomb.gvo", stored={1: frame})
    with GvoFile(path) as f:
        with pytest.raises(GvoFormatError) as caught:
            f.raw_brick(1)
        assert all(w in str(caught.value) for w in words), caught.value
    assert_one_line_refusal(gv_bake("verify", str(path)), str(path), *words)


def test_bombs_are_decoded_in_bounded_memory(good: Path, tmp_path: Path) -> None:
    """Bricks that decode to 4 GiB each (128 KiB stored), one claiming its size and one not:
    verify refuses them inside a 1 GiB address space, so it never allocates their size."""
    blocks = 4 << 20 >> 7  # 4 GiB / 128 KiB
    path = rebuild(
        good,
        tmp_path / "bombs.gvo",
        stored={0: zstd_rle_frame(blocks, declared=None), 1: zstd_rle_frame(blocks, declared=blocks * RLE_BLOCK_MAX)},
    )
    assert path.stat().st_size < 1 << 20
    out = gv_bake("verify", "-v", str(path), limit_bytes=1 << 30)
    assert out.returncode == EXIT_BAD_INPUT, out.stderr
    assert "bricks[0].raw_size" in out.stderr and "bricks[1].raw_size" in out.stderr
    assert "MemoryError" not in out.stderr


@pytest.mark.parametrize(
    "provenance, words",
    [
        (b"[" * 1500 + b"]" * 1500, ("provenance", "nested more than")),
        (b'{"a":' * (MAX_PROVENANCE_DEPTH + 1) + b"1" + b"}" * (MAX_PROVENANCE_DEPTH + 1), ("nested 65 deep",)),
        (b"[1, 2]", ("a JSON list, not an object",)),
        (b'{"a": "\xff"}', ("not valid JSON",)),
    ],
    ids=["1500-brackets", "65-objects", "list", "latin-1"],
)
def test_hostile_provenance_is_refused(good: Path, tmp_path: Path, provenance: bytes, words) -> None:
    path = rebuild(good, tmp_path / "provenance.gvo", provenance=provenance)
    with pytest.raises(GvoFormatError, match="provenance"):
        GvoFile(path)
    for command in ("info", "verify"):
        assert_one_line_refusal(gv_bake(command, str(path)), str(path), *words)


def test_provenance_at_the_depth_limit_opens(good: Path, tmp_path: Path) -> None:
    inner = MAX_PROVENANCE_DEPTH - 1
    path = rebuild(good, tmp_path / "deep.gvo", provenance=b'{"a":' + b"[" * inner + b"]" * inner + b"}")
    with GvoFile(path) as f:
        assert f.provenance["a"] == [] or isinstance(f.provenance["a"], list)


def fill_empty_node(header, nodes, bricks) -> None:
    empty = int(np.flatnonzero(nodes["kind"] == 0)[0])
    nodes["value"][empty, 0] = 0.5


def set_node_reserved(header, nodes, bricks) -> None:
    nodes["reserved"][3] = 1


@pytest.mark.parametrize(
    "edit, words",
    [
        (steal_brick_owner, ("bricks[1].node is 0, but nodes[",)),
        (fill_empty_node, ("is empty but holds non-zero values",)),
        (set_node_reserved, ("nodes[3].reserved is not zero",)),
    ],
)
def test_invalid_tables_are_refused_on_opening_for_use(good: Path, tmp_path: Path, edit, words) -> None:
    path = rebuild(good, tmp_path / "tables.gvo", edit=edit)
    GvoFile(path).close()  # every index is in range: the reader alone lets it through
    with pytest.raises(GvoFormatError) as caught:
        open_checked(path)
    assert all(w in str(caught.value) for w in words), caught.value
    assert not verify(path).ok
    assert_one_line_refusal(gv_bake("verify", str(path)), *words)


def test_renderer_refuses_invalid_tables(good: Path, tmp_path: Path, ctx) -> None:
    from gv.runtime.renderer import Renderer

    path = rebuild(good, tmp_path / "tables.gvo", edit=steal_brick_owner)
    with pytest.raises(GvoFormatError, match=r"bricks\[1\]\.node is 0"):
        Renderer(ctx, path, cache_mb=16)


def test_nonzero_padding_and_gaps_are_found(good: Path, tmp_path: Path) -> None:
    data = bytearray(good.read_bytes())
    header = np.frombuffer(bytes(data[:HEADER_SIZE]), dtype=HEADER_DTYPE, count=1)[0]
    with GvoFile(good) as f:
        last = int(np.argmax(f.bricks["offset"]))
        brick_end = int(f.bricks["offset"][last]) + int(f.bricks["stored_size"][last])
    node_end = int(header["node_table_offset"]) + int(header["node_table_size"])
    assert brick_end % SECTION_ALIGN and node_end < int(header["brick_table_offset"])  # the sample has padding
    for at in (1000, brick_end, node_end):
        data[at] = 7
    path = tmp_path / "padding.gvo"
    path.write_bytes(bytes(data))
    report = verify(path)
    assert report.problems == [
        "byte 1000 between the header and the data is not zero",
        f"byte {node_end} between the node_table and the brick_table is not zero",
        f"byte {brick_end} in the data section, outside every brick is not zero",
    ]
    assert report.bricks_checked > 0  # the bricks themselves are fine


@pytest.mark.parametrize("origin, size", [((1e39, 0.0, 0.0), 1.0), ((0.0, 0.0, 0.0), 1e39), ((0.0, 0.0, 0.0), 1e-50)])
def test_bounds_beyond_float32_are_refused(good: Path, tmp_path: Path, origin, size) -> None:
    def bounds(header, nodes, bricks) -> None:
        header["origin"], header["size"] = origin, size

    path = rebuild(good, tmp_path / "bounds.gvo", edit=bounds)
    with pytest.raises(GvoFormatError, match="float32"):
        GvoFile(path)


def test_verify_says_one_line_and_lists_all_with_v(good: Path, tmp_path: Path) -> None:
    def zero_levels(header, nodes, bricks) -> None:
        bricks["level"][:] = 7  # one problem per brick

    path = rebuild(good, tmp_path / "levels.gvo", edit=zero_levels)
    report = verify(path)
    assert report.count == len(report.problems) > 2
    out = gv_bake("verify", str(path))
    assert_one_line_refusal(out, f"and {report.count - 1} more problems", "-v lists them all")
    assert out.stderr.count(str(path)) == 1
    listed = gv_bake("verify", "-v", str(path))
    assert listed.returncode == EXIT_BAD_INPUT
    assert listed.stderr.splitlines() == [f"{path}: {p}" for p in report.problems]


def test_unreadable_bricks_make_one_warning_line(good: Path, tmp_path: Path, ctx, caplog) -> None:
    from gv.runtime.camera import orbit
    from gv.runtime.renderer import Renderer
    from gv.runtime.settings import RenderSettings

    with GvoFile(good) as f:
        n = len(f.bricks)
    path = rebuild(good, tmp_path / "bad_bricks.gvo", stored={b: declared_bomb() for b in range(n)})
    with caplog.at_level(logging.INFO, logger="gv.runtime"), Renderer(ctx, path, cache_mb=16) as r:
        r.render_until_converged(orbit(2.5, 30.0, 20.0), 16, 16, RenderSettings(), max_frames=4)
        bad = len(r.producer.bad_nodes)
        with pytest.raises(GvoFormatError, match=f"{bad} unreadable bricks in all"):
            r.check_bricks_read()
    assert bad > 1
    warnings = [rec for rec in caplog.records if rec.levelno >= logging.WARNING]
    assert len(warnings) == 1, [w.getMessage() for w in warnings]
