"""Storages that plug into the I/O slots: host arrays, OpenCL buffers and images, EXR files
and OpenGL textures.

The renderer's frame lives on the device as float4 premultiplied RGBA and float linear eye
depth (+inf: nothing), row 0 at the top. A storage moves its data into that frame
(``read``, for input slots) or out of it (``write``, for output slots), converting pixel
order (RGBA/BGRA), type (float32 or unorm8) and depth convention (gv.runtime.depth) on the
device. Sizes and types are checked before any device work. A new kind of storage
implements ``read``/``write`` and inherits ``plug``/``unplug``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyopencl as cl

from gv.cl.device import GvContext
from gv.cl.programs import build
from gv.cl.timing import KernelTimer
from gv.errors import GvDeviceError, GvInputError
from gv.pipelines.io_slots import Slot
from gv.runtime.depth import CONVENTIONS, check_near_far

DEPTH_CODES = {name: code for code, name in enumerate(CONVENTIONS)}  # same order as kernels/depth.h


@dataclass(frozen=True)
class DepthFormat:
    """How a depth storage encodes depth (see gv.runtime.depth)."""

    convention: str = "eye"
    near: float = 0.1
    far: float = 1000.0

    def __post_init__(self) -> None:
        if self.convention not in CONVENTIONS:
            raise GvInputError(f"unknown depth convention {self.convention!r}; use one of {', '.join(CONVENTIONS)}")
        if self.convention in ("gl", "reversed"):
            check_near_far(self.near, self.far, self.convention)


@dataclass
class Frame:
    """The renderer's side of a transfer: device buffers and what is needed to convert."""

    ctx: GvContext
    width: int
    height: int
    ray_factor: cl.Buffer  # float per pixel: ‖v_e‖/|v_e3| of the camera ray
    # the io.cl conversions, by kernel name: a frame's own timer, as the renderer resets its
    # timer when a frame starts (after the inputs were converted)
    timer: KernelTimer = field(init=False)

    def __post_init__(self) -> None:
        self.timer = KernelTimer(self.ctx.queue)

    @property
    def pixels(self) -> int:
        return self.width * self.height

    def buffer(self, channel: str) -> cl.Buffer:
        size = self.pixels * (16 if channel == "color" else 4)
        return cl.Buffer(self.ctx.context, cl.mem_flags.READ_WRITE, size)


class Storage:
    """Base of every storage: remembers which slots it is plugged into."""

    kind = "storage"

    def __init__(self, order: str = "RGBA", depth: DepthFormat | None = None) -> None:
        if order not in ("RGBA", "BGRA"):
            raise GvInputError(f"pixel order must be RGBA or BGRA, not {order!r}")
        self.order = order
        self.depth = depth or DepthFormat()
        self.slots: set[Slot] = set()

    def plug(self, slot: Slot) -> None:
        self.slots.add(slot)

    def unplug(self, slot: Slot) -> None:
        self.slots.discard(slot)

    def check(self, channel: str, width: int, height: int) -> None:
        """Raise GvInputError if this storage cannot hold a width × height ``channel``."""

    def read(self, frame: Frame, channel: str, out: cl.Buffer) -> None:
        raise GvInputError(f"a {self.kind} cannot be read from")

    def write(self, frame: Frame, channel: str, src: cl.Buffer) -> None:
        raise GvInputError(f"a {self.kind} cannot be written to")

    # -- device conversions shared by the storages -----------------------------------------------
    def _program(self, frame: Frame) -> cl.Program:
        return build(frame.ctx, "io.cl")

    def _bgra(self) -> np.int32:
        return np.int32(self.order == "BGRA")

    def _depth_args(self) -> tuple:
        d = self.depth
        return (np.int32(DEPTH_CODES[d.convention]), np.float32(d.near), np.float32(d.far))

    def _launch(self, frame: Frame, name: str, size: tuple[int, ...], *args) -> None:
        """Run io.cl's kernel ``name``, timed under that name on the frame's timer."""
        frame.timer.launch(name, cl.Kernel(self._program(frame), name), size, None, *args)

    def _convert_in(self, frame: Frame, channel: str, staged: cl.Buffer, out: cl.Buffer, u8: bool) -> None:
        if channel == "color":
            self._launch(frame, "color_in_u8" if u8 else "color_in_f32", (frame.pixels,), staged, out, self._bgra())
        else:
            self._launch(frame, "depth_in", (frame.pixels,), staged, out, *self._depth_args(), frame.ray_factor)

    def _convert_out(self, frame: Frame, channel: str, src: cl.Buffer, staged: cl.Buffer, u8: bool) -> None:
        if channel == "color":
            self._launch(frame, "color_out_u8" if u8 else "color_out_f32", (frame.pixels,), src, staged, self._bgra())
        else:
            self._launch(frame, "depth_out", (frame.pixels,), src, staged, *self._depth_args(), frame.ray_factor)


def _expected_shape(channel: str, width: int, height: int) -> tuple[int, ...]:
    return (height, width, 4) if channel == "color" else (height, width)


class HostArray(Storage):
    """A NumPy array: colour (H, W, 4) float32 or uint8; depth (H, W) float32/float64."""

    kind = "host array"

    def __init__(self, array: np.ndarray, order: str = "RGBA", depth: DepthFormat | None = None) -> None:
        super().__init__(order, depth)
        if not isinstance(array, np.ndarray):
            raise GvInputError(f"a host array storage needs a numpy array, not {type(array).__name__}")
        self.array = array

    def check(self, channel: str, width: int, height: int) -> None:
        want = _expected_shape(channel, width, height)
        if self.array.shape != want:
            raise GvInputError(f"{channel} array has shape {self.array.shape}, the frame needs {want}")
        ok = (np.float32, np.uint8) if channel == "color" else (np.float32, np.float64)
        if self.array.dtype not in ok:
            raise GvInputError(
                f"{channel} array has dtype {self.array.dtype}, expected one of {[np.dtype(t).name for t in ok]}"
            )

    def read(self, frame: Frame, channel: str, out: cl.Buffer) -> None:
        self.check(channel, frame.width, frame.height)
        u8 = self.array.dtype == np.uint8
        host = np.ascontiguousarray(self.array if channel == "color" else self.array.astype(np.float32))
        staged = cl.Buffer(frame.ctx.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=host)
        self._convert_in(frame, channel, staged, out, u8)

    def write(self, frame: Frame, channel: str, src: cl.Buffer) -> None:
        self.check(channel, frame.width, frame.height)
        if not self.array.flags.writeable:
            raise GvInputError(f"the {channel} output array is read-only")
        u8 = self.array.dtype == np.uint8
        staged_dtype = np.uint8 if u8 else np.float32
        host = np.zeros(self.array.shape, dtype=staged_dtype)
        staged = cl.Buffer(frame.ctx.context, cl.mem_flags.WRITE_ONLY, host.nbytes)
        self._convert_out(frame, channel, src, staged, u8)
        cl.enqueue_copy(frame.ctx.queue, host, staged)
        self.array[...] = host


class CLBuffer(Storage):
    """An OpenCL buffer on the renderer's context: float32 RGBA/BGRA, unorm8, or float depth."""

    kind = "OpenCL buffer"

    def __init__(
        self, buffer: cl.Buffer, dtype: str = "float32", order: str = "RGBA", depth: DepthFormat | None = None
    ):
        super().__init__(order, depth)
        if dtype not in ("float32", "uint8"):
            raise GvInputError(f"buffer element type must be float32 or uint8, not {dtype!r}")
        self.buffer = buffer
        self.dtype = dtype

    def check(self, channel: str, width: int, height: int) -> None:
        per_pixel = (16 if self.dtype == "float32" else 4) if channel == "color" else 4
        if channel == "depth" and self.dtype != "float32":
            raise GvInputError("a depth buffer holds float32 values")
        need = width * height * per_pixel
        if self.buffer.size != need:
            raise GvInputError(f"{channel} buffer is {self.buffer.size} bytes, the frame needs {need}")

    def read(self, frame: Frame, channel: str, out: cl.Buffer) -> None:
        self.check(channel, frame.width, frame.height)
        self._convert_in(frame, channel, self.buffer, out, self.dtype == "uint8")

    def write(self, frame: Frame, channel: str, src: cl.Buffer) -> None:
        self.check(channel, frame.width, frame.height)
        self._convert_out(frame, channel, src, self.buffer, self.dtype == "uint8")


# four-channel orders the image kernels read as (r, g, b, a); 0x10B7 is CL_ARGB, unnamed in pyopencl
COLOUR_IMAGE_ORDERS = {cl.channel_order.RGBA, cl.channel_order.BGRA, cl.channel_order.ABGR, 0x10B7}
# channel types read_imagef/write_imagef are defined for (integer types need read_imagei/ui)
COLOUR_IMAGE_TYPES = {
    cl.channel_type.UNORM_INT8,
    cl.channel_type.UNORM_INT16,
    cl.channel_type.SNORM_INT8,
    cl.channel_type.SNORM_INT16,
    cl.channel_type.HALF_FLOAT,
    cl.channel_type.FLOAT,
}
# one float per pixel, row after row: the layout of a float depth buffer, so the image is
# copied to and from such a buffer on the device and converted by the buffers' kernels
DEPTH_IMAGE_FORMAT = cl.ImageFormat(cl.channel_order.R, cl.channel_type.FLOAT)


def _format_name(fmt: cl.ImageFormat) -> str:
    def name(enum: type, value: int) -> str:
        try:
            return enum.to_string(value)  # type: ignore[attr-defined]
        except ValueError:
            return hex(value)

    return f"{name(cl.channel_order, fmt.channel_order)}/{name(cl.channel_type, fmt.channel_data_type)}"


def create_image(ctx: GvContext, width: int, height: int, fmt: cl.ImageFormat) -> cl.Image:
    """A read-write 2D image of ``fmt``; a clear error where the device cannot make one."""
    if not ctx.supports_images:
        raise GvDeviceError(f"{ctx.info.name} has no image support; use a buffer, array or file storage")
    flags = cl.mem_flags.READ_WRITE
    formats = cl.get_supported_image_formats(ctx.context, flags, cl.mem_object_type.IMAGE2D)
    if (fmt.channel_order, fmt.channel_data_type) not in {(f.channel_order, f.channel_data_type) for f in formats}:
        raise GvDeviceError(f"{ctx.info.name} has no read-write 2D image of format {_format_name(fmt)}")
    return cl.create_image(ctx.context, flags, fmt, shape=(width, height))


class CLImage(Storage):
    """A 2D OpenCL image on the renderer's context.

    Colour: any four-channel order and a type the device reads as float (unorm, snorm, half,
    float); ``order`` swaps red and blue on top of the image's own channel order. Depth: one
    float channel (R/FLOAT, as made by :meth:`new_depth`) in the convention of ``depth``.
    """

    kind = "OpenCL image"

    def __init__(self, image: cl.Image, order: str = "RGBA", depth: DepthFormat | None = None) -> None:
        super().__init__(order, depth)
        self.image = image

    @classmethod
    def new_depth(cls, ctx: GvContext, width: int, height: int, depth: DepthFormat | None = None) -> CLImage:
        """A storage on a new width × height depth image, checked against the device's formats."""
        return cls(create_image(ctx, width, height, DEPTH_IMAGE_FORMAT), depth=depth)

    def check(self, channel: str, width: int, height: int) -> None:
        what = "colour" if channel == "color" else "depth"
        w, h = self.image.get_image_info(cl.image_info.WIDTH), self.image.get_image_info(cl.image_info.HEIGHT)
        if (w, h) != (width, height):
            raise GvInputError(f"{what} image is {w}×{h}, the frame is {width}×{height}")
        fmt = self.image.format
        if channel == "depth":
            want = DEPTH_IMAGE_FORMAT
            if (fmt.channel_order, fmt.channel_data_type) != (want.channel_order, want.channel_data_type):
                raise GvInputError(f"a depth image holds one float channel (R/FLOAT), not {_format_name(fmt)}")
        elif fmt.channel_order not in COLOUR_IMAGE_ORDERS or fmt.channel_data_type not in COLOUR_IMAGE_TYPES:
            raise GvInputError(
                f"a colour image needs four channels of a unorm, snorm, half or float type, not {_format_name(fmt)}"
            )

    def read(self, frame: Frame, channel: str, out: cl.Buffer) -> None:
        self.check(channel, frame.width, frame.height)
        q, region = frame.ctx.queue, (frame.width, frame.height)
        if channel == "depth":
            staged = frame.buffer("depth")
            # image-buffer copies take a buffer offset (pyopencl's stubs omit it)
            cl.enqueue_copy(q, staged, self.image, offset=0, origin=(0, 0), region=region)  # type: ignore[call-overload]
            self._convert_in(frame, channel, staged, out, u8=False)
            return
        self._launch(frame, "color_in_image", region, self.image, out, np.int32(frame.width), self._bgra())

    def write(self, frame: Frame, channel: str, src: cl.Buffer) -> None:
        self.check(channel, frame.width, frame.height)
        q, region = frame.ctx.queue, (frame.width, frame.height)
        if channel == "depth":
            staged = frame.buffer("depth")
            self._convert_out(frame, channel, src, staged, u8=False)
            cl.enqueue_copy(q, self.image, staged, offset=0, origin=(0, 0), region=region)  # type: ignore[call-overload]
            return
        self._launch(frame, "color_out_image", region, src, self.image, np.int32(frame.width), self._bgra())


class ExrFile(Storage):
    """An OpenEXR file: colour in R,G,B,A and depth in Z (float), written atomically."""

    kind = "EXR file"

    def __init__(self, path: str | os.PathLike[str], depth: DepthFormat | None = None) -> None:
        super().__init__("RGBA", depth or DepthFormat("exr"))
        self.path = Path(path)
        self._written: dict[str, np.ndarray] = {}  # channels written since plugged

    def plug(self, slot: Slot) -> None:
        super().plug(slot)
        self._written.clear()

    def _load(self, channel: str, width: int, height: int) -> np.ndarray:
        import OpenImageIO as oiio

        if not self.path.is_file():
            raise GvInputError(f"{self.path}: no such file")
        buf = oiio.ImageBuf(str(self.path))
        if buf.has_error:
            raise GvInputError(f"{self.path}: {buf.geterror().strip()}")
        spec = buf.spec()
        if (spec.width, spec.height) != (width, height):
            raise GvInputError(f"{self.path} is {spec.width}×{spec.height}, the frame is {width}×{height}")
        names = list(spec.channelnames)
        wanted = ["R", "G", "B", "A"] if channel == "color" else ["Z"]
        missing = [n for n in wanted if n not in names]
        if missing:
            raise GvInputError(f"{self.path} has channels {names}, missing {missing}")
        pixels = np.asarray(buf.get_pixels(oiio.FLOAT)).reshape(height, width, len(names))
        picked = pixels[..., [names.index(n) for n in wanted]]
        return np.ascontiguousarray(picked if channel == "color" else picked[..., 0], dtype=np.float32)

    def check(self, channel: str, width: int, height: int) -> None:
        # every slot that reads this channel (iColor/ioColor, iDepth/ioDepth) needs the file
        # now: read() comes after other storages have already been uploaded
        if any(slot.is_input and slot.channel == channel for slot in self.slots):
            self._load(channel, width, height)
        if any(slot.is_output for slot in self.slots) and not self.path.parent.is_dir():
            raise GvInputError(f"{self.path}: no such directory {self.path.parent}")

    def read(self, frame: Frame, channel: str, out: cl.Buffer) -> None:
        HostArray(self._load(channel, frame.width, frame.height), depth=self.depth).read(frame, channel, out)

    def write(self, frame: Frame, channel: str, src: cl.Buffer) -> None:
        from gv.runtime.image_io import write_image

        host = np.zeros(_expected_shape(channel, frame.width, frame.height), dtype=np.float32)
        HostArray(host, depth=self.depth).write(frame, channel, src)
        self._written[channel] = host
        # colour and depth arrive one after the other: each write holds both, so the file
        # always has R,G,B,A and, once written, Z
        rgba = self._written.get("color", np.zeros((frame.height, frame.width, 4), np.float32))
        write_image(self.path, rgba, self._written.get("depth"))


class GLTexture(Storage):
    """A moderngl texture (RGBA8 or RGBA32F colour, or a depth texture holding GL window depth).

    Neither PoCL nor NVIDIA's OpenCL offers GL sharing here, so transfers go through host
    copies. OpenGL's row 0 is the bottom of the image: rows are flipped on the way.
    """

    kind = "OpenGL texture"

    def __init__(self, texture, order: str = "RGBA", depth: DepthFormat | None = None) -> None:
        super().__init__(order, depth or DepthFormat("gl"))
        self.texture = texture

    def _is_depth(self) -> bool:
        return bool(getattr(self.texture, "depth", False))

    def check(self, channel: str, width: int, height: int) -> None:
        if tuple(self.texture.size) != (width, height):
            raise GvInputError(
                f"{channel} texture is {self.texture.size[0]}×{self.texture.size[1]}, the frame is {width}×{height}"
            )
        if channel == "depth" and not self._is_depth():
            raise GvInputError("the depth slot needs a depth texture")
        if channel == "color" and (
            self._is_depth() or self.texture.components != 4 or self.texture.dtype not in ("f1", "f4")
        ):
            raise GvInputError("the colour slot needs an RGBA texture of dtype f1 or f4")

    def _host(self, channel: str, width: int, height: int) -> np.ndarray:
        if channel == "depth":
            return np.frombuffer(self.texture.read(), dtype=np.float32).reshape(height, width)
        dtype = np.uint8 if self.texture.dtype == "f1" else np.float32
        return np.frombuffer(self.texture.read(), dtype=dtype).reshape(height, width, 4)

    def read(self, frame: Frame, channel: str, out: cl.Buffer) -> None:
        self.check(channel, frame.width, frame.height)
        host = np.ascontiguousarray(self._host(channel, frame.width, frame.height)[::-1])
        HostArray(host, self.order, self.depth).read(frame, channel, out)

    def write(self, frame: Frame, channel: str, src: cl.Buffer) -> None:
        self.check(channel, frame.width, frame.height)
        if channel == "depth":
            host = np.zeros((frame.height, frame.width), np.float32)
        else:
            host = np.zeros((frame.height, frame.width, 4), np.uint8 if self.texture.dtype == "f1" else np.float32)
        HostArray(host, self.order, self.depth).write(frame, channel, src)
        self.texture.write(np.ascontiguousarray(host[::-1]).tobytes())
