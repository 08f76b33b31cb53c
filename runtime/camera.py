"""Pinhole and orthographic cameras, and the cone each pixel traces.

Pixel (x, y) has its centre at ((x + ½)/W·2 − 1, 1 − (y + ½)/H·2) on the image plane, row 0
at the top. A perspective camera's plane is at distance 1 with half-height tan(fov/2); an
orthographic camera's image is ``height`` model units tall. The cone's diameter at distance
t is ``diam0 + spread·t``: one pixel's footprint (perspective: 2·tan(fov/2)/H per unit
distance, on the optical axis; orthographic: height/H at every distance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gv.errors import GvInputError

Vec3 = tuple[float, float, float]


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not (math.isfinite(n) and n > 0):
        raise GvInputError(f"camera: {what} is zero or not finite")
    return v / n


@dataclass(frozen=True)
class Camera:
    position: Vec3
    target: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 40.0  # vertical field of view in degrees (perspective)
    ortho_height: float | None = None  # set: orthographic, image this many units tall

    def __post_init__(self) -> None:
        vals = (*self.position, *self.target, *self.up, self.fov)
        if not all(math.isfinite(float(v)) for v in vals):
            raise GvInputError("camera: position, target, up and fov must be finite")
        if self.ortho_height is None and not 0.0 < self.fov < 180.0:
            raise GvInputError(f"camera: fov {self.fov} is not in (0, 180) degrees")
        if self.ortho_height is not None and not (math.isfinite(self.ortho_height) and self.ortho_height > 0):
            raise GvInputError(f"camera: orthographic height {self.ortho_height} must be positive")
        self.basis(1, 1)  # refuses position == target and up parallel to the view

    @property
    def orthographic(self) -> bool:
        return self.ortho_height is not None

    def basis(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position, forward, right, up): right/up span the image plane from its centre to its edges."""
        pos = np.asarray(self.position, dtype=np.float64)
        fwd = _unit(np.asarray(self.target, dtype=np.float64) - pos, "target - position")
        right = np.cross(fwd, np.asarray(self.up, dtype=np.float64))
        right = _unit(right, "up × view direction (up parallel to the view?)")
        up = np.cross(right, fwd)
        half_h = self.ortho_height / 2 if self.ortho_height is not None else math.tan(math.radians(self.fov) / 2)
        aspect = width / height
        return pos, fwd, right * half_h * aspect, up * half_h

    def cone(self, height: int) -> tuple[float, float]:
        """(diameter at distance 0, growth per unit distance) of one pixel's cone."""
        if self.ortho_height is not None:
            return self.ortho_height / height, 0.0
        return 0.0, 2.0 * math.tan(math.radians(self.fov) / 2) / height

    def rays(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """(origins, unit directions), each (height, width, 3) float64, as the kernel builds them."""
        pos, fwd, right, up = self.basis(width, height)
        px = (np.arange(width) + 0.5) / width * 2 - 1
        py = 1 - (np.arange(height) + 0.5) / height * 2
        plane = px[None, :, None] * right + py[:, None, None] * up
        if self.ortho_height is not None:
            return pos + plane, np.broadcast_to(fwd, plane.shape).copy()
        d = fwd + plane
        return np.broadcast_to(pos, plane.shape).copy(), d / np.linalg.norm(d, axis=-1, keepdims=True)


def eye_depth_per_distance(camera: Camera, width: int, height: int) -> np.ndarray:
    """(H, W) cos of each pixel's unit ray to the view axis: eye depth = ray distance × this.

    Converts the renderer's depth (distance along unit rays) to and from the linear eye depth
    of the depth conventions (gv.runtime.depth); 1 everywhere for an orthographic camera.
    """
    _, dirs = camera.rays(width, height)
    _, forward, _, _ = camera.basis(width, height)
    return np.asarray(dirs @ forward, dtype=np.float64)


def orbit(distance: float, azimuth: float = 30.0, elevation: float = 20.0, *, fov: float = 40.0) -> Camera:
    """A camera on a sphere around the origin looking at it (angles in degrees)."""
    az, el = math.radians(azimuth), math.radians(elevation)
    pos = (
        distance * math.cos(el) * math.sin(az),
        distance * math.sin(el),
        distance * math.cos(el) * math.cos(az),
    )
    return Camera(pos, (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), fov)
