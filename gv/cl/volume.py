"""The ``gv_volume`` struct: a file's geometry as kernels see it."""

from __future__ import annotations

import numpy as np

from gv.cl.structs import DeviceStruct

VOLUME_DTYPE = np.dtype(
    [
        ("origin", np.float32, (4,)),
        ("size", np.float32),
        ("brick_res", np.uint32),
        ("border", np.uint32),
        ("max_depth", np.uint32),
        ("occupied_lo", np.float32, (4,)),
        ("occupied_hi", np.float32, (4,)),
        ("occupied_sphere", np.float32, (4,)),
    ],
    align=True,
)
VOLUME = DeviceStruct("gv_volume", "gv_common.h", VOLUME_DTYPE)


def volume_record(
    origin: tuple[float, float, float],
    size: float,
    brick_res: int,
    border: int,
    max_depth: int,
    occupied: tuple[np.ndarray, np.ndarray, float] | None = None,
) -> np.ndarray:
    """``occupied``: (lo, hi, radius) of the non-empty nodes in the unit cube, as
    gv.format.occupancy.occupied_bounds gives (default: all of it)."""
    rec = np.zeros((), dtype=VOLUME_DTYPE)
    lo, hi, radius = occupied if occupied is not None else (np.zeros(3), np.ones(3), 0.5 * 3**0.5)
    rec["occupied_lo"] = (*lo, 0.0)
    rec["occupied_hi"] = (*hi, 0.0)
    # rounded up: the float32 sphere must still hold what it bounds
    rec["occupied_sphere"] = (
        *(0.5 * (np.asarray(lo) + np.asarray(hi))),
        np.nextafter(np.float32(radius), np.float32(np.inf)),
    )
    rec["origin"] = (*origin, 0.0)
    rec["size"] = size
    rec["brick_res"] = brick_res
    rec["border"] = border
    rec["max_depth"] = max_depth
    return rec
