"""Every corruption class gets a clear GvoFormatError (field + offset), never a crash."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest
from helpers.damage import fix_header_crc, fix_table_crc, sections

from gv.errors import GvoFormatError
from gv.format.layout import BRICK_RECORD_DTYPE, HEADER_DTYPE, HEADER_SIZE
from gv.format.reader import GvoFile
from gv.format.verify import verify
from gv.tools.sample import bake_sphere


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("corrupt") / "good.gvo"
    bake_sphere(path, depth=2, brick_res=8)
    return path


def open_and_read_all(path: Path) -> None:
    with GvoFile(path) as f:
        for b in range(len(f.bricks)):
            f.read_brick(b)


def write_variant(tmp_path: Path, data: bytes, name: str = "bad.gvo") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


def test_good_file_opens(good: Path) -> None:
    open_and_read_all(good)
    assert verify(str(good)).ok


def test_truncation_at_every_section(good: Path, tmp_path: Path) -> None:
    data = good.read_bytes()
    cuts = {0, 7, 100, HEADER_SIZE - 1, HEADER_SIZE, len(data) - 1}
    for off, size in sections(good).values():
        cuts |= {off, off + size // 2, off + max(size - 1, 0)}
    for cut in sorted(c for c in cuts if c < len(data)):
        p = write_variant(tmp_path, data[:cut])
        with pytest.raises(GvoFormatError) as err:
            open_and_read_all(p)
        assert str(p) in str(err.value) and "offset" in str(err.value)
        assert "\n" not in str(err.value)


@pytest.mark.parametrize("section", ["header", "node_table", "brick_table", "provenance", "data"])
def test_single_bit_flips_are_detected(good: Path, tmp_path: Path, section: str) -> None:
    data = good.read_bytes()
    if section == "header":
        off, size = 0, HEADER_SIZE
    else:
        off, size = sections(good)[section]
    rng = np.random.default_rng(7)
    if section == "data":
        # only bytes that belong to a brick are covered by a checksum (padding is not)
        with GvoFile(good) as f:
            spans = [(int(r["offset"]), int(r["stored_size"])) for r in f.bricks]
        positions = [int(o + rng.integers(0, s)) for o, s in spans[:: max(1, len(spans) // 24)]]
    else:
        positions = (
            list(range(off, off + size))
            if size <= HEADER_SIZE
            else [int(off + rng.integers(0, size)) for _ in range(48)]
        )
    for pos in positions:
        bit = int(rng.integers(0, 8))
        bad = bytearray(data)
        bad[pos] ^= 1 << bit
        p = write_variant(tmp_path, bytes(bad))
        with pytest.raises(GvoFormatError):
            open_and_read_all(p)


HEADER_EXTREMES = [
    ("version_major", 2, "newer gv"),
    ("header_size", 4096, "header_size"),
    ("tile_res", 3, "tile_res"),
    ("brick_res", 255, "brick_res"),
    ("brick_border", 0, "brick_border"),
    ("channel_count", 0, "channel_count"),
    ("channel_count", 255, "channel_count"),
    ("max_depth", 255, "max_depth"),
    ("node_record_size", 1, "node_record_size"),
    ("node_count", 2**64 - 1, "node_count"),
    ("node_count", 0, "node_count"),
    ("brick_count", 2**63, "brick_count"),
    ("node_table_offset", 2**64 - 64, "node_table"),
    ("node_table_size", 2**64 - 1, "node_table_size"),
    ("brick_table_offset", 3, "brick_table_offset"),
    ("provenance_size", 2**40, "provenance_size"),
    ("data_size", 2**62, "data_size"),
    ("size", float("nan"), "size"),
    ("size", 0.0, "size"),
    ("size", -1.0, "size"),
    ("size", float("inf"), "size"),
    ("origin", float("nan"), "origin"),
]


@pytest.mark.parametrize("field, value, expect", HEADER_EXTREMES)
def test_header_fields_at_extremes(good: Path, tmp_path: Path, field: str, value, expect: str) -> None:
    data = bytearray(good.read_bytes())
    h = np.frombuffer(bytes(data[:HEADER_SIZE]), dtype=HEADER_DTYPE, count=1)[0].copy()
    h[field] = value
    data[:HEADER_SIZE] = h.tobytes()
    fix_header_crc(data)  # so the field check itself is what fires
    p = write_variant(tmp_path, bytes(data))
    with pytest.raises(GvoFormatError) as err:
        open_and_read_all(p)
    assert expect in str(err.value)
    assert f"offset {HEADER_DTYPE.fields[field][1]}" in str(err.value) or expect in ("node_table",)


def test_bad_magic(good: Path, tmp_path: Path) -> None:
    data = bytearray(good.read_bytes())
    data[:8] = b"NOTAGVO!"
    with pytest.raises(GvoFormatError, match="not a .gvo file"):
        GvoFile(write_variant(tmp_path, bytes(data)))


def test_channel_type_unknown(good: Path, tmp_path: Path) -> None:
    data = bytearray(good.read_bytes())
    off = HEADER_DTYPE.fields["channels"][1] + 24
    data[off] = 99
    fix_header_crc(data)
    with pytest.raises(GvoFormatError, match=r"channels\[0\]\.type"):
        GvoFile(write_variant(tmp_path, bytes(data)))


def _node_dtype(good: Path):
    with GvoFile(good) as f:
        return f.node_dtype


NODE_EXTREMES = [
    (0, "kind", 7, "kind"),
    (0, "level", 200, "level"),
    (0, "child", 0, "child"),  # a cycle: the root as its own child
    (0, "child", 2**32 - 2, "child"),
    (0, "brick", 2**31, "brick"),
    (1, "value", float("nan"), "value"),
]


@pytest.mark.parametrize("index, field, value, expect", NODE_EXTREMES)
def test_node_fields_at_extremes(good: Path, tmp_path: Path, index: int, field: str, value, expect: str) -> None:
    data = bytearray(good.read_bytes())
    off, size = sections(good)["node_table"]
    nodes = np.frombuffer(bytes(data[off : off + size]), dtype=_node_dtype(good)).copy()
    nodes[index][field] = value
    data[off : off + size] = nodes.tobytes()
    fix_table_crc(data, "node_table")
    with pytest.raises(GvoFormatError, match=rf"nodes\[{index}\]\.{expect}"):
        GvoFile(write_variant(tmp_path, bytes(data)))


BRICK_EXTREMES = [
    ("offset", 2**64 - 64, "offset"),
    ("offset", 8, "offset"),
    ("stored_size", 2**32 - 1, "offset"),
    ("raw_size", 0, "raw_size"),
    ("codec", 9, "codec"),
    ("node", 2**32 - 1, "node"),
]


@pytest.mark.parametrize("field, value, expect", BRICK_EXTREMES)
def test_brick_fields_at_extremes(good: Path, tmp_path: Path, field: str, value, expect: str) -> None:
    data = bytearray(good.read_bytes())
    off, size = sections(good)["brick_table"]
    bricks = np.frombuffer(bytes(data[off : off + size]), dtype=BRICK_RECORD_DTYPE).copy()
    bricks[1][field] = value
    data[off : off + size] = bricks.tobytes()
    fix_table_crc(data, "brick_table")
    with pytest.raises(GvoFormatError, match=rf"bricks\[1\]\.{expect}"):
        GvoFile(write_variant(tmp_path, bytes(data)))


def test_verify_finds_structural_damage_the_checksums_cannot(good: Path, tmp_path: Path) -> None:
    """Two nodes sharing one brick, with every checksum recomputed: only `verify` sees it."""
    data = bytearray(good.read_bytes())
    off, size = sections(good)["node_table"]
    nodes = np.frombuffer(bytes(data[off : off + size]), dtype=_node_dtype(good)).copy()
    bricks_at = np.flatnonzero(nodes["kind"] == 2)
    nodes[bricks_at[2]]["brick"] = nodes[bricks_at[1]]["brick"]
    data[off : off + size] = nodes.tobytes()
    fix_table_crc(data, "node_table")
    p = write_variant(tmp_path, bytes(data))
    GvoFile(p).close()  # opens: every field is in range
    report = verify(str(p))
    assert not report.ok
    assert any("used by 2 nodes" in problem for problem in report.problems)


def test_zstd_payload_damage_with_matching_crc(good: Path, tmp_path: Path) -> None:
    data = bytearray(good.read_bytes())
    off, size = sections(good)["brick_table"]
    bricks = np.frombuffer(bytes(data[off : off + size]), dtype=BRICK_RECORD_DTYPE).copy()
    b = int(np.flatnonzero(bricks["codec"] == 1)[0])
    start, n = int(bricks[b]["offset"]), int(bricks[b]["stored_size"])
    data[start : start + n] = b"\x00" * n
    bricks[b]["crc"] = zlib.crc32(bytes(data[start : start + n])) & 0xFFFFFFFF
    data[off : off + size] = bricks.tobytes()
    fix_table_crc(data, "brick_table")
    with GvoFile(write_variant(tmp_path, bytes(data))) as f:
        with pytest.raises(GvoFormatError, match=rf"bricks\[{b}\]"):
            f.read_brick(b)


def test_not_a_file(tmp_path: Path) -> None:
    with pytest.raises(GvoFormatError, match="no such file"):
        GvoFile(tmp_path / "missing.gvo")
    with pytest.raises(GvoFormatError, match="directory"):
        GvoFile(tmp_path)


def test_table_damage_the_reader_accepts_renders_finite(good: Path, tmp_path: Path, ctx) -> None:
    """Random node and brick fields set to extreme values, checksums recomputed so that the
    reader's own checks decide: each file is refused with a GvInputError (at open or when its
    brick is read) or renders a frame of finite pixels; nothing else (an index error, a
    crash of the kernel) may come out. Seeded: the same 24 damages every run."""
    from gv.errors import GvInputError
    from gv.runtime.camera import orbit
    from gv.runtime.renderer import Renderer
    from gv.runtime.settings import RenderSettings

    extremes = {"u": [0, 1, 7, 8, 255, 2**31, 2**32 - 1], "i": [0, -1, 2**31 - 1], "f": [0.0, -1.0, np.nan, np.inf]}
    rng = np.random.default_rng(11)
    outcomes = {"refused": 0, "rendered": 0}
    for trial in range(24):
        name, dtype = [("node_table", _node_dtype(good)), ("brick_table", BRICK_RECORD_DTYPE)][trial % 2]
        data = bytearray(good.read_bytes())
        off, size = sections(good)[name]
        table = np.frombuffer(bytes(data[off : off + size]), dtype=dtype).copy()
        field = str(rng.choice([f for f in dtype.names if f != "reserved"]))
        record = int(rng.integers(len(table)))
        values = table[field][record : record + 1].reshape(-1)
        choices = extremes.get(values.dtype.kind, [0])
        with np.errstate(all="ignore"):
            values[int(rng.integers(values.size))] = np.asarray(choices[int(rng.integers(len(choices)))]).astype(
                values.dtype
            )
        table[field][record] = values.reshape(table[field][record].shape)
        data[off : off + size] = table.tobytes()
        fix_table_crc(data, name)
        path = write_variant(tmp_path, bytes(data), f"damaged_{trial}.gvo")
        try:
            with Renderer(ctx, path, cache_mb=16) as r:
                frame = r.render_until_converged(orbit(2.5, 30.0, 20.0), 16, 16, RenderSettings(), max_frames=8)
                r.check_bricks_read()
        except GvInputError:
            outcomes["refused"] += 1
            continue
        assert np.all(np.isfinite(frame.rgba)), f"{name}[{record}].{field}"
        outcomes["rendered"] += 1
    assert outcomes["refused"] > 0 and outcomes["rendered"] > 0  # both kinds of damage were drawn
