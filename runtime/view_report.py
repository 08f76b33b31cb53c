"""What one view made the runtime load: bytes read against the file, bricks resident against
the file's, and the resident bricks per level (a distant view holds only coarse ones).

Read by ``gv-render``'s stats table and by the trade-off sweep (pipelines/tradeoff.py)."""

from __future__ import annotations

import numpy as np


def _per_level(levels: np.ndarray) -> dict[int, int]:
    return {int(lv): int(c) for lv, c in zip(*np.unique(levels, return_counts=True), strict=True)}


def view_report(renderer, history) -> dict:
    """The report of the frames ``history`` (their FrameStats) rendered by ``renderer``; the
    resident bricks are those of its cache now."""
    gvo, owner = renderer.gvo, renderer.cache.slot_owner
    levels = gvo.nodes["level"][owner[owner >= 0]].astype(int)
    return {
        "bytes_read": sum(h.bytes_read for h in history),
        "file_bytes": gvo.file_size,
        "bricks_resident": int(len(levels)),
        "bricks_in_file": len(gvo.bricks),
        "resident_per_level": _per_level(levels),
        "bricks_in_file_per_level": _per_level(gvo.bricks["level"]),
        "deepest_level_resident": int(levels.max()) if len(levels) else -1,
    }


def view_rows(report: dict) -> list[tuple[str, str]]:
    """(name, value) rows of a stats table: every count against the file's."""

    def of(part: int, whole: int) -> str:
        return f"{part:,} of {whole:,} in the file ({100 * part / whole if whole else 0.0:.2f}%)"

    resident, in_file = report["resident_per_level"], report["bricks_in_file_per_level"]
    per_level = ", ".join(f"{lv}: {resident.get(lv, 0)}/{n}" for lv, n in sorted(in_file.items()))
    return [
        ("bytes read", of(report["bytes_read"], report["file_bytes"])),
        ("bricks resident", of(report["bricks_resident"], report["bricks_in_file"])),
        ("resident per level", per_level or "no bricks in the file"),
        ("deepest level resident", f"{d}" if (d := report["deepest_level_resident"]) >= 0 else "none"),
    ]
