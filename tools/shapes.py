"""Base shapes of hypertextures: signed distances (negative inside) with a Lipschitz bound.

The named shapes are exact Euclidean distances (Lipschitz 1), centred at the origin, and
have an OpenCL twin in kernels/hypertexture.cl selected by ``code``. Any other shape is a
Python callable mapping points (..., 3) to distances (...), evaluated on the host; the
bake trusts the Lipschitz bound it is given (a bound that is too small makes the bake mark
nodes empty or terminal wrongly), so a non-exact SDF must say so.

dims: sphere (radius,), torus (major, minor) around the z axis, box (hx, hy, hz) half
extents, cylinder (radius, half_height) along z.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gv.errors import GvInputError

SdfFunction = Callable[[np.ndarray], np.ndarray]

# Codes shared with hypertexture.cl; CALLABLE means "distances come from a buffer".
SHAPE_CODES = {"sphere": 0, "torus": 1, "box": 2, "cylinder": 3}
CALLABLE = -1
DIM_COUNT = {"sphere": 1, "torus": 2, "box": 3, "cylinder": 2}


def _sphere(p: np.ndarray, d: tuple[float, ...]) -> np.ndarray:
    return np.linalg.norm(p, axis=-1) - d[0]


def _torus(p: np.ndarray, d: tuple[float, ...]) -> np.ndarray:
    ring = np.hypot(p[..., 0], p[..., 1]) - d[0]
    return np.hypot(ring, p[..., 2]) - d[1]


def _box(p: np.ndarray, d: tuple[float, ...]) -> np.ndarray:
    q = np.abs(p) - np.asarray(d)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    return outside + np.minimum(q.max(axis=-1), 0.0)


def _cylinder(p: np.ndarray, d: tuple[float, ...]) -> np.ndarray:
    q = np.stack([np.hypot(p[..., 0], p[..., 1]) - d[0], np.abs(p[..., 2]) - d[1]], axis=-1)
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


_FUNCTIONS = {"sphere": _sphere, "torus": _torus, "box": _box, "cylinder": _cylinder}


@dataclass(frozen=True)
class Shape:
    """A named shape (``kind`` + ``dims``) or a callable (``sdf`` + ``lipschitz`` + ``radius``)."""

    kind: str
    dims: tuple[float, ...] = ()
    sdf: SdfFunction | None = field(default=None, compare=False)
    lipschitz: float = 1.0
    radius: float = 0.0  # callable only: the shape lies inside the ball of this radius

    def __post_init__(self) -> None:
        if self.sdf is not None:
            if not (math.isfinite(self.radius) and self.radius > 0):
                raise GvInputError("a callable shape needs its bounding radius > 0")
            if not (math.isfinite(self.lipschitz) and self.lipschitz > 0):
                raise GvInputError("a callable shape needs a Lipschitz bound > 0")
            return
        if self.kind not in SHAPE_CODES:
            raise GvInputError(f"unknown shape {self.kind!r} (one of {', '.join(SHAPE_CODES)})")
        if len(self.dims) != DIM_COUNT[self.kind]:
            raise GvInputError(f"{self.kind} takes {DIM_COUNT[self.kind]} dims, got {len(self.dims)}")
        if not all(math.isfinite(d) and d > 0 for d in self.dims):
            raise GvInputError(f"{self.kind} dims must be finite and > 0, got {self.dims}")
        if self.kind == "torus" and self.dims[1] >= self.dims[0]:
            raise GvInputError(f"torus minor radius {self.dims[1]} must be below the major {self.dims[0]}")

    @classmethod
    def from_callable(cls, sdf: SdfFunction, radius: float, lipschitz: float = 1.0) -> Shape:
        return cls("callable", (), sdf, float(lipschitz), float(radius))

    @property
    def code(self) -> int:
        return CALLABLE if self.sdf is not None else SHAPE_CODES[self.kind]

    @property
    def bound_lipschitz(self) -> float:
        return self.lipschitz if self.sdf is not None else 1.0

    @property
    def bounding_radius(self) -> float:
        """Radius of a ball around the origin holding the shape."""
        if self.sdf is not None:
            return self.radius
        d = self.dims
        return {
            "sphere": lambda: d[0],
            "torus": lambda: d[0] + d[1],
            "box": lambda: math.sqrt(sum(v * v for v in d)),
            "cylinder": lambda: math.hypot(d[0], d[1]),
        }[self.kind]()

    def device_dims(self) -> np.ndarray:
        out = np.zeros(4, dtype=np.float32)
        out[: len(self.dims)] = self.dims
        return out

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance at world points (..., 3), float64."""
        p = np.asarray(points, dtype=np.float64)
        if self.sdf is not None:
            d = np.asarray(self.sdf(p), dtype=np.float64)
            if d.shape != p.shape[:-1]:
                raise GvInputError(f"the shape callable returned shape {d.shape}, expected {p.shape[:-1]}")
            if not np.all(np.isfinite(d)):
                raise GvInputError("the shape callable returned non-finite distances")
            return d
        return _FUNCTIONS[self.kind](p, self.dims)
