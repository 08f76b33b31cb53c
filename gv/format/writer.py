"""Streaming, atomic, deterministic writer of ``.gvo`` files.

Bricks are appended as they are produced; the node table, brick table and provenance go
after them, and the header is written last. Everything goes to a temporary file in the
target's folder, which is fsynced and renamed over the target only when complete: a
writer that dies midway leaves the previous file (if any) untouched and no partial file
at the target path. Same inputs in the same order give the same bytes: no timestamps,
sorted JSON, a fixed compression level.
"""

from __future__ import annotations

import json
import os
import tempfile
import zlib
from pathlib import Path
from types import TracebackType

import numpy as np
import zstandard

from gv.atomic import fsync_dir, remove_stale_temps, umask
from gv.errors import GvError, GvInputError
from gv.format.channels import BrickLayout
from gv.format.layout import (
    BRICK_RECORD_DTYPE,
    CODEC_NONE,
    CODEC_ZSTD,
    DATA_ALIGN,
    HEADER_DTYPE,
    HEADER_SIZE,
    MAGIC,
    MAX_DEPTH,
    NONE,
    SECTION_ALIGN,
    VERSION,
    align,
    node_record_dtype,
)

ZSTD_LEVEL = 3
CODECS = {"none": CODEC_NONE, "zstd": CODEC_ZSTD}


def _crc(data: bytes | memoryview) -> int:
    return zlib.crc32(data) & 0xFFFFFFFF


class GvoWriter:
    """Write one ``.gvo`` file. Use as a context manager, or call finish()/abort().

    >>> with GvoWriter(path, layout, origin=(0, 0, 0), size=1.0) as w:
    ...     b = w.add_brick(voxels)            # returns the brick index
    ...     w.finish(nodes, provenance={...})  # nodes: node_record_dtype array, BFS order
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        layout: BrickLayout,
        *,
        origin: tuple[float, float, float],
        size: float,
        codec: str = "zstd",
    ) -> None:
        self.path = Path(path)
        self.layout = layout
        self.origin = tuple(float(x) for x in origin)
        self.size = float(size)
        if not all(np.isfinite(self.origin)) or not np.isfinite(self.size) or self.size <= 0:
            raise GvInputError(f"bounds must be finite with a positive size: origin {origin}, size {size}")
        if codec not in CODECS:
            raise GvInputError(f"codec {codec!r} is not one of {sorted(CODECS)}")
        self.codec = CODECS[codec]
        folder = self.path.parent if str(self.path.parent) else Path(".")
        if not folder.is_dir():
            raise GvInputError(f"output folder {folder} does not exist")
        remove_stale_temps(self.path)  # those a killed bake of this target left
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=folder)
        self._tmp_path = Path(tmp)
        os.chmod(self._tmp_path, 0o666 & ~umask())  # mkstemp's 0600 would survive the rename
        self._file = os.fdopen(fd, "w+b")
        self._file.write(b"\0" * DATA_ALIGN)  # header placeholder + padding to the data
        self._pos = DATA_ALIGN
        self._bricks: list[tuple[int, int, int, int]] = []  # offset, stored, crc, codec
        self._compressor = zstandard.ZstdCompressor(level=ZSTD_LEVEL, write_checksum=False)
        self._done = False

    def __enter__(self) -> GvoWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if not self._done:
            self.abort()

    @property
    def finished(self) -> bool:
        return self._done

    @property
    def brick_count(self) -> int:
        return len(self._bricks)

    @property
    def bytes_written(self) -> int:
        return self._pos

    def add_brick(self, voxels: dict[str, np.ndarray]) -> int:
        """Encode, compress and append one brick; returns its index in the brick table."""
        return self.add_raw_brick(self.layout.encode(voxels))

    def add_raw_brick(self, raw: bytes) -> int:
        return int(self.add_raw_bricks(np.frombuffer(raw, dtype=np.uint8)[None])[0])

    def add_raw_bricks(self, raws: np.ndarray) -> np.ndarray:
        """Compress and append n raw bricks (uint8 rows of ``raw_size`` bytes); their indices."""
        raws = np.asarray(raws)
        if raws.ndim != 2 or raws.shape[1] != self.layout.raw_size:
            raise GvError(f"brick of {raws.shape[-1] if raws.ndim else 0} bytes, layout says {self.layout.raw_size}")
        first = len(self._bricks)
        for row in raws:
            stored, codec = row.data, CODEC_NONE
            if self.codec == CODEC_ZSTD:
                packed = self._compressor.compress(stored)
                if len(packed) < len(stored):  # incompressible bricks stay raw: cheaper to read
                    stored, codec = packed, CODEC_ZSTD
            self._bricks.append((self._pos, len(stored), _crc(stored), codec))
            self._write_aligned(stored)
        return np.arange(first, len(self._bricks))

    def _write_aligned(self, data: bytes | memoryview) -> int:
        start = self._pos
        self._file.write(data)
        end = align(start + len(data), SECTION_ALIGN)
        self._file.write(b"\0" * (end - start - len(data)))
        self._pos = end
        return start

    def finish(self, nodes: np.ndarray, provenance: dict | None = None) -> Path:
        """Write the tables and the header, then atomically replace the target."""
        if self._done:
            raise GvError("writer already finished")
        try:
            self._finish(nodes, provenance or {})
        except BaseException:
            self.abort()
            raise
        self._done = True
        return self.path

    def _finish(self, nodes: np.ndarray, provenance: dict) -> None:
        layout = self.layout
        ndt = node_record_dtype(layout.components)
        nodes = np.ascontiguousarray(nodes, dtype=ndt)
        if len(nodes) == 0:
            raise GvError("an octree has at least a root node")
        max_depth = int(nodes["level"].max())
        if max_depth > MAX_DEPTH:
            raise GvInputError(f"depth {max_depth} exceeds the format's maximum {MAX_DEPTH}")
        bricks = np.zeros(len(self._bricks), dtype=BRICK_RECORD_DTYPE)
        bricks["node"] = NONE
        for i, (offset, stored, crc, codec) in enumerate(self._bricks):
            bricks[i]["offset"] = offset
            bricks[i]["stored_size"] = stored
            bricks[i]["raw_size"] = layout.raw_size
            bricks[i]["crc"] = crc
            bricks[i]["codec"] = codec
        owners = np.nonzero(nodes["brick"] != NONE)[0]
        if np.any(nodes["brick"][owners] >= len(bricks)):
            raise GvError("a node refers to a brick that was never written")
        bricks["node"][nodes["brick"][owners]] = owners
        bricks["level"][nodes["brick"][owners]] = nodes["level"][owners]

        data_size = self._pos - DATA_ALIGN
        node_bytes = nodes.tobytes()
        brick_bytes = bricks.tobytes()
        prov_bytes = json.dumps(provenance, sort_keys=True, separators=(",", ":")).encode()
        node_off = self._write_aligned(node_bytes)
        brick_off = self._write_aligned(brick_bytes)
        prov_off = self._pos
        self._file.write(prov_bytes)  # the file ends exactly here: truncation is visible

        h = np.zeros((), dtype=HEADER_DTYPE)
        h["magic"] = MAGIC
        h["version_major"], h["version_minor"], h["version_patch"] = VERSION
        h["header_size"] = HEADER_SIZE
        h["tile_res"] = 2
        h["brick_res"] = layout.brick_res
        h["brick_border"] = layout.border
        h["channel_count"] = len(layout.channels)
        h["max_depth"] = max_depth
        h["node_record_size"] = ndt.itemsize
        h["node_count"] = len(nodes)
        h["brick_count"] = len(bricks)
        h["origin"] = self.origin
        h["size"] = self.size
        h["node_table_offset"], h["node_table_size"] = node_off, len(node_bytes)
        h["brick_table_offset"], h["brick_table_size"] = brick_off, len(brick_bytes)
        h["provenance_offset"], h["provenance_size"] = prov_off, len(prov_bytes)
        h["data_offset"], h["data_size"] = DATA_ALIGN, data_size
        h["node_table_crc"] = _crc(node_bytes)
        h["brick_table_crc"] = _crc(brick_bytes)
        h["provenance_crc"] = _crc(prov_bytes)
        for i, c in enumerate(layout.channels):
            h["channels"][i]["name"] = c.name.encode("ascii")
            h["channels"][i]["type"] = c.ctype.code
            h["channels"][i]["components"] = c.components
        header = bytearray(h.tobytes())
        header[-4:] = _crc(bytes(header[:-4])).to_bytes(4, "little")

        self._file.seek(0)
        self._file.write(header)
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self._tmp_path, self.path)
        fsync_dir(self.path.parent)

    def abort(self) -> None:
        """Drop the temporary file; the target path is left as it was."""
        if not self._file.closed:
            self._file.close()
        self._tmp_path.unlink(missing_ok=True)
        self._done = True
