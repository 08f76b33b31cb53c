"""Adaptive subsampling of a frame: rays through every s-th pixel, the rest filled where it is safe.

``RenderSettings.subsample`` = s > 1 traces one pixel in s x s first, then refines level by
level (h = s/2, ..., 1): each new pixel takes the mean of its two or four neighbours at
distance h where they agree within ``subsample_tolerance`` (every premultiplied RGBA
component), their depths agree within ``subsample_depth_tolerance`` of the nearest (a
silhouette, an occluder's edge or a depth jump is traced), and so do the inputs there
(colour and depth behind the volume); every other pixel is listed and traced
(kernels/render_fill.cl). Smooth regions cost a ray in s^2; edges and detail cost what they
cost without subsampling. The speed and the error this
buys are measured by the trade-off sweep (runtime/tradeoff.py), like every other knob.

On a GPU each pass lasts at least as long as its longest ray while it has too few rays to fill
the device, so there a frame of few pixels costs about its passes, not its rays, and the extra
passes can cost more than the rays they save. On GPUs a frame therefore traces all its listed
pixels in one pass after every level is filled (``RenderSettings.subsample_passes``), and
``RenderSettings.subsample_fit`` traces small frames at every pixel (``fitted_stride``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pyopencl as cl

from gv.cl.device import GvContext
from gv.cl.programs import build
from gv.cl.timing import KernelTimer
from gv.runtime.settings import SUBSAMPLES

SUBSAMPLE_LEVELS = range(max(SUBSAMPLES).bit_length() - 1)  # fill passes of the largest stride

# Where subsampling pays on a GPU, from the fast preset on an H100 and an H200 (132 compute
# units each; bench/bench_subsample.py, bench/RESULTS.md). With one listed pass (a frame then
# lasts about its two passes' longest rays): traced at every pixel was quickest up to 640x640
# (3,103 pixels a unit), stride 4 from 704x704 (3,755) to 3840x2160; the threshold lies between.
# With a pass per level, the first pass must fill the device: traced was quickest at 64x64
# and 512x512 (stride 2: 65,536 first rays, 496 a unit), stride 2 at 768x768 to 1920x1080
# (stride 4 there: up to 129,600 first rays, 982 a unit), stride 4 from 2560x1440 (230,400,
# 1,745 a unit).
PIXELS_PER_COMPUTE_UNIT = 3400
FIRST_PASS_RAYS_PER_COMPUTE_UNIT = 1024


def fitted_stride(stride: int, width: int, height: int, kind: str, compute_units: int, single_pass: bool) -> int:
    """The stride ``subsample_fit`` draws a frame with: ``stride`` on CPUs, where a pass costs
    its rays; on GPUs, with one listed pass, ``stride`` where the frame has enough pixels to
    fill the device traced, else 1; with a pass per level, the largest stride up to
    ``stride`` whose first pass fills the device, else 1."""
    if kind != "gpu":
        return stride
    units = max(compute_units, 1)
    if single_pass:
        return stride if width * height >= PIXELS_PER_COMPUTE_UNIT * units else 1
    while stride > 1 and -(-width // stride) * -(-height // stride) < FIRST_PASS_RAYS_PER_COMPUTE_UNIT * units:
        stride //= 2
    return stride


# launch_rays(global size, pixel list (or None: a grid), grid stride)
RayLauncher = Callable[[tuple[int, int], "cl.Buffer | None", int], None]


def round_up(n: int, m: int) -> int:
    return -(-n // m) * m


def single_listed_pass(passes: str, kind: str) -> bool:
    """Whether a frame traces all its listed pixels in one pass (``subsample_passes``)."""
    return passes == "single" or (passes == "auto" and kind == "gpu")


class Subsampler:
    """The fill kernel and the list of pixels to trace, for one renderer."""

    def __init__(self, ctx: GvContext, timer: KernelTimer) -> None:
        self.ctx = ctx
        self.timer = timer
        defines = {"GV_LOCAL_COUNTERS": 1} if ctx.info.kind == "gpu" else {}
        self.kernel = cl.Kernel(build(ctx, "render_fill.cl", defines), "fill_level")
        self._list: cl.Buffer | None = None
        self._pixels = 0
        # the list's count after each level's fill, gathered on the device and read back with
        # the frame's other results (no round trip of its own)
        self._listed = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, 4 * len(SUBSAMPLE_LEVELS))
        self._counts = np.zeros(len(SUBSAMPLE_LEVELS), dtype=np.uint32)
        self._first_pass = 0
        self._levels = 0
        self._counted = 0  # counts in _counts the last frame left

    def _list_for(self, pixels: int) -> cl.Buffer:
        if self._list is None or self._pixels < pixels:
            self._list = cl.Buffer(self.ctx.context, cl.mem_flags.READ_WRITE, 4 * (1 + pixels))
            self._pixels = pixels
        return self._list

    def frame(
        self,
        launch_rays: RayLauncher,
        local: tuple[int, int],
        width: int,
        height: int,
        stride: int,
        tolerance: float,
        depth_tolerance: float,
        images: tuple[cl.Buffer, cl.Buffer],
        inputs: tuple[cl.Buffer, cl.Buffer, bool, bool],
        debug_pixel: int,
        single_pass: bool = False,
    ) -> None:
        """Enqueue the passes of one frame of ``stride`` (> 1) into ``images`` (RGBA, depth);
        ``rays()``, once the queue is finished, tells how many pixels were traced.
        ``single_pass``: every level filled first, then one pass traces all the pixels listed
        (kernels/render_fill.cl); else a pass traces each level's before the next is filled."""
        lw, lh = local
        q = self.ctx.queue
        rgba, depth = images
        limit, color_in, has_limit, has_color_in = inputs
        cols, rows = -(-width // stride), -(-height // stride)  # the first pass's rays
        launch_rays((round_up(cols, lw), round_up(rows, lh)), None, stride)
        self._first_pass = cols * rows
        listed = self._list_for(width * height)
        h, self._levels = stride // 2, 0
        while h >= 1:
            cols, rows = -(-width // h), -(-height // h)
            if self._levels == 0 or not single_pass:
                self.timer.record("clear_list", cl.enqueue_fill_buffer(q, listed, np.zeros(1, np.uint32), 0, 4))
            self.timer.launch(
                "render_fill",
                self.kernel,
                (round_up(cols, 8), round_up(rows, 8)),
                (8, 8),
                rgba,
                depth,
                limit,
                color_in,
                np.uint32(has_limit),
                np.uint32(has_color_in),
                np.uint32(width),
                np.uint32(height),
                np.uint32(h),
                np.float32(tolerance),
                np.float32(depth_tolerance),
                np.uint32(debug_pixel),
                listed,
            )
            h, self._levels = h // 2, self._levels + 1
            if h == 0 or not single_pass:
                # at most cols * rows pixels are listed: a launch that large, its surplus idle
                launch_rays((round_up(cols, lw), round_up(-(-cols * rows // round_up(cols, lw)), lh)), listed, 1)
                count = 0 if single_pass else self._levels - 1  # where this pass's count goes
                cl.enqueue_copy(q, self._listed, listed, byte_count=4, dst_offset=4 * count)
        cl.enqueue_copy(q, self._counts, self._listed, is_blocking=False)
        self._counted = 1 if single_pass else self._levels

    def rays(self) -> int:
        """Pixels traced by the last frame (after the queue has finished it)."""
        return self._first_pass + int(self._counts[: self._counted].sum())
