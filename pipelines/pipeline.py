"""The pipeline: one object that owns the device, the cache, the producer and the renderer.

    from gv.pipelines import Pipeline, orbit

    with Pipeline.open("torus.gvo") as gv:
        gv.render(orbit(3.0), 512, 512).save("torus.png")

Units and conventions: positions are in the model space of the ``.gvo`` file (the units of
its ``origin``/``size``); cameras look from ``position`` to ``target`` with a vertical field of
view in degrees; images are premultiplied linear RGBA float32 (H, W, 4), row 0 at the top;
depth is the distance along each pixel's unit ray (model units) where the accumulated
opacity first reached ``RenderSettings.depth_threshold``, +inf where it never did.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyopencl as cl

from gv.cl.device import GvContext, get_context
from gv.cl.programs import build
from gv.errors import GvInputError
from gv.pipelines.io_slots import Slot, SlotTable
from gv.pipelines.storage import Frame, Storage
from gv.runtime.camera import Camera, eye_depth_per_distance
from gv.runtime.image_io import write_image
from gv.runtime.presets import pool_for, settings_for
from gv.runtime.renderer import FrameStats, Renderer
from gv.runtime.settings import RenderSettings


def _frame(ctx: GvContext, camera: Camera, width: int, height: int) -> Frame:
    """The slots' side of a frame, its rays' factors (eye depth to ray distance) made on the device."""
    factor = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, 4 * width * height)
    frame = Frame(ctx, width, height, factor)
    _, _, right, up = camera.basis(width, height)
    lengths = (0.0, 0.0) if camera.orthographic else (float(np.linalg.norm(right)), float(np.linalg.norm(up)))
    k = cl.Kernel(build(ctx, "io.cl"), "ray_factor")
    frame.timer.launch("ray_factor", k, (width, height), None, factor, np.int32(width), np.int32(height),
                       *(np.float32(v) for v in lengths))  # fmt: skip
    return frame


def _convert_depth(frame: Frame, kernel: str, src: cl.Buffer) -> cl.Buffer:
    """Eye depth into the renderer's (the distance along each unit ray), "ray_from_eye", or
    back, "eye_from_ray": a new frame buffer, by a kernel of kernels/io.cl."""
    out = frame.buffer("depth")
    k = cl.Kernel(build(frame.ctx, "io.cl"), kernel)
    frame.timer.launch(kernel, k, (frame.pixels,), None, src, out, frame.ray_factor)
    return out


@dataclass
class Image:
    """A rendered frame: ``rgba`` (H, W, 4) premultiplied linear, ``depth`` (H, W) ray distance."""

    rgba: np.ndarray
    depth: np.ndarray
    stats: FrameStats
    history: list[FrameStats] = field(default_factory=list)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write with OpenImageIO: ``.exr`` gets R,G,B,A,Z (float), ``.png`` 8-bit sRGB straight alpha."""
        path = Path(path)
        if path.parent and not path.parent.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
        return write_image(path, self.rgba, self.depth if path.suffix.lower() == ".exr" else None)

    @property
    def converged(self) -> bool:
        """True when the last frame asked for no brick: the image is final at this view."""
        return self.stats.converged

    @property
    def settled(self) -> bool:
        """True when the pool took nothing more: the image is the finest the pool holds for this
        view (full detail where also ``converged``; else ``stats.complete_level`` says how deep)."""
        return self.stats.settled


class Pipeline:
    """Cache + producer + renderer for one ``.gvo`` file on one OpenCL device.

    ``device``: as ``--device`` (``pocl``, ``nvidia``, ``P:D`` ...; default ``$GV_DEVICE`` or PoCL).
    ``cache_mb``: device memory for bricks, in MB. ``filter``: ``"hw"`` samples bricks through a
    3D image with the device's trilinear filter (fast on GPUs; 8-bit weights on NVIDIA), ``"sw"``
    interpolates in software (exact; the quicker on CPUs), ``"auto"`` (default) picks hw on GPUs
    and sw on CPUs. ``settings``: the default RenderSettings. ``preset``: a named preset
    (gv.runtime.presets: fast, balanced, accurate) for both, ``filter`` and ``settings``
    given explicitly overriding it (``settings`` whole; ``preset("fast").settings(...)``
    overrides single fields).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        device: str | GvContext | None = None,
        cache_mb: float = 256.0,
        filter: str | None = None,
        settings: RenderSettings | None = None,
        preset: str | None = None,
    ) -> None:
        pool = pool_for(preset, filter=filter)  # before the device: a bad name costs nothing
        default_settings = settings or settings_for(preset)
        self.ctx = device if isinstance(device, GvContext) else get_context(device)
        self.renderer = Renderer(self.ctx, path, cache_mb=cache_mb, **pool)
        self.settings = default_settings
        self.slots = SlotTable()
        self._instances: list = []  # added with add_instance; empty: one identity instance
        self._gl = None  # the OpenGL compositor, made on the first draw

    # -- I/O slots (seed §6) ---------------------------------------------------------------
    def set_io(self, slot: Slot, storage: Storage) -> None:
        """Plug ``storage`` into ``slot`` (iColor, oColor, ioColor, iDepth, oDepth, ioDepth).

        Inputs: colour behind the volume, depth that stops the rays; outputs: the composited
        colour and the depth, written after each ``render``. Plugging resets the slot first.
        """
        self.slots.set(slot, storage)

    def reset_io(self, slot: Slot) -> None:
        """The seed's resetIO: see gv.pipelines.io_slots."""
        self.slots.reset(slot)

    def _slot_inputs(self, camera: Camera, width: int, height: int) -> tuple[dict, Frame | None]:
        """The renderer's inputs from the slots plugged, as device buffers: the colour behind the
        volume, and the depth that stops the rays turned from eye depth into the distance along
        each ray by a kernel (kernels/io.cl); nothing goes through the host."""
        colour_src, depth_src = self.slots.source("color"), self.slots.source("depth")
        colour_dst, depth_dst = self.slots.target("color"), self.slots.target("depth")
        for storage, channel in (
            (colour_src, "color"),
            (depth_src, "depth"),
            (colour_dst, "color"),
            (depth_dst, "depth"),
        ):
            if storage is not None:
                storage.check(channel, width, height)  # before any device work
        if not (colour_src or depth_src or colour_dst or depth_dst):
            return {}, None
        frame = _frame(self.ctx, camera, width, height)
        inputs: dict = {}
        if colour_src is not None:
            buf = frame.buffer("color")
            colour_src.read(frame, "color", buf)
            inputs["color_in"] = buf
        if depth_src is not None:
            eye = frame.buffer("depth")
            depth_src.read(frame, "depth", eye)
            inputs["depth_limit"] = _convert_depth(frame, "ray_from_eye", eye)
        return inputs, frame

    def _slot_outputs(self, frame: Frame | None, result) -> None:
        """The last frame's colour and depth into the output slots, from the renderer's own
        device buffers (the depth turned into eye depth by a kernel first)."""
        if frame is None:
            return
        colour_dst, depth_dst = self.slots.target("color"), self.slots.target("depth")
        rgba, ray = self.renderer.device_images()
        if colour_dst is not None:
            colour_dst.write(frame, "color", rgba)
        if depth_dst is not None:
            depth_dst.write(frame, "depth", _convert_depth(frame, "eye_from_ray", ray))
        # the slots' io.cl conversions of this call join the last frame's per-kernel stats
        for name, launches, seconds in frame.timer.report():
            result.stats.kernels[name] = (launches, seconds)

    @classmethod
    def open(cls, path: str | os.PathLike[str], **kwargs) -> Pipeline:
        """Open ``path`` (a ``.gvo`` file); keyword arguments as for the constructor
        (``Pipeline.open("torus.gvo", preset="fast")``)."""
        return cls(path, **kwargs)

    def render(
        self,
        camera: Camera,
        width: int,
        height: int,
        *,
        settings: RenderSettings | None = None,
        frames: int | None = None,
        max_frames: int = 100,
    ) -> Image:
        """Render ``width`` × ``height`` pixels.

        By default frames are rendered until the image stops asking for bricks (converged),
        the pool can take no more (settled: the finest image it holds) or ``max_frames``;
        ``frames=N`` renders exactly N frames (a streaming preview: each frame is complete,
        coarser where bricks have not arrived yet).
        """
        # refused before the slots are read: a count below one used to render one frame anyway
        if frames is not None and frames < 1:
            raise GvInputError(f"frames {frames}: must be at least 1")
        if frames is None and max_frames < 1:
            raise GvInputError(f"max_frames {max_frames}: must be at least 1")
        settings = settings or self.settings
        inputs, frame = self._slot_inputs(camera, width, height)
        result = self.renderer.render_frames(
            camera, width, height, settings, frames=frames, max_frames=max_frames, **inputs
        )
        self._slot_outputs(frame, result)
        return Image(result.rgba, result.depth, result.stats, result.history)

    def add_instance(
        self, model_matrix: np.ndarray, *, color=(1.0, 1.0, 1.0), shading: str = "emissive", opacity: float = 1.0
    ) -> None:
        """Draw the object once more, with its own model matrix (rotation · uniform scale ·
        translation, column vectors) and shading; the first call replaces the default
        single identity instance. All instances share one cache."""
        from gv.runtime.instances import Instance

        inst = Instance(np.asarray(model_matrix, dtype=np.float64), color=color, shading=shading, opacity=opacity)
        self._instances.append(inst)
        self.renderer.set_instances(self._instances, bvh=len(self._instances) > 1)

    def draw(
        self,
        gl,
        view: np.ndarray,
        projection: np.ndarray,
        model_matrix: np.ndarray | None = None,
        *,
        fbo=None,
        settings: RenderSettings | None = None,
        frames: int = 1,
    ) -> Image:
        """Composite the volume into an OpenGL framebuffer after the application's own drawing.

        ``gl`` is the moderngl context, ``view`` and ``projection`` the application's OpenGL
        matrices (column vectors), ``fbo`` the framebuffer (default: the bound one). The
        framebuffer's depth stops the rays; the volume is blended over its colour with
        premultiplied alpha and its depth written where it is opaque. ``model_matrix`` places
        the object (default identity; ignored when instances were added). ``frames`` frames
        are rendered (streaming refines each time; the first frame already is complete).
        """
        from gv.pipelines.opengl import GLCompositor, camera_from_gl
        from gv.runtime import depth as depthconv
        from gv.runtime.instances import Instance

        if frames < 1:
            raise GvInputError(f"frames {frames}: must be at least 1")
        fbo = fbo or gl.fbo
        w, h = fbo.size
        camera, near, far = camera_from_gl(view, projection)
        if not self._instances:
            m = np.eye(4) if model_matrix is None else np.asarray(model_matrix, dtype=np.float64)
            self.renderer.set_instances([Instance(m, shading="lit")], bvh=False)
        compositor = self._gl
        if compositor is None or compositor.gl is not gl:
            compositor = self._gl = GLCompositor(gl)
        window_depth, _ = compositor.read(fbo, w, h)
        cos = eye_depth_per_distance(camera, w, h)
        eye = depthconv.to_eye(window_depth, "gl", near=near, far=far)
        limit = np.where(np.isfinite(eye), eye / cos, np.inf).astype(np.float32)
        settings = settings or self.settings
        result = self.renderer.render_frames(camera, w, h, settings, frames=frames, depth_limit=limit)
        out_eye = np.where(np.isfinite(result.depth), result.depth * cos, np.inf)
        out_depth = depthconv.from_eye(out_eye, "gl", near=near, far=far).astype(np.float32)
        compositor.blend(fbo, result.rgba, out_depth)
        return Image(result.rgba, result.depth, result.stats)

    def close(self) -> None:
        """Release the device cache and the file mapping."""
        self.renderer.close()

    def __enter__(self) -> Pipeline:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
