"""Hostile ``.gvo`` files with every checksum valid (tests/test_hardening_*.py, the fuzz
target's seed corpus): real bakes rebuilt around one damage, so only the damaged part
differs from what gv writes."""

from __future__ import annotations

import json
import zlib
from pathlib import Path

from gv.format.layout import DATA_ALIGN, HEADER_SIZE, SECTION_ALIGN, align
from gv.format.reader import GvoFile

ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
RLE_BLOCK_MAX = 128 << 10  # the largest zstd block


def crc(data: bytes) -> int:
    return zlib.crc32(data) & 0xFFFFFFFF


def rebuild(
    source: Path,
    target: Path,
    *,
    stored: dict[int, bytes] | None = None,
    provenance: bytes | None = None,
    edit=None,
) -> Path:
    """``source`` laid out again as gv's writer would, with brick ``i``'s stored bytes replaced
    by ``stored[i]`` (codec zstd), the provenance by ``provenance``, and ``edit(header, nodes,
    bricks)`` applied to writable copies of the records; every offset and checksum recomputed."""
    with GvoFile(source) as f:
        header = f.header.copy()
        nodes = f.nodes.copy()
        bricks = f.bricks.copy()
        payloads = [bytes(f.stored_brick(b)) for b in range(len(bricks))]
        old_provenance = json.dumps(f.provenance, sort_keys=True, separators=(",", ":")).encode()
    for b, data in (stored or {}).items():
        payloads[b] = data
        bricks["codec"][b] = 1
    data_section = bytearray()
    for b, data in enumerate(payloads):
        bricks["offset"][b] = DATA_ALIGN + len(data_section)
        bricks["stored_size"][b] = len(data)
        bricks["crc"][b] = crc(data)
        data_section += data + b"\0" * (align(len(data), SECTION_ALIGN) - len(data))
    if edit is not None:
        edit(header, nodes, bricks)
    prov = old_provenance if provenance is None else provenance
    node_off = DATA_ALIGN + len(data_section)
    brick_off = align(node_off + nodes.nbytes, SECTION_ALIGN)
    prov_off = align(brick_off + bricks.nbytes, SECTION_ALIGN)
    for name, off, size, body in (
        ("node_table", node_off, nodes.nbytes, nodes.tobytes()),
        ("brick_table", brick_off, bricks.nbytes, bricks.tobytes()),
        ("provenance", prov_off, len(prov), prov),
    ):
        header[f"{name}_offset"], header[f"{name}_size"], header[f"{name}_crc"] = off, size, crc(body)
    header["data_offset"], header["data_size"] = DATA_ALIGN, len(data_section)
    out = bytearray(prov_off + len(prov))
    out[DATA_ALIGN:node_off] = data_section
    out[node_off : node_off + nodes.nbytes] = nodes.tobytes()
    out[brick_off : brick_off + bricks.nbytes] = bricks.tobytes()
    out[prov_off:] = prov
    out[:HEADER_SIZE] = header.tobytes()
    out[HEADER_SIZE - 4 : HEADER_SIZE] = crc(bytes(out[: HEADER_SIZE - 4])).to_bytes(4, "little")
    target.write_bytes(bytes(out))
    return target


def zstd_rle_frame(blocks: int, declared: int | None) -> bytes:
    """A zstd frame of ``blocks`` RLE blocks of 128 KiB zero bytes (4 bytes each): a bomb that
    decodes to ``blocks`` × 128 KiB. ``declared``: the content size its header claims (None:
    the frame does not say)."""
    if declared is None:
        head = bytes([0x00, (17 - 10) << 3])  # no content size; window descriptor: 128 KiB
    else:
        head = bytes([0xC0, (17 - 10) << 3]) + declared.to_bytes(8, "little")  # 8-byte content size
    block = (RLE_BLOCK_MAX << 3) | (1 << 1)  # RLE, not last
    last = block | 1
    body = (block.to_bytes(3, "little") + b"\0") * (blocks - 1) + last.to_bytes(3, "little") + b"\0"
    return ZSTD_MAGIC + head + body


def declared_bomb(size: int = 1 << 62) -> bytes:
    """A tiny zstd frame whose header claims ``size`` bytes of content (single segment)."""
    return (
        ZSTD_MAGIC
        + bytes([0xE0])
        + size.to_bytes(8, "little")
        + ((1 << 3) | (1 << 1) | 1).to_bytes(3, "little")
        + b"\0"
    )


def steal_brick_owner(header, nodes, bricks) -> None:
    bricks["node"][1] = 0  # "bricks[1].node is 0, but nodes[N] owns it"
