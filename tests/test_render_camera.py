"""Cameras and settings: rays, cone footprints, and refusals of bad values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gv.errors import GvInputError
from gv.runtime.camera import Camera, orbit
from gv.runtime.settings import RenderSettings


def test_perspective_rays_are_unit_and_centred() -> None:
    cam = Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), fov=60)
    o, d = cam.rays(5, 3)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0)
    assert np.allclose(d[1, 2], (0, 0, -1)) and np.allclose(o, (0, 0, 5))
    # the top row's centre sits half a pixel below the image's top edge at tan(fov/2)
    top = d[0, 2] / -d[0, 2, 2]
    assert top[1] == pytest.approx(math.tan(math.radians(30)) * (1 - 1 / 3))
    assert d[0, 0, 0] < 0 < d[0, 4, 0]  # x grows to the right


def test_orthographic_rays_are_parallel_and_span_the_height() -> None:
    cam = Camera((0.5, 0.5, 3.0), (0.5, 0.5, 0.0), ortho_height=2.0)
    o, d = cam.rays(4, 4)
    assert np.allclose(d, (0, 0, -1))
    assert o[0, 0, 1] == pytest.approx(0.5 + 1.0 - 0.25) and o[3, 0, 1] == pytest.approx(0.5 - 1.0 + 0.25)
    assert cam.cone(4) == (0.5, 0.0)


def test_cone_spread_is_one_pixel() -> None:
    cam = Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), fov=90)
    diam0, spread = cam.cone(100)
    assert diam0 == 0 and spread == pytest.approx(2.0 / 100)


def test_orbit_looks_at_the_origin() -> None:
    cam = orbit(3.0, 90.0, 0.0)
    assert np.allclose(cam.position, (3.0, 0.0, 0.0), atol=1e-12)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"position": (0, 0, 0), "target": (0, 0, 0)},
        {"position": (0, 0, 1), "target": (0, 0, 0), "up": (0, 0, 1)},
        {"position": (0, 0, 1), "target": (0, 0, 0), "fov": 180},
        {"position": (0, 0, 1), "target": (0, 0, 0), "ortho_height": -1},
        {"position": (0, float("nan"), 1), "target": (0, 0, 0)},
    ],
)
def test_bad_cameras_are_refused(kwargs) -> None:
    with pytest.raises(GvInputError):
        Camera(**kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"step_factor": 0},
        {"lod_bias": float("inf")},
        {"opacity_cutoff": 0},
        {"density_scale": -1},
        {"depth_threshold": 1},
        {"light": (0, 0, 0)},
        {"max_uploads": 0},
    ],
)
def test_bad_settings_are_refused(kwargs) -> None:
    with pytest.raises(GvInputError):
        RenderSettings(**kwargs)


def test_light_is_normalised() -> None:
    assert RenderSettings(light=(0, 3, 4)).light == pytest.approx((0, 0.6, 0.8))
