"""Memory-mapped, bounds-checked reader of ``.gvo`` files.

Opening a file checks the header (magic, version, sizes, CRC), every section's bounds and
checksum, and every node and brick record field against the counts, with vectorised
NumPy checks, before anything is used. No allocation is sized from a field that has not
been checked against the file's real size. Bricks are read one at a time, on demand,
straight from the mapping; each brick's CRC is checked when it is read, and a compressed
brick is decoded into no more than its raw size, whatever its frame claims (no bombs).
"""

from __future__ import annotations

import json
import mmap
import os
import stat
import zlib
from pathlib import Path
from types import TracebackType

import numpy as np
import zstandard

from gv.errors import GvInputError, GvoFormatError
from gv.format.channels import BrickLayout, Channel
from gv.format.layout import (
    BRICK,
    BRICK_RECORD_DTYPE,
    CHANNEL_TYPES,
    CODEC_NAMES,
    CODEC_NONE,
    CODEC_ZSTD,
    EMPTY,
    HEADER_DTYPE,
    HEADER_SIZE,
    KIND_NAMES,
    MAGIC,
    MAX_CHANNELS,
    MAX_DEPTH,
    NONE,
    SECTION_ALIGN,
    SUPPORTED_BORDER,
    SUPPORTED_BRICK_RES,
    SUPPORTED_TILE_RES,
    TERMINAL,
    VERSION,
    field_offset,
    node_record_dtype,
)

MAX_PROVENANCE_BYTES = 16 << 20
MAX_PROVENANCE_DEPTH = 64  # JSON nesting: deeper would overflow recursive readers (json, printing)
# A zstd frame may ask for a window this large at most: above every raw brick size (34³ voxels of
# 32 float32 components is 5 MiB), far below what a hostile frame could otherwise claim.
MAX_ZSTD_WINDOW = 8 << 20
F32_MAX = float(np.finfo(np.float32).max)


def _field_offset(name: str) -> int:
    return field_offset(HEADER_DTYPE, name)


def _crc(data: bytes | memoryview) -> int:
    return zlib.crc32(data) & 0xFFFFFFFF


class GvoFile:
    """An open ``.gvo`` file. Attributes are read-only views into the mapping.

    header: the header record (numpy void of HEADER_DTYPE)
    layout: BrickLayout (brick resolution, border, channels)
    nodes: node table (structured array, node_record_dtype), root at index 0, BFS order
    bricks: brick table (structured array, BRICK_RECORD_DTYPE)
    provenance: the bake's JSON block as a dict
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._mmap: mmap.mmap | None = None
        try:
            fd = os.open(self.path, os.O_RDONLY)
        except FileNotFoundError:
            raise GvoFormatError(str(self.path), "file", 0, "no such file") from None
        except IsADirectoryError:
            raise GvoFormatError(str(self.path), "file", 0, "is a directory") from None
        except OSError as exc:
            raise GvoFormatError(str(self.path), "file", 0, exc.strerror or str(exc)) from None
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                self._fail(
                    "file",
                    0,
                    "is a directory" if stat.S_ISDIR(st.st_mode) else "is not a regular file",
                )
            self.file_size = st.st_size
            if self.file_size < HEADER_SIZE:
                self._fail(
                    "header",
                    0,
                    f"file is {self.file_size} bytes, shorter than the {HEADER_SIZE}-byte header",
                )
            self._mmap = mmap.mmap(fd, 0, access=mmap.ACCESS_READ)
        finally:
            os.close(fd)
        try:
            self._check_header()
            self._load_tables()
        except BaseException:
            self.close()
            raise
        self._decompressor = zstandard.ZstdDecompressor(max_window_size=MAX_ZSTD_WINDOW)
        self._bad_bricks: set[int] = set()

    # -- errors -------------------------------------------------------------------------
    def _fail(self, field: str, offset: int, message: str) -> None:
        raise GvoFormatError(str(self.path), field, offset, message)

    def _header_field(self, name: str) -> int:
        return int(self.header[name])

    # -- header -------------------------------------------------------------------------
    def _check_header(self) -> None:
        assert self._mmap is not None
        raw = self._mmap[:HEADER_SIZE]
        h = np.frombuffer(raw, dtype=HEADER_DTYPE, count=1)[0]
        self.header = h
        if bytes(h["magic"]) != MAGIC:
            self._fail("magic", 0, f"not a .gvo file (magic {raw[:8]!r})")
        major = int(h["version_major"])
        if major != VERSION[0]:
            newer = "a newer" if major > VERSION[0] else "an older"
            self._fail(
                "version_major",
                _field_offset("version_major"),
                f"format version {major}.{int(h['version_minor'])}.{int(h['version_patch'])} was written by "
                f"{newer} gv; this gv reads {VERSION[0]}.x",
            )
        stored_crc = int(h["header_crc"])
        if _crc(raw[:-4]) != stored_crc:
            self._fail(
                "header_crc",
                _field_offset("header_crc"),
                "header checksum mismatch (header is corrupt)",
            )
        if int(h["header_size"]) != HEADER_SIZE:
            self._fail(
                "header_size",
                _field_offset("header_size"),
                f"{int(h['header_size'])}, expected {HEADER_SIZE}",
            )

        def check_in(name: str, allowed: tuple[int, ...]) -> None:
            if self._header_field(name) not in allowed:
                self._fail(name, _field_offset(name), f"{self._header_field(name)} is not one of {allowed}")

        check_in("tile_res", SUPPORTED_TILE_RES)
        check_in("brick_res", SUPPORTED_BRICK_RES)
        check_in("brick_border", SUPPORTED_BORDER)
        n_channels = self._header_field("channel_count")
        if not 1 <= n_channels <= MAX_CHANNELS:
            self._fail(
                "channel_count",
                _field_offset("channel_count"),
                f"{n_channels} is not in 1..{MAX_CHANNELS}",
            )
        if self._header_field("max_depth") > MAX_DEPTH:
            self._fail(
                "max_depth",
                _field_offset("max_depth"),
                f"{self._header_field('max_depth')} exceeds {MAX_DEPTH}",
            )
        channels = []
        base = _field_offset("channels")
        for i in range(n_channels):
            rec = h["channels"][i]
            off = base + i * 32
            name_bytes = bytes(rec["name"]).rstrip(b"\0")
            try:
                name = name_bytes.decode("ascii")
            except UnicodeDecodeError:
                self._fail(f"channels[{i}].name", off, f"not ASCII: {name_bytes!r}")
            if int(rec["type"]) not in CHANNEL_TYPES:
                self._fail(f"channels[{i}].type", off + 24, f"unknown channel type {int(rec['type'])}")
            if not 1 <= int(rec["components"]) <= 4:
                self._fail(
                    f"channels[{i}].components",
                    off + 25,
                    f"{int(rec['components'])} is not in 1..4",
                )
            try:
                channels.append(Channel(name, CHANNEL_TYPES[int(rec["type"])].name, int(rec["components"])))
            except GvInputError as exc:
                self._fail(f"channels[{i}]", off, str(exc))
        try:
            self.layout = BrickLayout(
                self._header_field("brick_res"), self._header_field("brick_border"), tuple(channels)
            )
        except GvInputError as exc:
            self._fail("channels", base, str(exc))
        origin = np.asarray(h["origin"], dtype=np.float64)
        size = float(h["size"])
        if not np.all(np.isfinite(origin)):
            self._fail("origin", _field_offset("origin"), f"non-finite origin {origin.tolist()}")
        if not (np.isfinite(size) and size > 0):
            self._fail("size", _field_offset("size"), f"root size {size} must be finite and positive")
        # The runtime works in float32: the whole cube must be representable there, with a size
        # that does not round to zero.
        corners = np.abs(np.concatenate([origin, origin + size]))
        if not np.all(corners <= F32_MAX):
            self._fail("origin", _field_offset("origin"), f"bounds {origin.tolist()} + {size} overflow float32")
        if np.float32(size) <= 0 or not np.isfinite(np.float32(size)):
            self._fail("size", _field_offset("size"), f"root size {size} is not a positive float32")
        self.origin = tuple(float(x) for x in origin)
        self.size = size
        self.node_dtype = node_record_dtype(self.layout.components)
        if self._header_field("node_record_size") != self.node_dtype.itemsize:
            self._fail(
                "node_record_size",
                _field_offset("node_record_size"),
                f"{self._header_field('node_record_size')}, expected {self.node_dtype.itemsize} for these channels",
            )

    def _section(self, name: str, record_size: int, count_field: str | None) -> tuple[int, int]:
        off = self._header_field(f"{name}_offset")
        size = self._header_field(f"{name}_size")
        if off < HEADER_SIZE or off % SECTION_ALIGN:
            self._fail(
                f"{name}_offset",
                _field_offset(f"{name}_offset"),
                f"{off} is not a {SECTION_ALIGN}-aligned offset after the header",
            )
        if off + size > self.file_size:  # Python ints: no overflow
            self._fail(
                f"{name}_size",
                _field_offset(f"{name}_size"),
                f"section [{off}, {off + size}) runs past the end of the file ({self.file_size} bytes): truncated?",
            )
        if count_field is not None:
            count = self._header_field(count_field)
            if count * record_size != size:
                self._fail(
                    count_field,
                    _field_offset(count_field),
                    f"{count} records of {record_size} bytes do not fill the {size}-byte {name}",
                )
        return off, size

    # -- tables ---------------------------------------------------------------------------
    def _load_tables(self) -> None:
        assert self._mmap is not None
        mm = self._mmap
        data_off, data_size = self._section("data", 1, None)
        node_off, node_size = self._section("node_table", self.node_dtype.itemsize, "node_count")
        brick_off, brick_size = self._section("brick_table", BRICK_RECORD_DTYPE.itemsize, "brick_count")
        prov_off, prov_size = self._section("provenance", 1, None)
        if prov_off + prov_size != self.file_size:
            self._fail(
                "provenance_size",
                _field_offset("provenance_size"),
                f"the file is {self.file_size} bytes but its last section ends at {prov_off + prov_size}",
            )
        if self._header_field("node_count") < 1:
            self._fail("node_count", _field_offset("node_count"), "a file holds at least the root node")
        if prov_size > MAX_PROVENANCE_BYTES:
            self._fail(
                "provenance_size",
                _field_offset("provenance_size"),
                f"{prov_size} bytes exceeds {MAX_PROVENANCE_BYTES}",
            )

        for name, off, size in (
            ("node_table", node_off, node_size),
            ("brick_table", brick_off, brick_size),
            ("provenance", prov_off, prov_size),
        ):
            if _crc(memoryview(mm)[off : off + size]) != self._header_field(f"{name}_crc"):
                self._fail(
                    f"{name}_crc",
                    _field_offset(f"{name}_crc"),
                    f"{name} checksum mismatch: the {name} at offset {off} is corrupt",
                )

        self.nodes = np.frombuffer(mm, dtype=self.node_dtype, count=self._header_field("node_count"), offset=node_off)
        self.bricks = np.frombuffer(
            mm, dtype=BRICK_RECORD_DTYPE, count=self._header_field("brick_count"), offset=brick_off
        )
        self._node_table_offset = node_off
        self._brick_table_offset = brick_off
        self._data_range = (data_off, data_off + data_size)
        self.provenance = self._parse_provenance(bytes(mm[prov_off : prov_off + prov_size]), prov_off)
        self._check_records()

    def _parse_provenance(self, data: bytes, offset: int) -> dict:
        try:
            value = json.loads(data or b"{}")
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            self._fail("provenance", offset, f"not valid JSON: {exc}")
        except RecursionError:  # the C parser's own guard, before the stack is at risk
            self._fail("provenance", offset, f"JSON nested more than {MAX_PROVENANCE_DEPTH} deep")
        if (depth := json_depth(value)) > MAX_PROVENANCE_DEPTH:
            self._fail("provenance", offset, f"JSON nested {depth} deep, more than {MAX_PROVENANCE_DEPTH}")
        if not isinstance(value, dict):
            self._fail("provenance", offset, f"a JSON {type(value).__name__}, not an object")
        return value

    def _node_fail(self, index: int, field: str, message: str) -> None:
        offset = self._node_table_offset + index * self.node_dtype.itemsize + field_offset(self.node_dtype, field)
        self._fail(f"nodes[{index}].{field}", offset, message)

    def _brick_fail(self, index: int, field: str, message: str) -> None:
        offset = (
            self._brick_table_offset + index * BRICK_RECORD_DTYPE.itemsize + field_offset(BRICK_RECORD_DTYPE, field)
        )
        self._fail(f"bricks[{index}].{field}", offset, message)

    def _check_records(self) -> None:
        """Every field that indexes something is in range (the rest is `verify`'s job)."""
        nodes, bricks = self.nodes, self.bricks
        n_nodes, n_bricks = len(nodes), len(bricks)
        tile = self._header_field("tile_res") ** 3

        def first(mask: np.ndarray) -> int | None:
            hits = np.flatnonzero(mask)
            return int(hits[0]) if len(hits) else None

        if (i := first(nodes["kind"] > BRICK)) is not None:
            self._node_fail(i, "kind", f"unknown node kind {int(nodes['kind'][i])}")
        if (i := first(nodes["level"] > self._header_field("max_depth"))) is not None:
            self._node_fail(
                i,
                "level",
                f"{int(nodes['level'][i])} exceeds max_depth {self._header_field('max_depth')}",
            )
        child = nodes["child"].astype(np.int64)
        has_child = nodes["child"] != NONE
        index = np.arange(n_nodes, dtype=np.int64)
        if (i := first(has_child & ((child <= index) | (child + tile > n_nodes)))) is not None:
            self._node_fail(
                i,
                "child",
                f"{int(child[i])} is out of range (nodes after {i}, tile of {tile}, {n_nodes} nodes)",
            )
        if (i := first(has_child & (nodes["kind"] != BRICK))) is not None:
            self._node_fail(i, "child", f"a {KIND_NAMES[int(nodes['kind'][i])]} node has children")
        has_brick = nodes["brick"] != NONE
        if (i := first(has_brick & (nodes["brick"].astype(np.int64) >= n_bricks))) is not None:
            self._node_fail(i, "brick", f"{int(nodes['brick'][i])} is out of range ({n_bricks} bricks)")
        if (i := first((nodes["kind"] == BRICK) != has_brick)) is not None:
            self._node_fail(
                i,
                "brick",
                f"a {KIND_NAMES[int(nodes['kind'][i])]} node {'has' if has_brick[i] else 'lacks'} a brick",
            )
        for field in ("value", "min", "max"):
            if (i := first(~np.all(np.isfinite(nodes[field]), axis=1))) is not None:
                self._node_fail(i, field, "non-finite value")

        lo, hi = self._data_range
        off = bricks["offset"].astype(np.uint64)
        stored = bricks["stored_size"].astype(np.uint64)
        outside = (off < lo) | (off > hi)
        # hi - off cannot wrap once off <= hi: no uint64 overflow from a hostile offset
        outside |= stored > np.where(outside, np.uint64(0), np.uint64(hi) - np.minimum(off, np.uint64(hi)))
        if (i := first(outside | (off % SECTION_ALIGN != 0))) is not None:
            end = int(off[i]) + int(stored[i])
            self._brick_fail(
                i,
                "offset",
                f"brick bytes [{int(off[i])}, {end}) are outside the data section [{lo}, {hi})",
            )
        if (i := first(bricks["raw_size"] != self.layout.raw_size)) is not None:
            self._brick_fail(
                i,
                "raw_size",
                f"{int(bricks['raw_size'][i])}, the layout says {self.layout.raw_size}",
            )
        if (i := first(bricks["codec"] > CODEC_ZSTD)) is not None:
            self._brick_fail(i, "codec", f"unknown codec {int(bricks['codec'][i])}")
        if (i := first((bricks["codec"] == CODEC_NONE) & (bricks["stored_size"] != bricks["raw_size"]))) is not None:
            self._brick_fail(i, "stored_size", "an uncompressed brick must store raw_size bytes")
        if (i := first(bricks["node"].astype(np.int64) >= n_nodes)) is not None:
            self._brick_fail(i, "node", f"{int(bricks['node'][i])} is out of range ({n_nodes} nodes)")

    # -- bricks ---------------------------------------------------------------------------
    def stored_brick(self, index: int) -> memoryview:
        """The stored (possibly compressed) bytes of one brick, straight from the mapping."""
        if not 0 <= index < len(self.bricks):
            raise IndexError(f"brick {index} out of range ({len(self.bricks)} bricks)")
        assert self._mmap is not None
        rec = self.bricks[index]
        off = int(rec["offset"])
        return memoryview(self._mmap)[off : off + int(rec["stored_size"])]

    def file_bytes(self) -> np.ndarray:
        """The whole file as a read-only uint8 view of the mapping."""
        assert self._mmap is not None
        return np.frombuffer(self._mmap, dtype=np.uint8)

    def raw_brick(self, index: int) -> bytes:
        """Checksum-verified, decompressed bytes of one brick (raises GvoFormatError if bad)."""
        stored = self.stored_brick(index)
        rec = self.bricks[index]
        if _crc(stored) != int(rec["crc"]):
            self._brick_fail(
                index,
                "crc",
                f"brick checksum mismatch (stored bytes at offset {int(rec['offset'])})",
            )
        if int(rec["codec"]) == CODEC_NONE:
            return bytes(stored)
        return self._decode_zstd(index, stored, int(rec["raw_size"]))

    def _decode_zstd(self, index: int, stored: memoryview, raw_size: int) -> bytes:
        """One zstd frame decoded into at most ``raw_size`` + 1 bytes, whatever the frame claims:
        the size in its header is checked first (a frame cannot decode past it), and a frame
        that does not say is stream-decoded up to the cap."""
        try:
            declared = zstandard.frame_content_size(stored)
        except zstandard.ZstdError as exc:
            self._brick_fail(index, "codec", f"not a zstd frame: {exc}")
        if declared not in (raw_size, -1):  # -1: the frame does not say
            self._brick_fail(index, "raw_size", f"the zstd frame declares {declared} bytes, expected {raw_size}")
        parts: list[bytes] = []
        got = 0
        try:
            if declared == raw_size:  # what gv writes: one allocation of raw_size, twice as quick
                parts.append(self._decompressor.decompress(stored))
                got = len(parts[0])
            else:
                with self._decompressor.stream_reader(stored, read_across_frames=False) as reader:
                    while got <= raw_size and (part := reader.read(raw_size + 1 - got)):
                        parts.append(part)
                        got += len(part)
        except zstandard.ZstdError as exc:
            self._brick_fail(index, "codec", f"zstd data does not decode: {exc}")
        if got > raw_size:
            self._brick_fail(index, "raw_size", f"decodes to more than {raw_size} bytes")
        if got != raw_size:
            self._brick_fail(index, "raw_size", f"decoded {got} bytes, expected {raw_size}")
        return parts[0] if len(parts) == 1 else b"".join(parts)

    def read_brick(self, index: int) -> dict[str, np.ndarray]:
        """One brick as {channel: float32 array (S, S, S, components)} indexed [z, y, x, c]."""
        return self.layout.decode(self.raw_brick(index))

    # -- geometry ------------------------------------------------------------------------
    @property
    def max_depth(self) -> int:
        return self._header_field("max_depth")

    @property
    def version(self) -> tuple[int, int, int]:
        return (
            self._header_field("version_major"),
            self._header_field("version_minor"),
            self._header_field("version_patch"),
        )

    def codec_name(self, index: int) -> str:
        return CODEC_NAMES[int(self.bricks[index]["codec"])]

    def kind_counts_per_level(self) -> dict[int, dict[str, int]]:
        out: dict[int, dict[str, int]] = {}
        levels, kinds = self.nodes["level"], self.nodes["kind"]
        for level in range(self.max_depth + 1):
            at = kinds[levels == level]
            out[level] = {KIND_NAMES[k]: int(np.count_nonzero(at == k)) for k in (EMPTY, TERMINAL, BRICK)}
        return out

    # -- lifetime ------------------------------------------------------------------------
    def close(self) -> None:
        # Views into the mapping must go first, or mmap.close() raises BufferError.
        for attr in ("nodes", "bricks", "header"):
            self.__dict__.pop(attr, None)
        if self._mmap is not None:
            try:
                self._mmap.close()
            except BufferError:
                pass  # a caller still holds a view; the mapping closes when it is dropped
            self._mmap = None

    def __enter__(self) -> GvoFile:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def json_depth(value: object) -> int:
    """How deeply a parsed JSON value nests (a scalar: 0), found without recursion."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else None
        if children is not None:
            deepest = max(deepest, depth)
            stack.extend((child, depth + 1) for child in children)
    return deepest


def open_gvo(path: str | os.PathLike[str]) -> GvoFile:
    return GvoFile(path)
