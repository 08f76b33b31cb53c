"""The pipeline with its I/O slots: depth in stops the rays, colour in is composited under,
outputs land in the plugged storages in their own conventions."""

from __future__ import annotations

import numpy as np
import pytest

from gv.errors import GvInputError
from gv.pipelines import Camera, Pipeline, RenderSettings
from gv.pipelines.io_slots import Slot
from gv.pipelines.storage import DepthFormat, HostArray
from gv.runtime import depth as depthconv
from gv.runtime.triangles import TriangleMesh, TriangleScene
from gv.tools.sample import bake_sphere

W, H = 40, 30


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    return bake_sphere(tmp_path_factory.mktemp("pio") / "s.gvo", depth=2, radius=0.8, shell=0.2)


def test_slots_match_the_direct_arguments(sphere) -> None:
    cam = Camera((0.0, 0.0, 4.0), (0.0, 0.0, 0.0), fov=40.0)
    plane = TriangleMesh(
        np.array([[-3, -3, 0.0], [3, -3, 0.0], [-3, 3, 0.0], [3, 3, 0.0]]), np.array([[0, 1, 2], [1, 3, 2]])
    )
    tri = TriangleScene([plane]).render(cam, W, H)
    settings = RenderSettings(density_scale=15.0)
    gl_depth = depthconv.from_eye(tri.eye_depth.astype(np.float64), "gl", near=0.5, far=20.0).astype(np.float32)
    out_colour = np.zeros((H, W, 4), np.uint8)
    out_depth = np.zeros((H, W), np.float32)
    with Pipeline.open(sphere, settings=settings) as gv:
        direct = gv.render(cam, W, H)  # no slots: warms the cache
        direct = gv.renderer.render(cam, W, H, settings, depth_limit=tri.ray_distance, color_in=tri.rgba)
        gv.set_io(Slot.I_DEPTH, HostArray(gl_depth, depth=DepthFormat("gl", 0.5, 20.0)))
        gv.set_io(Slot.I_COLOR, HostArray(tri.rgba))
        gv.set_io(Slot.O_COLOR, HostArray(out_colour, order="BGRA"))
        gv.set_io(Slot.O_DEPTH, HostArray(out_depth, depth=DepthFormat("eye")))
        via = gv.render(cam, W, H, frames=1)
    np.testing.assert_allclose(via.rgba, direct.rgba, atol=2e-4)  # GL depth in float32: ~1e-6 relative
    expect = np.rint(np.clip(direct.rgba[..., [2, 1, 0, 3]], 0, 1) * 255)
    assert np.abs(out_colour.astype(int) - expect).max() <= 1
    eye = np.where(np.isfinite(direct.depth), direct.depth * (cam.rays(W, H)[1] @ np.array([0, 0, -1.0])), np.inf)
    np.testing.assert_allclose(out_depth, eye, rtol=1e-4)


def test_io_slot_reset_keeps_the_other_direction(sphere) -> None:
    cam = Camera((0.0, 0.0, 4.0), (0.0, 0.0, 0.0))
    buffer = np.zeros((H, W, 4), np.float32)
    with Pipeline.open(sphere) as gv:
        gv.set_io(Slot.IO_COLOR, HostArray(buffer))
        gv.reset_io(Slot.I_COLOR)  # output only now: the buffer is overwritten, not read
        buffer[...] = 0.5
        gv.render(cam, W, H)
    assert buffer[0, 0, 3] == 0.0  # nothing there: the 0.5 it held was not composited under


def test_wrong_sized_storage_is_refused_before_rendering(sphere) -> None:
    cam = Camera((0.0, 0.0, 4.0), (0.0, 0.0, 0.0))
    with Pipeline.open(sphere) as gv:
        gv.set_io(Slot.I_DEPTH, HostArray(np.zeros((H, W + 1), np.float32)))
        frame = gv.renderer.frame
        with pytest.raises(GvInputError, match="shape"):
            gv.render(cam, W, H)
        assert gv.renderer.frame == frame
