"""The renderer: one ``.gvo`` file, its device cache, and frames that refine as bricks arrive.

    ctx = get_context()
    r = Renderer(ctx, "sphere.gvo", cache_mb=64, filter="hw")
    result = r.render_frames(orbit(3.0), 256, 256, RenderSettings(density_scale=20))  # until settled
    write_image("sphere.exr", result.rgba, result.depth)

What the device decides once is the renderer's ``plan`` (runtime/plan.py DevicePlan). Each
``render`` call makes a frame plan (its stride, build and named passes), walks it, drawing one
frame with what is resident, then serves that frame's brick requests (compacted on the device,
read by the producer, uploaded into LRU slots), so the next frame is finer. ``rgba`` is
premultiplied linear RGBA (H, W, 4) float32; ``depth`` is the world distance along the unit ray
where opacity first reached ``depth_threshold`` (the occluder's distance where it never did and
one was given; else +inf). Without instances the object is drawn once, model space = world
space.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pyopencl as cl

from gv.cl.device import GvContext, get_context
from gv.cl.timing import KernelTimer
from gv.cl.volume import VOLUME_DTYPE, volume_record
from gv.errors import GvInputError, GvoFormatError
from gv.format.layout import NONE
from gv.format.occupancy import occupied_bounds
from gv.format.verify import open_checked
from gv.runtime.cache import BrickCache
from gv.runtime.camera import Camera
from gv.runtime.compact import Compactor
from gv.runtime.instances import Instance, InstanceSet
from gv.runtime.passes import ClearList, CountListed, Fill, TraceRays
from gv.runtime.plan import DevicePlan, FramePlan, frame_plan
from gv.runtime.producer import Producer
from gv.runtime.segments import RaySegments
from gv.runtime.settings import RenderSettings
from gv.runtime.specialize import RenderPrograms
from gv.runtime.structs import PARAMS_DTYPE, TRACE_DTYPE, TRACE_FIELDS, TRACE_MAX
from gv.runtime.subsample import Subsampler

MAX_SIDE = 16384  # pixels per image side
MAX_PIXELS = 1 << 26  # 64 Mpixels: 1 GiB of float RGBA
LOCAL = (8, 8)  # work-group shape of the render kernel: a warp is 8 x 4 pixels (bench/RESULTS.md)


# the render kernel's frame counters (uint32): brick hits, misses, march steps (low, high word),
# rays (or segments of split rays) traced, and those of them that fell back to coarser bricks
COUNTERS = 6
# a frame's kernels that draw it: the rays of its first pass, those of the pixels a subsampled
# frame listed, the fill passes that listed them, and the compositing of split rays
RENDER_KERNELS = ("render", "render_list", "render_fill", "render_resolve")


@dataclass
class FrameStats:
    frame: int
    requests: int = 0  # distinct nodes whose brick was wanted but not resident
    uploads: int = 0
    evictions: int = 0
    bad_bricks: int = 0  # newly found unreadable bricks
    hits: int = 0  # brick lookups served by the wanted brick
    misses: int = 0  # lookups that fell back to a coarser brick or a node mean
    bytes_read: int = 0  # stored bytes read from the file
    bytes_uploaded: int = 0  # raw brick bytes sent to the device
    rays: int = 0  # pixels traced (all of them, unless the frame was subsampled)
    rays_short: int = 0  # rays (segments of split rays) that sampled a coarser level than they asked for
    ray_units: int = 0  # rays (segments of split rays) that looked up bricks: rays_short's whole
    complete_level: int = -1  # deepest level whose bricks the frame's rays found all resident
    wanted_level: int = 0  # deepest level the frame could ask for (the file's, or max_level)
    subsample: int = 1  # the stride the frame was drawn with (see RenderSettings.subsample_fit)
    steps: int = 0  # march iterations of all rays: their work, which timing noise does not blur
    wall_s: float = 0.0
    kernels: dict[str, tuple[int, float]] = field(default_factory=dict)  # name -> (launches, seconds)

    @property
    def hit_rate(self) -> float:
        total = self.hits + self.misses
        return self.hits / total if total else 1.0

    @property
    def render_s(self) -> float:
        """Device seconds of the frame's rays and of its fill passes (subsampled frames)."""
        return sum(self.kernels.get(name, (0, 0.0))[1] for name in RENDER_KERNELS)

    @property
    def rays_at_level(self) -> float:
        """Share of the rays that looked up bricks and got every one at the level they asked for."""
        return 1.0 - self.rays_short / self.ray_units if self.ray_units else 1.0

    @property
    def converged(self) -> bool:
        """Nothing asked for is missing: the image is at full detail."""
        return self.requests == 0

    @property
    def settled(self) -> bool:
        """The pool took nothing more: the image is the finest the pool holds for this view
        (at full detail where also ``converged``)."""
        return self.converged or (self.uploads == 0 and self.evictions == 0 and self.bad_bricks == 0)

    def line(self) -> str:
        ms = self.render_s * 1e3
        return (
            f"frame {self.frame:3d}: {self.requests:6d} requests {self.uploads:6d} uploads "
            f"{self.evictions:6d} evictions  hit rate {100 * self.hit_rate:6.2f}%  "
            f"read {self.bytes_read / 1e6:8.3f} MB  render {ms:8.2f} ms  wall {1e3 * self.wall_s:8.1f} ms"
        )


@dataclass
class FrameResult:
    rgba: np.ndarray
    depth: np.ndarray
    stats: FrameStats
    trace: np.ndarray | None = None  # TRACE_DTYPE records of the --pixel ray
    history: list[FrameStats] = field(default_factory=list)  # render_frames: every frame's stats


def check_image_size(width: int, height: int) -> None:
    if not (1 <= width <= MAX_SIDE and 1 <= height <= MAX_SIDE):
        raise GvInputError(f"image size {width}x{height}: each side must be in 1..{MAX_SIDE}")
    if width * height > MAX_PIXELS:
        raise GvInputError(f"image size {width}x{height} exceeds {MAX_PIXELS} pixels")


class Renderer:
    """One ``.gvo`` file drawn by cone tracing on one OpenCL device, with a device brick cache
    that each ``render`` call refines; ``render_until_converged`` repeats it until the view is
    complete. Close it (or use it as a context manager) to release the file."""

    def __init__(
        self,
        ctx: GvContext | None,
        path: str | os.PathLike[str],
        *,
        cache_mb: float | None = 256.0,
        cache_bricks: int | None = None,
        filter: str = "auto",
        upload: str = "auto",
        zero_blocks: bool | None = None,
        empty_runs: bool = True,
        local_size: tuple[int, int] = LOCAL,
        specialize: bool | None = None,
    ) -> None:
        """Open ``path`` and build the cache and kernels on ``ctx`` (None: the default device).

        ``cache_mb``: the brick pool's size in MiB (2**20 bytes), as ``gv-render --cache-mb``;
        ``cache_bricks``: its size in bricks instead (it wins when both are given). ``filter``:
        "hw" (3D-image trilinear filtering), "sw" (software) or "auto" (images on GPUs, software
        on CPUs); ``upload``, ``zero_blocks`` and ``empty_runs`` as for runtime/cache.py
        BrickCache. ``local_size``: the render kernel's work-group shape in pixels (x, y), a
        speed knob that changes no pixel. ``specialize``: draw each frame with a build of the
        render kernel for its settings (runtime/specialize.py; None: on GPUs), another knob
        that changes no pixel. Bad values raise GvInputError.
        """
        shape = tuple(int(v) for v in local_size)
        if len(shape) != 2 or min(shape) < 1:
            raise GvInputError(f"local size {local_size}: two work-group sides of at least 1 pixel")
        self.ctx = ctx or get_context()
        self.gvo = open_checked(path)  # the tree's structure too, not only its ranges
        self.timer = KernelTimer(self.ctx.queue)
        try:
            self.cache = BrickCache(
                self.ctx,
                self.gvo,
                self.timer,
                cache_mb=cache_mb,
                cache_bricks=cache_bricks,
                filter=filter,
                upload=upload,
                zero_blocks=zero_blocks,
                empty_runs=empty_runs,
            )
        except BaseException:
            self.gvo.close()
            raise
        self.producer = Producer(self.gvo)
        self.compactor = Compactor(self.ctx, self.cache.n_nodes, self.timer)
        self.use_plan(DevicePlan.of(self.ctx, self.cache, specialize))
        self.local_size = self._within_device_limit(shape[0], shape[1])
        c, mf = self.ctx.context, cl.mem_flags
        layout = self.gvo.layout
        ox, oy, oz = self.gvo.origin
        self.occupied = occupied_bounds(self.gvo.nodes)
        vol = volume_record(
            (ox, oy, oz), self.gvo.size, layout.brick_res, layout.border, self.gvo.max_depth, self.occupied
        )
        self._volume = cl.Buffer(c, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.asarray(vol, dtype=VOLUME_DTYPE))
        self._params = cl.Buffer(c, mf.READ_ONLY, PARAMS_DTYPE.itemsize)
        self._counters = cl.Buffer(c, mf.READ_WRITE, 4 * COUNTERS)
        self._trace = cl.Buffer(c, mf.READ_WRITE, 4 * (1 + TRACE_MAX * TRACE_FIELDS))
        self._size = (0, 0)
        self.frame = 0
        self.instances = InstanceSet(self.ctx, self.gvo.origin, self.gvo.size, self.occupied[:2])
        self._none = cl.Buffer(c, mf.READ_ONLY, 16)  # stands for an absent depth limit or colour input
        # the last frame's requests: the nodes whose bricks it missed and the samples that
        # asked for each (those of the frontier, whose parent was resident; 1 for the rest)
        self.last_requests: tuple[np.ndarray, np.ndarray] = (np.zeros(0, np.uint32), np.zeros(0, np.uint32))

    def use_plan(self, plan: DevicePlan) -> None:
        """Draw with device plan ``plan`` (made with the renderer: runtime/plan.py); another
        one draws, e.g., with a GPU's build flags on a CPU (tests/test_gpu_build.py)."""
        self.plan = plan
        self.programs = RenderPrograms(self.ctx, self.cache.defines() | plan.defines())  # render.cl's one owner
        self.kernel = self.programs.kernel()  # every frame's settings
        self._fill: Subsampler | None = None
        self._segments: RaySegments | None = None

    def _subsampler(self) -> Subsampler:
        if self._fill is None:  # built on the first subsampled frame
            self._fill = Subsampler(self.ctx, self.timer, self.plan.local_counters)
        return self._fill

    def _split(self) -> RaySegments:
        if self._segments is None:  # built on the first frame that splits its rays
            self._segments = RaySegments(self.ctx, self.programs, self.plan.compute_units, self.local_size)
        return self._segments

    def _within_device_limit(self, w: int, h: int) -> tuple[int, int]:
        """The work-group shape of the render kernel (pixels x, y): a tuning knob of the device
        (a warp of 32 or a wavefront of 64 pixels), which changes no pixel."""
        most = self.kernel.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE, self.ctx.device)
        if w * h > most:
            self.gvo.close()
            raise GvInputError(f"local size {w}x{h}: needs 1 to {most} work items on {self.ctx.info.name}")
        return (w, h)

    # -- frame -----------------------------------------------------------------------------
    def _params_record(self, camera: Camera, width: int, height: int, s: RenderSettings, pixel: int) -> np.ndarray:
        p = np.zeros((), dtype=PARAMS_DTYPE)
        _, fwd, right, up = camera.basis(width, height)
        diam0, spread = camera.cone(height)
        # the kernel works relative to the camera: instances carry the offset (in float64)
        p["cam_fwd"][:3], p["cam_right"][:3], p["cam_up"][:3] = fwd, right, up
        if s.light is not None:
            p["light_dir"] = (*s.light, 1.0)
        p["spread"], p["diam0"], p["ortho"] = spread, diam0, int(camera.orthographic)
        p["width"], p["height"] = width, height
        for name in ("step_factor", "lod_bias", "opacity_cutoff", "density_scale", "depth_threshold", "ambient"):
            p[name] = getattr(s, name)
        p["frame"], p["debug_pixel"], p["max_steps"] = self.frame, pixel, s.max_steps
        depth = self.gvo.max_depth
        p["lod_min"] = 0
        p["lod_max"] = depth if s.max_level is None else min(depth, s.max_level)
        p["n_instances"] = len(self.instances)
        p["lod_nearest"] = s.level_filter == "nearest"
        return p

    def set_instances(self, instances: list[Instance], *, bvh: bool = True) -> None:
        """Draw the object once per instance (model matrix and shading each), sharing one cache.

        ``bvh=True`` traverses a BVH over the instances' bounds per ray (forests); ``False``
        loops over every instance per ray (the reference, as the seed's prototype did).
        """
        self.instances.set(instances, bvh=bvh)

    def _checked_input(
        self, name: str, values: np.ndarray | cl.Buffer | None, width: int, height: int, channels: int
    ) -> np.ndarray | cl.Buffer | None:
        """``values`` as contiguous float32 pixels (or the device buffer given), refused if the
        frame cannot take it; nothing is sent to the device here."""
        if values is None:
            return None
        if isinstance(values, cl.Buffer):
            if values.size != 4 * channels * width * height:
                raise GvInputError(
                    f"{name}: buffer of {values.size} bytes, the frame needs {4 * channels * width * height}"
                )
            return values
        a = np.asarray(values)
        want = (height, width) if channels == 1 else (height, width, channels)
        if a.shape != want:
            raise GvInputError(f"{name}: shape {a.shape}, the frame needs {want}")
        if not np.issubdtype(a.dtype, np.floating):
            raise GvInputError(f"{name}: dtype {a.dtype}, expected floating point")
        return np.ascontiguousarray(a, dtype=np.float32)

    def _upload(self, values: np.ndarray | cl.Buffer | None) -> cl.Buffer:
        if values is None:
            return self._none
        if isinstance(values, cl.Buffer):
            return values
        return cl.Buffer(self.ctx.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=values)

    def _buffers(self, width: int, height: int) -> None:
        if self._size != (width, height):
            c, mf = self.ctx.context, cl.mem_flags
            # read and written: the frame's fills read them, the I/O slots take them as they are
            self._rgba = cl.Buffer(c, mf.READ_WRITE, 16 * width * height)
            self._depth = cl.Buffer(c, mf.READ_WRITE, 4 * width * height)
            self._size = (width, height)

    def render(
        self,
        camera: Camera,
        width: int,
        height: int,
        settings: RenderSettings | None = None,
        *,
        pixel: tuple[int, int] | None = None,
        download: bool = True,
        depth_limit: np.ndarray | cl.Buffer | None = None,
        color_in: np.ndarray | cl.Buffer | None = None,
    ) -> FrameResult:
        """Draw one frame with what is resident, then fetch what it asked for.

        ``depth_limit``: per pixel, the world distance along the unit ray of an occluder
        (a triangle scene's depth, e.g. Embree's t); rays stop there, and NaN, +inf or <= 0
        mean none. ``color_in``: premultiplied RGBA behind the volume; the output is the volume
        over it. Both are (H, W[, 4]) float arrays or device buffers of that size.
        ``download=False`` leaves the image on the device (``device_images()``); the result's
        arrays are then empty.
        """
        settings = settings or RenderSettings()
        check_image_size(width, height)
        if pixel is not None and not (0 <= pixel[0] < width and 0 <= pixel[1] < height):
            raise GvInputError(f"pixel {pixel[0]},{pixel[1]} is outside the {width}x{height} image")
        # every input is checked before the first upload: a refused call leaves the device untouched
        limit = self._checked_input("depth_limit", depth_limit, width, height, 1)
        color = self._checked_input("color_in", color_in, width, height, 4)
        limit_buf, color_buf = self._upload(limit), self._upload(color)
        start = time.perf_counter()
        self.frame += 1
        self.timer.reset()
        # the coarse levels before the first frame: it then draws the whole object
        preloaded = self.cache.preload(self.frame, self.producer)
        self._buffers(width, height)
        q = self.ctx.queue
        debug = NONE if pixel is None else pixel[1] * width + pixel[0]
        params = self._params_record(camera, width, height, settings, debug)
        params["has_limit"], params["has_color_in"] = depth_limit is not None, color_in is not None
        inst_buf, bvh_buf, n_bvh = self.instances.device_buffers(np.asarray(camera.position, dtype=np.float64))
        params["n_bvh"] = n_bvh
        plan = frame_plan(
            self.plan,
            settings,
            width,
            height,
            self.local_size,
            traced_pixel=pixel is not None,
            bvh=n_bvh > 0,
            subsampler=self._subsampler,
        )
        self.timer.record("write_params", cl.enqueue_copy(q, self._params, params.tobytes()))
        clear = cl.enqueue_fill_buffer(q, self._counters, np.zeros(1, np.uint32), 0, 4 * COUNTERS)
        self.timer.record("clear_counters", clear)
        cache = self.cache
        rays_args = (
            *(self._params, self._volume, cache.nodes, *cache.pool_args(), cache.zero_masks, inst_buf, bvh_buf),
            *(limit_buf, color_buf, self._rgba, self._depth, cache.slot_time, cache.requests, self._counters),
            self._trace,
        )
        given = (depth_limit is not None, color_in is not None)
        fill_args = (self._rgba, self._depth, limit_buf, color_buf, *(np.uint32(v) for v in (*given, width, height)))
        self._walk(plan, settings, rays_args, fill_args, debug)
        requested, counts = self.compactor.run(cache.requests)
        self.last_requests = (requested, counts)
        shape = (height, width) if download else (0, 0)
        rgba = np.zeros((*shape, 4), dtype=np.float32)
        depth = np.zeros(shape, dtype=np.float32)
        counters = np.zeros(COUNTERS, dtype=np.uint32)
        if download:
            self.timer.record("read_rgba", cl.enqueue_copy(q, rgba, self._rgba))
            self.timer.record("read_depth", cl.enqueue_copy(q, depth, self._depth))
        self.timer.record("read_counters", cl.enqueue_copy(q, counters, self._counters))
        trace = None
        if pixel is not None:
            raw = np.zeros(1 + TRACE_MAX * TRACE_FIELDS, dtype=np.float32)
            cl.enqueue_copy(q, raw, self._trace)
            n = int(raw[0])
            trace = raw[1 : 1 + n * TRACE_FIELDS].copy().view(TRACE_DTYPE)
        uploads, evictions, bytes_read, bad = cache.update(
            requested, counts, self.frame, self.producer, settings.max_uploads, settings.max_upload_bytes
        )
        uploads += preloaded[0]
        bytes_read += preloaded[1]
        bad += preloaded[2]
        wanted = int(params["lod_max"])
        levels = self.gvo.nodes["level"][requested] if len(requested) else np.zeros(0, np.int64)
        complete = min(wanted, int(levels.min()) - 1) if len(levels) else wanted
        q.finish()
        rays = plan.first_rays + (self._subsampler().listed_rays() if plan.stride > 1 else 0)
        stats = FrameStats(
            frame=self.frame,
            requests=len(requested),
            uploads=uploads,
            evictions=evictions,
            bad_bricks=bad,
            hits=int(counters[0]),
            misses=int(counters[1]),
            steps=int(counters[2]) + (int(counters[3]) << 32),
            ray_units=int(counters[4]),
            rays_short=int(counters[5]),
            complete_level=complete,
            wanted_level=wanted,
            bytes_read=bytes_read,
            bytes_uploaded=uploads * cache.raw_size,
            rays=rays,
            subsample=plan.stride,
            kernels={name: (n, sec) for name, n, sec in self.timer.report()},
        )
        stats.wall_s = time.perf_counter() - start
        return FrameResult(rgba, depth, stats, trace)

    def _walk(self, plan: FramePlan, s: RenderSettings, rays_args: tuple, fill_args: tuple, debug: int) -> None:
        """Enqueue the frame's passes in order: ``rays_args`` are the render kernel's arguments
        but a pass's own, ``fill_args`` the fill kernels' (runtime/subsample.py)."""
        kernel = self.programs.kernel(plan.defines)
        for p in plan.passes:
            if isinstance(p, TraceRays):
                listed = self._subsampler().list_for(0) if p.listed else self._none
                pass_args = (*rays_args, listed, np.uint32(p.stride), np.uint32(p.listed))
                if p.segments > 1:
                    self._split().launch(self.timer, p.name, pass_args, p.segments, plan.defines)
                else:
                    self.timer.launch(p.name, kernel, p.global_size, self.local_size, *pass_args)
                if p.listed:
                    self._subsampler().keep_count(p.count_slot)
            elif isinstance(p, ClearList):
                self._subsampler().clear()
            elif isinstance(p, Fill):
                self._subsampler().fill(p, fill_args, s.subsample_tolerance, s.subsample_depth_tolerance, debug)
            elif isinstance(p, CountListed):
                self._subsampler().read_counts(p.lists)

    def check_bricks_read(self, hint: str = "") -> None:
        """Raise GvoFormatError (exit code 2) if a brick of the file failed to read so far.

        Such bricks are drawn as missing (their coarser fallback): right for a viewer, wrong
        for a job whose image would silently lack them. The error names how many and the
        first one's field and offset, then ``hint``.
        """
        bad = self.producer.bad_nodes
        first = self.producer.first_error
        if bad and first is not None:
            more = f" ({len(bad)} unreadable bricks in all)" if len(bad) > 1 else ""
            raise GvoFormatError(first.path, first.field, first.offset, first.detail + more + hint)

    def device_images(self) -> tuple[cl.Buffer, cl.Buffer]:
        """The last frame's (RGBA float4, depth float) buffers on the device, row-major."""
        return self._rgba, self._depth

    def render_frames(
        self,
        camera: Camera,
        width: int,
        height: int,
        settings: RenderSettings | None = None,
        *,
        frames: int | None = None,
        max_frames: int = 100,
        progress: Callable[[FrameStats], None] | None = None,
        download: bool = True,
        depth_limit: np.ndarray | cl.Buffer | None = None,
        color_in: np.ndarray | cl.Buffer | None = None,
    ) -> FrameResult:
        """Render exactly ``frames`` frames or, where None, until the view is settled (a frame
        requests nothing, or the cache can take nothing more) or ``max_frames``: the one loop of
        gv-render, the pipeline and scene files. The last frame's result, ``history`` every
        frame's stats; ``progress`` is called with each.

        The result's ``stats.converged`` says why it stopped: False with requests left and
        ``stats.settled`` means the pool is too small for this view at full detail: the image is
        then the finest the pool holds (each ray at the finest level resident on its path;
        ``stats.complete_level`` the deepest level complete).
        """
        # refused before a frame: rendering one anyway would hide the mistake
        if frames is not None and frames < 1:
            raise GvInputError(f"frames {frames}: must be at least 1")
        if frames is None and max_frames < 1:
            raise GvInputError(f"max_frames {max_frames}: must be at least 1")
        history: list[FrameStats] = []
        while True:
            result = self.render(
                camera, width, height, settings, download=download, depth_limit=depth_limit, color_in=color_in
            )
            history.append(result.stats)
            if progress is not None:
                progress(result.stats)
            if frames is not None:
                done = len(history) >= frames
            else:
                done = result.stats.settled or len(history) >= max_frames
            if done:
                result.history = history
                return result

    def render_until_converged(
        self, camera: Camera, width: int, height: int, settings: RenderSettings | None = None, **kwargs
    ) -> FrameResult:
        """``render_frames`` until settled (or ``max_frames``, 100 by default)."""
        return self.render_frames(camera, width, height, settings, frames=None, **kwargs)

    def close(self) -> None:
        self.gvo.close()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
