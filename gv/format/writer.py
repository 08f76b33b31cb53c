"""Streaming, atomic, deterministic writer of ``.gvo`` files.

Bricks are appended as they are produced; the node table, brick table and provenance go
after them, and the header is written last. Everything goes to a temporary file in the
target's folder, which is fsynced and renamed over the target only when complete: a
writer that dies midway leaves the previous file (if any) untouched and no partial file
at the target path. Same inputs in the same order give the same bytes: no timestamps,
sorted JSON, a fixed compression level.

Compression and checksums run on ``workers`` threads (zstandard and zlib release the GIL),
so a baker's next batch computes while this one is packed; finished bricks are written in
the order they were given, so the bytes do not depend on the thread count. At most
``max_pending_bytes`` of raw bricks wait for their turn: a batch beyond that waits for the
oldest to be written, which bounds the memory a fast producer can fill.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
import zlib
from array import array
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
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
DEFAULT_WORKERS = min(8, os.cpu_count() or 1)
CHUNK_BRICKS = 256  # bricks per compression task: enough to amortise the hand-over
DEFAULT_PENDING_BYTES = 64 << 20

_local = threading.local()


def _crc(data: bytes | memoryview) -> int:
    return zlib.crc32(data) & 0xFFFFFFFF


def _pack(raws: np.ndarray, codec: int) -> list[tuple[bytes | memoryview, int, int]]:
    """(stored bytes, crc, codec) of each raw brick; incompressible bricks stay raw
    (cheaper to read). One compressor per thread: a compressor is not thread-safe."""
    compressor = getattr(_local, "compressor", None)
    if compressor is None:
        compressor = _local.compressor = zstandard.ZstdCompressor(level=ZSTD_LEVEL, write_checksum=False)
    out: list[tuple[bytes | memoryview, int, int]] = []
    for row in raws:
        stored, kind = row.data, CODEC_NONE
        if codec == CODEC_ZSTD:
            packed = compressor.compress(stored)
            if len(packed) < len(stored):
                stored, kind = packed, CODEC_ZSTD
        out.append((stored, _crc(stored), kind))
    return out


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
        workers: int = DEFAULT_WORKERS,
        max_pending_bytes: int = DEFAULT_PENDING_BYTES,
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
        if workers < 0:
            raise GvInputError(f"workers must be >= 0, got {workers}")
        self._bricks = array("Q")  # offset, stored size, crc, codec per brick: 32 bytes each
        self._given = 0  # bricks handed in (indices are given at once, written in order)
        self._pool = ThreadPoolExecutor(workers, thread_name_prefix="gvo-pack") if workers else None
        self._queue: deque[tuple[Future, int]] = deque()  # packing chunks, oldest first, raw bytes
        self._queued_bytes = 0
        self.max_pending_bytes = max_pending_bytes
        self.peak_pending_bytes = 0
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
        return self._given

    @property
    def bytes_written(self) -> int:
        return self._pos

    def add_brick(self, voxels: dict[str, np.ndarray]) -> int:
        """Encode, compress and append one brick; returns its index in the brick table."""
        return self.add_raw_brick(self.layout.encode(voxels))

    def add_raw_brick(self, raw: bytes) -> int:
        return int(self.add_raw_bricks(np.frombuffer(raw, dtype=np.uint8)[None])[0])

    def add_raw_bricks(self, raws: np.ndarray) -> np.ndarray:
        """Compress and append n raw bricks (uint8 rows of ``raw_size`` bytes); their indices.
        With workers the rows are packed on them and written later, in order: the caller must
        not change ``raws`` afterwards (a fresh array per batch)."""
        raws = np.asarray(raws)
        if raws.ndim != 2 or raws.shape[1] != self.layout.raw_size:
            raise GvError(f"brick of {raws.shape[-1] if raws.ndim else 0} bytes, layout says {self.layout.raw_size}")
        first = self._given
        self._given += len(raws)
        if self._pool is None:
            self._write_packed(_pack(raws, self.codec))
            return np.arange(first, self._given)
        for start in range(0, len(raws), CHUNK_BRICKS):
            chunk = raws[start : start + CHUNK_BRICKS]
            self._queue.append((self._pool.submit(_pack, chunk, self.codec), chunk.nbytes))
            self._queued_bytes += chunk.nbytes
        self.peak_pending_bytes = max(self.peak_pending_bytes, self._queued_bytes)
        self._drain(self.max_pending_bytes)
        return np.arange(first, self._given)

    def _drain(self, keep_bytes: int) -> None:
        """Write the packed chunks at the head of the queue: every finished one, and more,
        waiting, until at most ``keep_bytes`` of raw bricks are still queued."""
        while self._queue and (self._queue[0][0].done() or self._queued_bytes > keep_bytes):
            future, nbytes = self._queue.popleft()
            self._queued_bytes -= nbytes
            self._write_packed(future.result())

    def _write_packed(self, packed: list[tuple[bytes | memoryview, int, int]]) -> None:
        """Append packed bricks, each on a SECTION_ALIGN boundary, in one write."""
        parts: list[bytes | memoryview] = []
        pos = self._pos
        for stored, crc, codec in packed:
            self._bricks.extend((pos, len(stored), crc, codec))
            end = align(pos + len(stored), SECTION_ALIGN)
            parts += [stored, b"\0" * (end - pos - len(stored))]
            pos = end
        self._file.write(b"".join(parts))
        self._pos = pos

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
            self._drain(0)
            self._shutdown()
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
        table = np.frombuffer(self._bricks, dtype=np.uint64).reshape(-1, 4) if self._bricks else None
        bricks = np.zeros(len(self._bricks) // 4, dtype=BRICK_RECORD_DTYPE)
        bricks["node"] = NONE
        if table is not None:
            bricks["offset"] = table[:, 0]
            bricks["stored_size"] = table[:, 1]
            bricks["crc"] = table[:, 2]
            bricks["codec"] = table[:, 3]
        bricks["raw_size"] = layout.raw_size
        owners = np.nonzero(nodes["brick"] != NONE)[0]
        if np.any(nodes["brick"][owners] >= len(bricks)):
            raise GvError("a node refers to a brick that was never written")
        bricks["node"][nodes["brick"][owners]] = owners
        bricks["level"][nodes["brick"][owners]] = nodes["level"][owners]

        data_size = self._pos - DATA_ALIGN
        node_bytes = nodes.view(np.uint8).data  # no copy: the node table may be large
        brick_bytes = bricks.view(np.uint8).data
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

    def _shutdown(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._queue.clear()
        self._queued_bytes = 0

    def abort(self) -> None:
        """Drop the temporary file; the target path is left as it was."""
        self._shutdown()
        if not self._file.closed:
            self._file.close()
        self._tmp_path.unlink(missing_ok=True)
        self._done = True
