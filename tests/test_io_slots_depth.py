"""Depth slots through the pipeline: an OpenCL image behaves as a host array does, and an
EXR file plugged as ioDepth is checked before any device work."""

from __future__ import annotations

import numpy as np
import pyopencl as cl
import pytest

from gv.errors import GvInputError
from gv.pipelines import Camera, Pipeline, RenderSettings
from gv.pipelines.io_slots import Slot
from gv.pipelines.storage import CLImage, DepthFormat, ExrFile, Frame, HostArray
from gv.runtime import depth as depthconv
from gv.runtime.image_io import write_image
from gv.tools.sample import bake_sphere

W, H = 40, 30
CAMERA = Camera((0.0, 0.0, 4.0), (0.0, 0.0, 0.0), fov=40.0)
SETTINGS = RenderSettings(density_scale=15.0)


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    return bake_sphere(tmp_path_factory.mktemp("iod") / "s.gvo", depth=2, radius=0.8, shell=0.2)


def occluder() -> np.ndarray:
    """Eye depth of a tilted wall that cuts through the sphere, open (+inf) on the top rows."""
    eye = np.broadcast_to(np.linspace(3.2, 4.6, W, dtype=np.float32), (H, W)).copy()
    eye[:4] = np.inf
    return eye


class CountingArray(HostArray):
    """A host array that counts its uploads, to see whether device work began."""

    reads = 0

    def read(self, frame: Frame, channel: str, out: cl.Buffer) -> None:
        self.reads += 1
        super().read(frame, channel, out)


@pytest.mark.parametrize("convention", ["eye", "gl"])
def test_depth_image_in_and_out_match_the_host_array(sphere, convention: str) -> None:
    fmt = DepthFormat(convention, near=0.5, far=20.0)
    eye = occluder()
    stored = depthconv.from_eye(eye.astype(np.float64), convention, near=0.5, far=20.0).astype(np.float32)
    with Pipeline.open(sphere, settings=SETTINGS) as gv:
        open_view = gv.render(CAMERA, W, H)  # also warms the cache: both runs below converge alike

        renders, outputs = [], []
        for make in (lambda: HostArray(stored.copy(), depth=fmt), lambda: CLImage.new_depth(gv.ctx, W, H, fmt)):
            store = make()
            if isinstance(store, CLImage):
                cl.enqueue_copy(gv.ctx.queue, store.image, stored, origin=(0, 0), region=(W, H))
            gv.set_io(Slot.IO_DEPTH, store)  # the wall in, the rendered depth out, in one storage
            renders.append(gv.render(CAMERA, W, H))
            if isinstance(store, CLImage):
                held = np.zeros((H, W), np.float32)
                cl.enqueue_copy(gv.ctx.queue, held, store.image, origin=(0, 0), region=(W, H))
            else:
                held = store.array
            outputs.append(held)
            gv.reset_io(Slot.IO_DEPTH)
    via_array, via_image = renders
    assert np.abs(via_array.rgba - open_view.rgba).max() > 0.05  # the wall hides part of the sphere
    np.testing.assert_array_equal(via_image.rgba, via_array.rgba)
    np.testing.assert_array_equal(via_image.depth, via_array.depth)
    np.testing.assert_array_equal(outputs[1], outputs[0])
    assert not np.array_equal(outputs[0], stored)  # the output replaced the wall


@pytest.mark.parametrize("problem", ["missing", "wrong size"])
def test_io_depth_exr_is_checked_before_device_work(sphere, tmp_path, problem: str) -> None:
    path = tmp_path / "depth.exr"
    if problem == "wrong size":
        write_image(path, np.zeros((H, W + 3, 4), np.float32), np.ones((H, W + 3), np.float32))
    before = path.read_bytes() if path.exists() else None
    colour_in = CountingArray(np.zeros((H, W, 4), np.float32))
    colour_out = ExrFile(tmp_path / "colour.exr")
    with Pipeline.open(sphere, settings=SETTINGS) as gv:
        gv.set_io(Slot.I_COLOR, colour_in)  # read before depth: any upload shows up here
        gv.set_io(Slot.O_COLOR, colour_out)
        exr = ExrFile(path)
        gv.set_io(Slot.IO_DEPTH, exr)
        message = "no such file" if problem == "missing" else rf"is {W + 3}×{H}, the frame is {W}×{H}"
        with pytest.raises(GvInputError, match=message):
            exr.check("depth", W, H)
        frame = gv.renderer.frame
        with pytest.raises(GvInputError, match=message) as caught:
            gv.render(CAMERA, W, H)
        assert "\n" not in str(caught.value)
        assert colour_in.reads == 0 and gv.renderer.frame == frame
    assert not colour_out.path.exists()
    assert (path.read_bytes() if path.exists() else None) == before
