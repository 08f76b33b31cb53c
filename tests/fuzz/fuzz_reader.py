"""The reader's fuzz target: any bytes handed to the reader, the table checks, ``info`` and
``verify`` end in a GvoFormatError or a result, never another exception, a hang or a
memory blow-up (atheris: coverage-guided libFuzzer over gv's Python code).

    python tests/fuzz/fuzz_reader.py CORPUS_DIR [libFuzzer options: -runs=N -seed=S ...]

Inputs whose last byte is odd have every checksum recomputed before they are read (header,
tables, each brick in range), so that mutations get past the CRCs into the checks behind
them; the others are read as they are. tests/test_hardening_fuzz.py runs it on a seed
corpus of real files for a fixed number of inputs.
"""

from __future__ import annotations

import json
import os
import struct
import sys
import tempfile
import zlib

import atheris
from atheris.import_hook import HookManager

# Edge coverage only: atheris 3.0's comparison tracing keeps references to the NumPy objects
# it compares (about 5 KB an input here), which would read as the reader's memory growing.
# Recomputed checksums (below) do what comparison hints would: get mutations past the CRCs.
with HookManager({"gv"}, set(), enable_loader_override=True, trace_dataflow=False):
    from gv.errors import GvoFormatError
    from gv.format.layout import BRICK_RECORD_DTYPE, HEADER_DTYPE, HEADER_SIZE, field_offset
    from gv.format.verify import open_checked, verify
    from gv.tools.cli_inspect import file_summary

BRICKS_READ = 64  # bricks decoded per input besides verify's pass

TABLES = ("node_table", "brick_table", "provenance")


def _u64(data: bytearray, at: int) -> int:
    return int(struct.unpack_from("<Q", data, at)[0])


def _put_crc(data: bytearray, at: int, start: int, end: int) -> None:
    struct.pack_into("<I", data, at, zlib.crc32(bytes(data[start:end])) & 0xFFFFFFFF)


def fix_checksums(raw: bytes) -> bytes:
    """``raw`` with every checksum whose bytes lie in the file recomputed."""
    data = bytearray(raw)
    if len(data) < HEADER_SIZE:
        return raw
    spans = {}
    for name in TABLES:
        off = _u64(data, field_offset(HEADER_DTYPE, f"{name}_offset"))
        size = _u64(data, field_offset(HEADER_DTYPE, f"{name}_size"))
        if off + size <= len(data):
            spans[name] = (off, size)
    if "brick_table" in spans:
        off, size = spans["brick_table"]
        rec = BRICK_RECORD_DTYPE.itemsize
        for r in range(off, off + min(size, 4096 * rec) - rec + 1, rec):
            start = _u64(data, r)
            stored = int(struct.unpack_from("<I", data, r + 8)[0])
            if start + stored <= len(data):
                _put_crc(data, r + field_offset(BRICK_RECORD_DTYPE, "crc"), start, start + stored)
    for name, (off, size) in spans.items():
        _put_crc(data, field_offset(HEADER_DTYPE, f"{name}_crc"), off, off + size)
    _put_crc(data, HEADER_SIZE - 4, 0, HEADER_SIZE - 4)
    return bytes(data)


_fd, _PATH = tempfile.mkstemp(suffix=".gvo")
os.close(_fd)


def test_one_input(raw: bytes) -> None:
    data = fix_checksums(raw) if raw and raw[-1] & 1 else raw
    with open(_PATH, "wb") as out:
        out.write(data)
    try:
        with open_checked(_PATH) as f:
            json.dumps(file_summary(f))
            for b in range(min(len(f.bricks), BRICKS_READ)):
                f.read_brick(b)
    except GvoFormatError:
        pass
    try:
        report = verify(_PATH)
        report.summary()
    except GvoFormatError:
        pass


def main() -> None:
    atheris.Setup(sys.argv, test_one_input)
    try:
        atheris.Fuzz()
    finally:
        os.unlink(_PATH)


if __name__ == "__main__":
    main()
