"""I/O slots: the seed's reset semantics, and every storage kind through the device."""

from __future__ import annotations

import numpy as np
import pyopencl as cl
import pytest

from gv.errors import GvDeviceError, GvInputError
from gv.pipelines.io_slots import Slot, SlotTable
from gv.pipelines.storage import (
    CLBuffer,
    CLImage,
    DepthFormat,
    ExrFile,
    Frame,
    GLTexture,
    HostArray,
    Storage,
    create_image,
)
from gv.runtime import depth

W, H = 24, 16


class Probe(Storage):
    """A storage that records plug/unplug calls, to check the table's bookkeeping."""

    def __init__(self, name: str, log: list) -> None:
        super().__init__()
        self.name, self.log = name, log

    def plug(self, slot: Slot) -> None:
        super().plug(slot)
        self.log.append(("plug", self.name, slot))

    def unplug(self, slot: Slot) -> None:
        super().unplug(slot)
        self.log.append(("unplug", self.name, slot))


def test_reset_input_keeps_io_storage_as_output() -> None:
    log: list = []
    table = SlotTable()
    a = Probe("a", log)
    table.set(Slot.IO_COLOR, a)
    table.reset(Slot.I_COLOR)
    assert table[Slot.IO_COLOR] is None and table[Slot.O_COLOR] is a
    assert a.slots == {Slot.O_COLOR}
    assert table.source("color") is None and table.target("color") is a


def test_reset_output_keeps_io_storage_as_input() -> None:
    table = SlotTable()
    a = Probe("a", [])
    table.set(Slot.IO_DEPTH, a)
    table.reset(Slot.O_DEPTH)
    assert table[Slot.I_DEPTH] is a and a.slots == {Slot.I_DEPTH}


def test_reset_io_unplugs_input_and_output_of_the_channel_only() -> None:
    table = SlotTable()
    i, o, d = Probe("i", []), Probe("o", []), Probe("d", [])
    table.set(Slot.I_COLOR, i)
    table.set(Slot.O_COLOR, o)
    table.set(Slot.IO_DEPTH, d)
    table.reset(Slot.IO_COLOR)
    assert table[Slot.I_COLOR] is None and table[Slot.O_COLOR] is None
    assert not i.slots and not o.slots
    assert table[Slot.IO_DEPTH] is d  # the other channel is untouched


def test_plugging_an_input_over_an_io_storage() -> None:
    table = SlotTable()
    io, new = Probe("io", []), Probe("new", [])
    table.set(Slot.IO_COLOR, io)
    table.set(Slot.I_COLOR, new)  # resets iColor first: io stays as the output
    assert table.source("color") is new and table.target("color") is io
    table.set(Slot.IO_COLOR, new)  # an io plug replaces both sides
    assert table.source("color") is new and table.target("color") is new
    assert io.slots == set()


@pytest.fixture
def frame(ctx) -> Frame:
    cam_dirs = np.stack(np.meshgrid(np.linspace(-0.5, 0.5, W), np.linspace(-0.3, 0.3, H)), -1)
    dirs = np.concatenate([cam_dirs, -np.ones((H, W, 1))], axis=-1)
    factor = depth.ray_factor(dirs).astype(np.float32)
    buf = cl.Buffer(ctx.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=factor)
    return Frame(ctx, W, H, buf)


def frame_colour() -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.random((H, W, 4), dtype=np.float32)


def to_host(frame: Frame, buf: cl.Buffer, channel: str) -> np.ndarray:
    out = np.zeros((H, W, 4) if channel == "color" else (H, W), np.float32)
    cl.enqueue_copy(frame.ctx.queue, out, buf)
    return out


def from_host(frame: Frame, array: np.ndarray) -> cl.Buffer:
    return cl.Buffer(frame.ctx.context, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR, hostbuf=array)


@pytest.mark.parametrize("order", ["RGBA", "BGRA"])
@pytest.mark.parametrize("dtype", [np.float32, np.uint8])
def test_host_array_colour_round_trip(frame: Frame, order: str, dtype) -> None:
    colour = frame_colour()
    out = np.zeros((H, W, 4), dtype)
    HostArray(out, order).write(frame, "color", from_host(frame, colour))
    expect = colour[..., [2, 1, 0, 3]] if order == "BGRA" else colour
    if dtype == np.uint8:
        np.testing.assert_array_equal(out, np.rint(expect * 255).astype(np.uint8))
    else:
        np.testing.assert_array_equal(out, expect)
    back = frame.buffer("color")
    HostArray(out, order).read(frame, "color", back)
    np.testing.assert_allclose(to_host(frame, back, "color"), colour, atol=0.5 / 255 if dtype == np.uint8 else 0)


@pytest.mark.parametrize("convention", depth.CONVENTIONS)
def test_depth_conventions_through_storages(frame: Frame, convention: str) -> None:
    fmt = DepthFormat(convention, near=0.1, far=100.0)
    eye = np.geomspace(0.2, 90.0, W * H).reshape(H, W).astype(np.float32)
    eye[0, 0] = np.inf  # nothing there
    stored = np.zeros((H, W), np.float32)
    HostArray(stored, depth=fmt).write(frame, "depth", from_host(frame, eye))
    assert stored[0, 0] == {"gl": 1.0, "reversed": 0.0}.get(convention, np.inf)
    back = frame.buffer("depth")
    HostArray(stored, depth=fmt).read(frame, "depth", back)
    got = to_host(frame, back, "depth")
    assert np.isposinf(got[0, 0])
    # float32 storage: GL/reversed depth resolve d to 2⁻²⁴·d/n (tests/test_depth.py), ≤ 1e-4 here
    np.testing.assert_allclose(got[1:], eye[1:], rtol=1e-4 if convention in ("gl", "reversed") else 1e-6)


def test_cl_buffer_and_image(frame: Frame, ctx) -> None:
    colour = frame_colour()
    buf = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, W * H * 4)
    store = CLBuffer(buf, dtype="uint8", order="BGRA")
    store.write(frame, "color", from_host(frame, colour))
    host = np.zeros((H, W, 4), np.uint8)
    cl.enqueue_copy(ctx.queue, host, buf)
    np.testing.assert_array_equal(host, np.rint(colour[..., [2, 1, 0, 3]] * 255).astype(np.uint8))

    fmt = cl.ImageFormat(cl.channel_order.RGBA, cl.channel_type.FLOAT)
    image = cl.create_image(ctx.context, cl.mem_flags.READ_WRITE, fmt, shape=(W, H))
    CLImage(image).write(frame, "color", from_host(frame, colour))
    back = frame.buffer("color")
    CLImage(image).read(frame, "color", back)
    np.testing.assert_array_equal(to_host(frame, back, "color"), colour)


def test_exr_file_holds_colour_and_depth(frame: Frame, tmp_path) -> None:
    colour, eye = frame_colour(), np.full((H, W), 3.5, np.float32)
    exr = ExrFile(tmp_path / "f.exr")
    exr.write(frame, "color", from_host(frame, colour))
    exr.write(frame, "depth", from_host(frame, eye))
    back_c, back_d = frame.buffer("color"), frame.buffer("depth")
    reader = ExrFile(tmp_path / "f.exr")
    reader.read(frame, "color", back_c)
    reader.read(frame, "depth", back_d)
    np.testing.assert_array_equal(to_host(frame, back_c, "color"), colour)
    np.testing.assert_array_equal(to_host(frame, back_d, "depth"), eye)


@pytest.fixture(scope="module")
def gl():
    """A headless context on Mesa's EGL, as in test_opengl.py: a machine without one fails.
    moderngl is imported here so that the file's other tests run where it is not installed."""
    try:
        import moderngl

        context = moderngl.create_standalone_context(backend="egl")
    except Exception as exc:
        pytest.fail(
            "no headless OpenGL context through EGL (scripts/setup-env.sh installs Mesa's EGL: "
            f"libegl1, libegl-mesa0, libgl1-mesa-dri): {exc}"
        )
    yield context
    context.release()


def test_gl_textures(frame: Frame, gl) -> None:
    tex = gl.texture((W, H), 4, dtype="f1")
    colour = frame_colour()
    GLTexture(tex).write(frame, "color", from_host(frame, colour))
    raw = np.frombuffer(tex.read(), np.uint8).reshape(H, W, 4)
    np.testing.assert_array_equal(raw[::-1], np.rint(colour * 255).astype(np.uint8))  # GL rows go up
    dtex = gl.depth_texture((W, H))
    eye = np.full((H, W), 7.0, np.float32)
    GLTexture(dtex, depth=DepthFormat("gl", 0.5, 50.0)).write(frame, "depth", from_host(frame, eye))
    back = frame.buffer("depth")
    GLTexture(dtex, depth=DepthFormat("gl", 0.5, 50.0)).read(frame, "depth", back)
    np.testing.assert_allclose(to_host(frame, back, "depth"), 7.0, rtol=1e-4)  # a 24-bit depth texture


@pytest.mark.parametrize("dtype", ["f1", "f4"])
def test_gl_texture_bgra(frame: Frame, gl, dtype: str) -> None:
    colour = frame_colour()
    tex = gl.texture((W, H), 4, dtype=dtype)
    GLTexture(tex, order="BGRA").write(frame, "color", from_host(frame, colour))
    host_dtype = np.uint8 if dtype == "f1" else np.float32
    raw = np.frombuffer(tex.read(), host_dtype).reshape(H, W, 4)[::-1]
    swapped = colour[..., [2, 1, 0, 3]]
    if dtype == "f1":
        np.testing.assert_array_equal(raw, np.rint(swapped * 255).astype(np.uint8))
    else:
        np.testing.assert_array_equal(raw, swapped)
    back = frame.buffer("color")
    GLTexture(tex, order="BGRA").read(frame, "color", back)
    np.testing.assert_allclose(to_host(frame, back, "color"), colour, atol=0.5 / 255 if dtype == "f1" else 0)


def image_pixels(ctx, image: cl.Image, dtype, channels: int) -> np.ndarray:
    host = np.zeros((H, W, channels) if channels > 1 else (H, W), dtype)
    cl.enqueue_copy(ctx.queue, host, image, origin=(0, 0), region=(W, H))
    return host


@pytest.mark.parametrize("order", ["RGBA", "BGRA"])
@pytest.mark.parametrize("channel_type", ["FLOAT", "UNORM_INT8"])
def test_cl_image_colour_orders(frame: Frame, ctx, order: str, channel_type: str) -> None:
    colour = frame_colour()
    fmt = cl.ImageFormat(cl.channel_order.RGBA, getattr(cl.channel_type, channel_type))
    image = create_image(ctx, W, H, fmt)
    CLImage(image, order=order).write(frame, "color", from_host(frame, colour))
    expect = colour[..., [2, 1, 0, 3]] if order == "BGRA" else colour
    if channel_type == "FLOAT":
        np.testing.assert_array_equal(image_pixels(ctx, image, np.float32, 4), expect)
    else:
        got = image_pixels(ctx, image, np.uint8, 4).astype(int)
        assert np.abs(got - np.rint(expect * 255)).max() <= 1  # the device's own unorm rounding
    back = frame.buffer("color")
    CLImage(image, order=order).read(frame, "color", back)
    np.testing.assert_allclose(to_host(frame, back, "color"), colour, atol=0 if channel_type == "FLOAT" else 1 / 255)


def test_depth_round_trip_matches_the_host_array(frame: Frame, ctx) -> None:
    """Depth through a float32 CL buffer and a float CL image holds what a host array holds,
    in the storage's convention, and reads back to the eye depth it came from."""
    fmt = DepthFormat("gl", near=0.1, far=100.0)
    eye = np.geomspace(0.2, 90.0, W * H).reshape(H, W).astype(np.float32)
    eye[0, 0] = np.inf
    expect = np.zeros((H, W), np.float32)
    HostArray(expect, depth=fmt).write(frame, "depth", from_host(frame, eye))
    buffer = CLBuffer(cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, W * H * 4), depth=fmt)
    image = CLImage.new_depth(ctx, W, H, depth=fmt)
    for store in (buffer, image):
        store.write(frame, "depth", from_host(frame, eye))
    held = np.zeros((H, W), np.float32)
    cl.enqueue_copy(ctx.queue, held, buffer.buffer)
    np.testing.assert_array_equal(held, expect)
    np.testing.assert_array_equal(image_pixels(ctx, image.image, np.float32, 1), expect)
    for store in (buffer, image):
        back = frame.buffer("depth")
        store.read(frame, "depth", back)
        got = to_host(frame, back, "depth")
        assert np.isposinf(got[0, 0])
        np.testing.assert_allclose(got[1:], eye[1:], rtol=1e-4)  # GL depth in float32, as above


def test_image_formats_are_checked(frame: Frame, ctx) -> None:
    rgba = create_image(ctx, W, H, cl.ImageFormat(cl.channel_order.RGBA, cl.channel_type.FLOAT))
    with pytest.raises(GvInputError, match="depth image holds one float channel"):
        CLImage(rgba).read(frame, "depth", frame.buffer("depth"))
    with pytest.raises(GvInputError, match="colour image needs four channels"):
        CLImage.new_depth(ctx, W, H).write(frame, "color", frame.buffer("color"))
    with pytest.raises(GvInputError, match="depth image is"):
        CLImage.new_depth(ctx, W + 1, H).read(frame, "depth", frame.buffer("depth"))
    # three float channels: no 2D image format a device has to offer (OpenCL 1.2 §5.3.2.1)
    supported = cl.get_supported_image_formats(ctx.context, cl.mem_flags.READ_WRITE, cl.mem_object_type.IMAGE2D)
    rgb = cl.ImageFormat(cl.channel_order.RGB, cl.channel_type.FLOAT)
    if any((f.channel_order, f.channel_data_type) == (rgb.channel_order, rgb.channel_data_type) for f in supported):
        pytest.skip("this device offers RGB float images")
    with pytest.raises(GvDeviceError, match="no read-write 2D image of format RGB/FLOAT"):
        create_image(ctx, W, H, rgb)


def test_wrong_sizes_and_types_are_refused_before_device_work(frame: Frame, ctx) -> None:
    with pytest.raises(GvInputError, match="shape"):
        HostArray(np.zeros((H, W + 1, 4), np.float32)).read(frame, "color", frame.buffer("color"))
    with pytest.raises(GvInputError, match="dtype"):
        HostArray(np.zeros((H, W), np.int32)).read(frame, "depth", frame.buffer("depth"))
    with pytest.raises(GvInputError, match="bytes"):
        CLBuffer(cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, 64)).read(frame, "depth", frame.buffer("depth"))
    with pytest.raises(GvInputError, match="no such file"):
        ExrFile("/nonexistent.exr").read(frame, "color", frame.buffer("color"))
    out = ExrFile("/nonexistent/out.exr")
    out.plug(Slot.O_COLOR)
    with pytest.raises(GvInputError, match="no such directory"):
        out.check("color", W, H)
    with pytest.raises(GvInputError, match="pixel order"):
        HostArray(np.zeros((H, W, 4), np.float32), order="ARGB")
    with pytest.raises(GvInputError, match="near"):
        DepthFormat("gl", near=0.0, far=1.0)
