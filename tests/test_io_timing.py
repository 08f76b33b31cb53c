"""The io.cl conversions of the I/O slots are named and timed like every other kernel launch."""

from __future__ import annotations

import time

import numpy as np
import pyopencl as cl
import pytest

from gv.pipelines import Camera, Pipeline
from gv.pipelines.io_slots import Slot
from gv.pipelines.storage import Frame, HostArray, create_image
from gv.tools.sample import bake_sphere

W, H = 24, 16


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    return bake_sphere(tmp_path_factory.mktemp("iot") / "s.gvo", depth=2)


def test_pipeline_stats_hold_the_slot_conversions(sphere) -> None:
    cam = Camera((0.0, 0.0, 4.0), (0.0, 0.0, 0.0))
    started = time.perf_counter()
    with Pipeline.open(sphere) as gv:
        gv.set_io(Slot.I_COLOR, HostArray(np.full((H, W, 4), 0.25, np.float32)))
        gv.set_io(Slot.I_DEPTH, HostArray(np.full((H, W), np.inf, np.float32)))
        gv.set_io(Slot.O_COLOR, HostArray(np.zeros((H, W, 4), np.uint8)))
        gv.set_io(Slot.O_DEPTH, HostArray(np.zeros((H, W), np.float32)))
        image = gv.render(cam, W, H, frames=2)
    wall = time.perf_counter() - started
    kernels = image.stats.kernels
    for name in ("color_in_f32", "depth_in", "color_out_u8", "depth_out", "render"):
        assert name in kernels, f"{name} missing from {sorted(kernels)}"
        launches, seconds = kernels[name]
        # profiled device time in seconds, inside the call's wall time (not ns, not a stale sum)
        assert launches > 0 and 0.0 < seconds < wall
    assert kernels["color_out_u8"][0] == kernels["depth_out"][0] == 1  # written once per render call
    # the depths turned between eye depth and the rays' distance on the device, once each way
    assert kernels["ray_from_eye"][0] == kernels["eye_from_ray"][0] == 1


def test_every_io_kernel_is_timed_by_name(ctx) -> None:
    """All eight io.cl kernels, each launched once through a storage, each counted once."""
    started = time.perf_counter()
    mf = cl.mem_flags
    frame = Frame(
        ctx, W, H, cl.Buffer(ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ones(W * H, np.float32))
    )
    colour, depth = frame.buffer("color"), frame.buffer("depth")
    HostArray(np.full((H, W, 4), 0.5, np.float32)).read(frame, "color", colour)
    HostArray(np.full((H, W, 4), 128, np.uint8)).read(frame, "color", colour)
    HostArray(np.full((H, W), 2.0, np.float32)).read(frame, "depth", depth)
    HostArray(np.zeros((H, W, 4), np.float32)).write(frame, "color", colour)
    HostArray(np.zeros((H, W, 4), np.uint8)).write(frame, "color", colour)
    HostArray(np.zeros((H, W), np.float32)).write(frame, "depth", depth)
    names = {"color_in_f32", "color_in_u8", "depth_in", "color_out_f32", "color_out_u8", "depth_out"}
    if ctx.supports_images:
        from gv.pipelines.storage import CLImage

        image = CLImage(create_image(ctx, W, H, cl.ImageFormat(cl.channel_order.RGBA, cl.channel_type.FLOAT)))
        image.write(frame, "color", colour)
        image.read(frame, "color", colour)
        names |= {"color_in_image", "color_out_image"}
    report = frame.timer.report()
    wall = time.perf_counter() - started
    assert {name for name, _, _ in report} == names
    assert all(launches == 1 and 0.0 < seconds < wall for _, launches, seconds in report)
    assert len(names) == 8 or not ctx.supports_images


@pytest.mark.parametrize("ortho", [None, 2.0], ids=["perspective", "orthographic"])
def test_the_ray_factors_made_on_the_device_are_the_hosts(ctx, ortho) -> None:
    """The slots' eye depth / ray distance factors (kernels/io.cl ray_factor) against the host's
    camera rays, within float32 rounding."""
    from gv.pipelines.pipeline import _frame
    from gv.runtime.camera import eye_depth_per_distance

    cam = Camera((0.3, 1.0, 4.0), (0.0, 0.2, 0.0), fov=70.0, ortho_height=ortho)
    frame = _frame(ctx, cam, 37, 23)
    got = np.zeros(37 * 23, np.float32)
    cl.enqueue_copy(ctx.queue, got, frame.ray_factor)
    want = 1.0 / eye_depth_per_distance(cam, 37, 23).ravel()
    np.testing.assert_allclose(got, want, rtol=2e-6)
    assert ortho is not None or want.max() > 1.2  # the corners' rays are far off the axis
