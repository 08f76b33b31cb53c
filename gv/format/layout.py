"""Byte layout of a ``.gvo`` file, version 1.0.0: the one definition of every record.

docs/FILESPEC.md describes the same layout in words; tests/test_format_layout.py asserts
that every offset here matches the table there. All integers are little-endian.

File = header (512 bytes) | padding to DATA_ALIGN | brick data | node table | brick table |
provenance JSON, each section starting on a SECTION_ALIGN boundary.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAGIC = b"\x89GVO\r\n\x1a\n"  # like PNG's: catches text-mode and 7-bit transfer damage
VERSION = (1, 0, 0)  # major = incompatible layout; minor = compatible additions
HEADER_SIZE = 512
DATA_ALIGN = 4096  # brick data starts on a page, so it can be memory-mapped in place
SECTION_ALIGN = 64  # every section and every brick start on a cache line
NONE = 0xFFFFFFFF  # "no child" / "no brick"
MAX_CHANNELS = 8
CHANNEL_NAME_BYTES = 24
MAX_DEPTH = 16  # deepest level: node coordinates and kernel positions stay exact in float32
SUPPORTED_TILE_RES = (2,)
SUPPORTED_BRICK_RES = (4, 8, 16, 32)
SUPPORTED_BORDER = (1,)

# Node kinds.
EMPTY, TERMINAL, BRICK = 0, 1, 2
KIND_NAMES = {EMPTY: "empty", TERMINAL: "terminal", BRICK: "brick"}

# Brick codecs.
CODEC_NONE, CODEC_ZSTD = 0, 1
CODEC_NAMES = {CODEC_NONE: "none", CODEC_ZSTD: "zstd"}


@dataclass(frozen=True)
class ChannelType:
    code: int
    name: str
    dtype: np.dtype  # storage dtype of one component
    normalized: bool  # integer storage mapped to [0,1] (unsigned) or [-1,1] (signed)


CHANNEL_TYPES = {
    t.code: t
    for t in (
        ChannelType(1, "u8", np.dtype("u1"), True),
        ChannelType(2, "s8", np.dtype("i1"), True),
        ChannelType(3, "f16", np.dtype("<f2"), False),
        ChannelType(4, "f32", np.dtype("<f4"), False),
    )
}
CHANNEL_TYPES_BY_NAME = {t.name: t for t in CHANNEL_TYPES.values()}

CHANNEL_DTYPE = np.dtype(
    [
        ("name", f"S{CHANNEL_NAME_BYTES}"),
        ("type", "u1"),
        ("components", "u1"),
        ("reserved", "u1", (6,)),
    ]
)
assert CHANNEL_DTYPE.itemsize == 32

HEADER_DTYPE = np.dtype(
    [
        ("magic", "S8"),  # 0
        ("version_major", "<u2"),  # 8
        ("version_minor", "<u2"),  # 10
        ("version_patch", "<u2"),  # 12
        ("header_size", "<u2"),  # 14
        ("flags", "<u4"),  # 16
        ("tile_res", "u1"),  # 20
        ("brick_res", "u1"),  # 21
        ("brick_border", "u1"),  # 22
        ("channel_count", "u1"),  # 23
        ("max_depth", "u1"),  # 24
        ("reserved0", "u1", (3,)),  # 25
        ("node_record_size", "<u4"),  # 28
        ("node_count", "<u8"),  # 32
        ("brick_count", "<u8"),  # 40
        ("origin", "<f8", (3,)),  # 48
        ("size", "<f8"),  # 72
        ("node_table_offset", "<u8"),  # 80
        ("node_table_size", "<u8"),  # 88
        ("brick_table_offset", "<u8"),  # 96
        ("brick_table_size", "<u8"),  # 104
        ("provenance_offset", "<u8"),  # 112
        ("provenance_size", "<u8"),  # 120
        ("data_offset", "<u8"),  # 128
        ("data_size", "<u8"),  # 136
        ("node_table_crc", "<u4"),  # 144
        ("brick_table_crc", "<u4"),  # 148
        ("provenance_crc", "<u4"),  # 152
        ("reserved1", "<u4"),  # 156
        ("channels", CHANNEL_DTYPE, (MAX_CHANNELS,)),  # 160
        ("reserved2", "u1", (92,)),  # 416
        ("header_crc", "<u4"),  # 508: CRC-32 of bytes 0..507
    ]
)
assert HEADER_DTYPE.itemsize == HEADER_SIZE

BRICK_RECORD_DTYPE = np.dtype(
    [
        ("offset", "<u8"),  # 0: absolute file offset of the stored bytes
        ("stored_size", "<u4"),  # 8
        ("raw_size", "<u4"),  # 12
        ("crc", "<u4"),  # 16: CRC-32 of the stored bytes
        ("node", "<u4"),  # 20: the node that owns this brick
        ("codec", "u1"),  # 24
        ("level", "u1"),  # 25
        ("reserved", "u1", (6,)),  # 26
    ]
)
assert BRICK_RECORD_DTYPE.itemsize == 32

NODE_FIXED_BYTES = 12


def node_record_dtype(components: int) -> np.dtype:
    """Node record for a file whose channels have ``components`` components in total.

    value: the constant of a terminal node (zero for empty, the interior mean for a brick);
    min/max: bounds over every voxel of the node's brick, border included, so that any
    interpolated sample inside the node lies within them.
    """
    return np.dtype(
        [
            ("kind", "u1"),  # 0
            ("level", "u1"),  # 1
            ("reserved", "<u2"),  # 2
            ("child", "<u4"),  # 4: first of tile_res³ consecutive children, or NONE
            ("brick", "<u4"),  # 8: brick table index, or NONE
            ("value", "<f4", (components,)),  # 12
            ("min", "<f4", (components,)),
            ("max", "<f4", (components,)),
        ]
    )


def align(n: int, alignment: int) -> int:
    return (n + alignment - 1) // alignment * alignment


def field_offset(dtype: np.dtype, name: str) -> int:
    """Byte offset of ``name`` within a record of ``dtype``."""
    assert dtype.fields is not None
    return int(dtype.fields[name][1])
