"""A soft analytic sphere baked through the builder: the smallest real ``.gvo`` producer.

Used by ``gv-bake sample`` and by the format tests. Density is 1 inside radius r − w/2,
0 outside r + w/2 and linear in between; nodes whose cube lies wholly inside or outside
that shell become terminal or empty (the distance to the centre is 1-Lipschitz, so the
cube's centre distance ± half its diagonal bounds it).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from gv.errors import GvInputError
from gv.format.builder import OctreeBuilder
from gv.format.channels import COLOR, DENSITY, BrickLayout
from gv.format.layout import MAX_DEPTH
from gv.version import __version__


def sphere_density(points: np.ndarray, radius: float, shell: float) -> np.ndarray:
    r = np.linalg.norm(points, axis=-1)
    return np.clip((radius + shell / 2 - r) / shell, 0.0, 1.0)


def bake_sphere(
    path: str | os.PathLike[str],
    *,
    depth: int = 3,
    brick_res: int = 8,
    radius: float = 0.8,
    shell: float = 0.1,
    codec: str = "zstd",
    scale: float = 1.0,
) -> Path:
    """Bake a sphere centred in the cube [-1, 1]³ (times ``scale``) down to ``depth``; returns the path.

    ``scale`` multiplies every length (cube, radius, shell): the same object, bigger.
    """
    if not 0 <= depth <= MAX_DEPTH:
        raise GvInputError(f"depth {depth} is not in 0..{MAX_DEPTH}")
    if not (0 < radius < 1 and 0 < shell < radius):
        raise GvInputError(f"need 0 < shell < radius < 1 (radius {radius}, shell {shell})")
    layout = BrickLayout(brick_res, 1, (DENSITY, COLOR))
    if not (math.isfinite(scale) and scale > 0):
        raise GvInputError(f"scale must be finite and > 0, not {scale}")
    with OctreeBuilder(path, layout, origin=(-scale, -scale, -scale), size=2.0 * scale, codec=codec) as b:
        frontier = [b.root]
        while frontier:
            next_frontier = []
            for node in frontier:
                lo, edge = b.node_box(node)
                lo, edge = lo / scale, edge / scale  # decide in the unit sphere's space
                centre = np.linalg.norm(lo + edge / 2)
                half_diag = edge * math.sqrt(3) / 2
                if centre - half_diag > radius + shell / 2:
                    b.set_empty(node)
                elif centre + half_diag < radius - shell / 2:
                    b.set_terminal(node, {"density": 1.0, "color": (1.0, 0.6, 0.2, 1.0)})
                else:
                    pts = b.voxel_centers(node) / scale
                    d = sphere_density(pts, radius, shell)
                    colour = np.zeros(d.shape + (4,), dtype=np.float32)
                    colour[..., 0], colour[..., 1], colour[..., 2], colour[..., 3] = (
                        1.0,
                        0.6,
                        0.2,
                        1.0,
                    )
                    b.set_brick(node, {"density": d, "color": colour})
                    if b.level(node) < depth:
                        next_frontier.extend(b.subdivide(node))
            frontier = next_frontier
        prov = {
            "tool": "gv-bake sample",
            "version": __version__,
            "parameters": {
                "depth": depth,
                "brick_res": brick_res,
                "scale": scale,
                "radius": radius,
                "shell": shell,
            },
        }
        return b.finish(prov)
