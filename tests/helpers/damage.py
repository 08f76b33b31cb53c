"""Files damaged on purpose: the sections of a .gvo file, its checksums made right again after
an edit, bricks that fail their checksums."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from gv.format.layout import HEADER_DTYPE, HEADER_SIZE


def header(path: Path) -> np.ndarray:
    return np.frombuffer(path.read_bytes()[:HEADER_SIZE], dtype=HEADER_DTYPE, count=1)[0]


def sections(path: Path) -> dict[str, tuple[int, int]]:
    h = header(path)
    return {
        name: (int(h[f"{name}_offset"]), int(h[f"{name}_size"]))
        for name in ("data", "node_table", "brick_table", "provenance")
    }


def fix_header_crc(data: bytearray) -> None:
    data[HEADER_SIZE - 4 : HEADER_SIZE] = (zlib.crc32(bytes(data[: HEADER_SIZE - 4])) & 0xFFFFFFFF).to_bytes(
        4, "little"
    )


def fix_table_crc(data: bytearray, name: str) -> None:
    h = np.frombuffer(bytes(data[:HEADER_SIZE]), dtype=HEADER_DTYPE, count=1)[0].copy()
    off, size = int(h[f"{name}_offset"]), int(h[f"{name}_size"])
    h[f"{name}_crc"] = zlib.crc32(bytes(data[off : off + size])) & 0xFFFFFFFF
    data[:HEADER_SIZE] = h.tobytes()
    fix_header_crc(data)


def damage_bricks(src, dst, *, every: bool = False) -> None:
    """A copy of src whose root brick (read by most views), or every brick, fails its checksum."""
    from gv.format.reader import GvoFile

    with GvoFile(src) as f:
        offsets = f.bricks["offset"] if every else [f.bricks["offset"][int(f.nodes["brick"][0])]]
        offsets = [int(o) for o in offsets]
    data = bytearray(src.read_bytes())
    for offset in offsets:
        data[offset] ^= 0xFF
    dst.write_bytes(bytes(data))
