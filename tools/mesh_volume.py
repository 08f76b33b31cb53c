"""Integral of ``density`` over a ``.gvo`` file's finest data: a baked solid's volume.

Each leaf of the tree counts once: a terminal node as value·edge³, a brick without
children as the sum of its interior voxels times the voxel volume; empty nodes add
nothing. With the mesh transfer (a ramp one voxel wide centred on the surface) this is
the enclosed volume up to O(h²).
"""

from __future__ import annotations

import os

from gv.format.layout import BRICK, NONE, TERMINAL
from gv.format.reader import GvoFile


def integrated_density(path: str | os.PathLike[str], level: int | None = None) -> float:
    """Σ density·dV over the leaves; with ``level``, over the nodes of that level instead
    (terminal nodes above it count whole, bricks below it are ignored)."""
    total = 0.0
    with GvoFile(path) as f:
        sl = f.layout.component_slices()["density"]
        b, r = f.layout.border, f.layout.brick_res
        for n in f.nodes:
            d = int(n["level"])
            edge = f.size / (1 << d)
            if level is not None and d > level:
                continue
            if n["kind"] == TERMINAL:
                total += float(n["value"][sl][0]) * edge**3
            elif n["kind"] == BRICK and (n["child"] == NONE or d == level):
                dens = f.read_brick(int(n["brick"]))["density"][b : b + r, b : b + r, b : b + r, 0]
                total += float(dens.sum(dtype="float64")) * (edge / r) ** 3
    return total
