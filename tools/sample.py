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

COLOUR = (1.0, 0.6, 0.2, 1.0)
BATCH = 2048  # nodes decided together: their voxel positions take 24 kB each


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
        core = {"density": 1.0, "color": COLOUR}
        frontier = np.array([b.root])
        while len(frontier):
            next_frontier = []
            for nodes in np.array_split(frontier, -(-len(frontier) // BATCH)):
                lo, edge = b.node_boxes(nodes)
                lo, edge = lo / scale, edge / scale  # decide in the unit sphere's space
                centre = np.linalg.norm(lo + edge[:, None] / 2, axis=1)
                half_diag = edge * math.sqrt(3) / 2
                empty = centre - half_diag > radius + shell / 2
                core_nodes = ~empty & (centre + half_diag < radius - shell / 2)
                shell_nodes = nodes[~empty & ~core_nodes]
                b.set_empties(nodes[empty])
                b.set_terminals(nodes[core_nodes], core)
                d = sphere_density(b.voxel_centers_many(shell_nodes) / scale, radius, shell)
                colour = np.broadcast_to(np.asarray(COLOUR, dtype=np.float32), d.shape + (4,))
                b.set_bricks(shell_nodes, {"density": d, "color": colour})
                if len(shell_nodes) and b.level(int(shell_nodes[0])) < depth:
                    next_frontier.append(b.subdivide_many(shell_nodes).reshape(-1))
            frontier = np.concatenate(next_frontier) if next_frontier else np.zeros(0, dtype=np.int64)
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
