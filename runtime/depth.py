"""Depth conventions, and conversions between them (host side, float64).

Every convention is converted through **linear eye depth** d: the distance from the camera
plane along the view axis, positive in front of the camera (d = −z_e in OpenGL eye space,
which looks down −z).

| convention   | what a pixel holds                                       | "no occluder"     |
|--------------|----------------------------------------------------------|-------------------|
| ``gl``       | OpenGL window depth Z in [0, 1], glDepthRange(0, 1)      | Z ≥ 1 (cleared 1) |
| ``reversed`` | reversed-Z in [0, 1]: near → 1, far → 0 (far may be ∞)   | Z ≤ 0 (cleared 0) |
| ``eye``      | linear eye depth d (world units)                         | ≤ 0, +∞           |
| ``ray``      | distance along the pixel's ray (Embree's t), in units of the ray direction's length | ≤ 0, +∞ |
| ``exr``      | EXR ``Z``: camera-space z as positive distance (= d)     | ≤ 0, +∞           |

NaN and ±∞ mean "no occluder" in every convention as well. Linear buffers are often cleared
to 0 rather than +∞, and nothing at or behind the camera plane can hide the volume: hence ≤ 0.
In ``gl`` Z = 0, and in ``reversed`` Z = 1, is a surface *at* the near plane (d = n): it hides
all of the volume beyond the near plane. to_eye therefore returns d > 0 or +∞, never 0 or NaN,
and from_eye maps +∞ back to the cleared value. The device path ends in the same rule:
kernels/depth.h converts, and the render kernel reads a ray limit that is NaN, +∞ or ≤ 0 as
no occluder.

OpenGL (seed §2.1): with C = (f+n)/(n−f), D = 2fn/(n−f), z_e = D/(2Z − 1 + C). Written that way
2Z − 1 + C cancels catastrophically near Z = 1; the same quantity rearranged is
d = f·n / (n + (1 − Z)·(f − n)), whose terms are all positive and where 1 − Z is exact for
Z ≥ ½, so it keeps full relative precision even at near/far ratios of 1e-7. Reversed-Z uses
Z_r = 1 − Z: d = f·n / (n + Z_r·(f − n)), and d = n / Z_r when f = ∞.

Along a ray (seed §2.2): t_e = d·‖v_e‖/|v_e3| for an eye-space direction v_e, and in model space
t_m = z_e·‖v_m‖/|v_e3|.
"""

from __future__ import annotations

import math

import numpy as np

from gv.errors import GvInputError

CONVENTIONS = ("gl", "reversed", "eye", "ray", "exr")


def check_near_far(near: float, far: float, convention: str = "gl") -> None:
    """Refuse near ≤ 0, far ≤ near, non-finite near (far may be ∞ for reversed-Z only)."""
    if not (math.isfinite(near) and near > 0):
        raise GvInputError(f"near plane must be finite and > 0, not {near}")
    if math.isnan(far) or far <= near:
        raise GvInputError(f"far plane must be > near ({near}), not {far}")
    if math.isinf(far) and convention != "reversed":
        raise GvInputError("an infinite far plane is only meaningful with reversed-Z")


def _no_occluder(x: np.ndarray) -> np.ndarray:
    return ~np.isfinite(x)


def eye_from_gl(z: np.ndarray, near: float, far: float) -> np.ndarray:
    check_near_far(near, far, "gl")
    z = np.asarray(z, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = far * near / (near + (1.0 - z) * (far - near))
    return np.where(_no_occluder(z) | (z >= 1.0), np.inf, d)


def gl_from_eye(d: np.ndarray, near: float, far: float) -> np.ndarray:
    check_near_far(near, far, "gl")
    d = np.asarray(d, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = 1.0 - near * (far - d) / (d * (far - near))
    return np.where(_no_occluder(d) | (d >= far), 1.0, np.clip(z, 0.0, 1.0))


def eye_from_reversed(z: np.ndarray, near: float, far: float) -> np.ndarray:
    check_near_far(near, far, "reversed")
    z = np.asarray(z, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = near / z if math.isinf(far) else far * near / (near + z * (far - near))
    return np.where(_no_occluder(z) | (z <= 0.0), np.inf, d)


def reversed_from_eye(d: np.ndarray, near: float, far: float) -> np.ndarray:
    check_near_far(near, far, "reversed")
    d = np.asarray(d, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = near / d if math.isinf(far) else near * (far - d) / (d * (far - near))
    return np.where(_no_occluder(d) | (d >= far), 0.0, np.clip(z, 0.0, 1.0))


def ray_factor(dirs_eye: np.ndarray) -> np.ndarray:
    """‖v_e‖ / |v_e3| per pixel: world distance along the ray per unit of eye depth.

    ``dirs_eye`` (..., 3) are the pixels' ray directions in eye space (camera looks down −z),
    of any length. t_world = d · ‖v_e‖/|v_e3|.
    """
    v = np.asarray(dirs_eye, dtype=np.float64)
    return np.linalg.norm(v, axis=-1) / np.abs(v[..., 2])


def to_eye(
    values: np.ndarray,
    convention: str,
    *,
    near: float | None = None,
    far: float | None = None,
    dirs_eye: np.ndarray | None = None,
) -> np.ndarray:
    """Any convention → linear eye depth (float64): d > 0, or +∞ where there is no occluder
    (NaN, ±∞; ≤ 0 in a linear convention; the cleared value of ``gl`` and ``reversed``).

    ``ray``: ``dirs_eye`` are the directions the t values were measured along (Embree's
    ``ray.dir``, expressed in eye space): t·‖dir‖ is the world distance.
    """
    values = np.asarray(values, dtype=np.float64)
    if convention in ("gl", "reversed"):
        if near is None or far is None:
            raise GvInputError(f"depth convention {convention!r} needs near and far")
        return (eye_from_gl if convention == "gl" else eye_from_reversed)(values, near, far)
    if convention in ("eye", "exr"):
        return np.where(_no_occluder(values) | (values <= 0), np.inf, values)
    if convention == "ray":
        if dirs_eye is None:
            raise GvInputError("depth convention 'ray' needs the ray directions")
        v = np.asarray(dirs_eye, dtype=np.float64)
        world = values * np.linalg.norm(v, axis=-1)
        return np.where(_no_occluder(values) | (values <= 0), np.inf, world / ray_factor(v))
    raise GvInputError(f"unknown depth convention {convention!r}; use one of {', '.join(CONVENTIONS)}")


def from_eye(
    d: np.ndarray,
    convention: str,
    *,
    near: float | None = None,
    far: float | None = None,
    dirs_eye: np.ndarray | None = None,
) -> np.ndarray:
    """Linear eye depth → any convention (the inverse of :func:`to_eye`).

    Non-finite d gives the convention's cleared value. The renderer's depth is ≥ 0: d = 0 (a
    volume opaque at the camera) becomes the near plane in ``gl`` and ``reversed``, which is
    as near as those can store, and stays 0 in the linear ones, as in kernels/depth.h.
    """
    d = np.asarray(d, dtype=np.float64)
    if convention in ("gl", "reversed"):
        if near is None or far is None:
            raise GvInputError(f"depth convention {convention!r} needs near and far")
        return (gl_from_eye if convention == "gl" else reversed_from_eye)(d, near, far)
    if convention in ("eye", "exr"):
        return np.where(np.isfinite(d), d, np.inf)
    if convention == "ray":
        if dirs_eye is None:
            raise GvInputError("depth convention 'ray' needs the ray directions")
        v = np.asarray(dirs_eye, dtype=np.float64)
        return np.where(np.isfinite(d), d * ray_factor(v) / np.linalg.norm(v, axis=-1), np.inf)
    raise GvInputError(f"unknown depth convention {convention!r}; use one of {', '.join(CONVENTIONS)}")


def model_ray_limit(eye_depth: np.ndarray, dirs_model: np.ndarray, dirs_eye: np.ndarray) -> np.ndarray:
    """Seed §2.2: t_m = d·‖v_m‖/|v_e3| — where a model-space ray meets the occluder.

    ``dirs_model`` is the same vector as ``dirs_eye`` mapped to model space by the inverse
    model-view matrix, so ‖v_m‖/‖v_e‖ = 1/s for an instance scaled by s. t_m is the distance
    from the camera to the occluder along the *normalised* model-space ray, in model units.
    """
    vm = np.linalg.norm(np.asarray(dirs_model, dtype=np.float64), axis=-1)
    ve3 = np.abs(np.asarray(dirs_eye, dtype=np.float64)[..., 2])
    return np.asarray(eye_depth, dtype=np.float64) * vm / ve3
