"""docs/FILESPEC.md and gv/format/layout.py describe the same bytes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from gv.format import layout

SPEC = Path(__file__).resolve().parent.parent / "docs" / "FILESPEC.md"


def spec_table(heading: str) -> list[tuple[str, int, int]]:
    """(field, offset, size) rows of the table that follows ``heading`` in FILESPEC.md."""
    text = SPEC.read_text(encoding="utf-8")
    start = text.index(heading)
    rows = []
    for line in text[start:].splitlines()[1:]:
        if rows and not line.startswith("|"):
            break
        m = re.match(r"\|\s*(\d+)\s*\|\s*(\d+)\s*\|[^|]*\|\s*(\w+)\s*\|", line)
        if m:
            rows.append((m.group(3), int(m.group(1)), int(m.group(2))))
    return rows


def dtype_rows(dtype: np.dtype) -> list[tuple[str, int, int]]:
    return [(name, dtype.fields[name][1], dtype.fields[name][0].itemsize) for name in dtype.names]


@pytest.mark.parametrize(
    "heading, dtype",
    [
        ("## Header (512 bytes", layout.HEADER_DTYPE),
        ("### Channel descriptor", layout.CHANNEL_DTYPE),
        ("## Brick table", layout.BRICK_RECORD_DTYPE),
    ],
)
def test_spec_tables_match_dtypes(heading: str, dtype: np.dtype) -> None:
    assert spec_table(heading) == dtype_rows(dtype)


def test_node_record_matches_spec_for_each_component_count() -> None:
    fixed = spec_table("## Node table")
    assert [r[0] for r in fixed] == ["kind", "level", "reserved", "child", "brick"]
    for c in (1, 3, 5, 16):
        dt = layout.node_record_dtype(c)
        assert dt.itemsize == 12 + 12 * c
        assert [dt.fields[n][1] for n in ("value", "min", "max")] == [12, 12 + 4 * c, 12 + 8 * c]
        assert dtype_rows(dt)[:5] == fixed


def test_magic_and_sizes() -> None:
    assert layout.MAGIC == bytes.fromhex("8947564f0d0a1a0a")
    assert layout.HEADER_DTYPE.itemsize == 512
    assert layout.DATA_ALIGN % layout.SECTION_ALIGN == 0
