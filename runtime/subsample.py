"""Adaptive subsampling of a frame: rays through every s-th pixel, the rest filled where it is safe.

``RenderSettings.subsample`` = s > 1 traces one pixel in s x s first, then refines level by
level (h = s/2, ..., 1): each new pixel takes the mean of its two or four neighbours at
distance h where they agree within ``subsample_tolerance`` (every premultiplied RGBA
component), their depths agree within ``subsample_depth_tolerance`` of the nearest (a
silhouette, an occluder's edge or a depth jump is traced), and so do the inputs there
(colour and depth behind the volume); every other pixel is listed and traced
(kernels/render_fill.cl). Smooth regions cost a ray in s^2; edges and detail cost what they
cost without subsampling. The speed and the error this
buys are measured by the trade-off sweep (pipelines/tradeoff.py), like every other knob.

On a GPU each pass lasts at least as long as its longest ray while it has too few rays to fill
the device, so there a frame of few pixels costs about its passes, not its rays, and the extra
passes can cost more than the rays they save. On GPUs a frame therefore traces all its listed
pixels in one pass after every level is filled (``RenderSettings.subsample_passes``), and
``RenderSettings.subsample_fit`` traces small frames at every pixel (``fitted_stride``).
Such a frame fills every level in one launch, a tile of pixels a work group in local memory:
the image is then read and written once, not at each level.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from gv.cl.device import GvContext
from gv.cl.programs import build
from gv.cl.timing import KernelTimer
from gv.runtime.passes import ClearList, CountListed, Fill, Pass, TraceRays
from gv.runtime.settings import SUBSAMPLES

SUBSAMPLE_LEVELS = range(max(SUBSAMPLES).bit_length() - 1)  # fill passes of the largest stride
# pixels a side of the tile a work group fills every level of at once (fill_levels in
# kernels/render_fill.cl): a multiple of every stride. Tiles of 32 (four pixels a work item)
# took 22-26 % less time than tiles of 16 on an H200 (bench/bench_subsample.py --fill-tile,
# 2560x1440 and 3840x2160, bench/RESULTS.md); the fills are bound by their instructions.
FILL_TILE = 32
FILL_ITEMS = 16  # work items a side of its work group (GV_FILL_ITEMS); the tile is a multiple of it
assert FILL_TILE % max(SUBSAMPLES) == 0 and FILL_TILE % FILL_ITEMS == 0

# Where subsampling pays on a GPU, from the fast preset on an H100 and an H200 (132 compute
# units each; bench/bench_subsample.py, bench/RESULTS.md). With one listed pass (a frame then
# lasts about its two passes' longest rays), its levels filled in one launch (an H200): traced
# at every pixel was as quick at 576x576 (2,513 pixels a unit; the torus 1.62x quicker than the
# accurate preset traced, against 1.60x with stride 4), stride 4 quicker from 640x640 (3,103) to
# 3840x2160; the threshold lies between.
# With a pass per level, the first pass must fill the device: traced was quickest at 64x64
# and 512x512 (stride 2: 65,536 first rays, 496 a unit), stride 2 at 768x768 to 1920x1080
# (stride 4 there: up to 129,600 first rays, 982 a unit), stride 4 from 2560x1440 (230,400,
# 1,745 a unit).
PIXELS_PER_COMPUTE_UNIT = 2800
FIRST_PASS_RAYS_PER_COMPUTE_UNIT = 1024


def fill_defines(local_counters: bool) -> dict[str, int]:
    """The build of kernels/render_fill.cl: with ``local_counters`` (GPUs, runtime/plan.py) a
    work group's pixels to trace are gathered before one global atomic; on CPUs the barriers
    cost more than the atomics they save."""
    return {"GV_FILL_TILE": FILL_TILE} | ({"GV_LOCAL_COUNTERS": 1} if local_counters else {})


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


def fill_levels_size(width: int, height: int, tile: int | None = None) -> tuple[tuple[int, int], tuple[int, int]]:
    """The global and local size of fill_levels over a frame: a work group a tile of ``tile``
    (default FILL_TILE) pixels a side."""
    tile = tile or FILL_TILE
    tiles = (-(-width // tile) * FILL_ITEMS, -(-height // tile) * FILL_ITEMS)
    return tiles, (FILL_ITEMS, FILL_ITEMS)


def round_up(n: int, m: int) -> int:
    return -(-n // m) * m


def single_listed_pass(passes: str, kind: str) -> bool:
    """Whether a frame traces all its listed pixels in one pass (``subsample_passes``)."""
    return passes == "single" or (passes == "auto" and kind == "gpu")


class Subsampler:
    """The fill kernels and the list of pixels to trace, for one renderer: the passes of a
    subsampled frame (``passes``) and what its fills, clears and counts enqueue."""

    def __init__(self, ctx: GvContext, timer: KernelTimer, local_counters: bool) -> None:
        self.ctx = ctx
        self.timer = timer
        program = build(ctx, "render_fill.cl", fill_defines(local_counters))
        self.kernel = cl.Kernel(program, "fill_level")
        # every level at once, where the frame's listed pixels are traced in one pass (and
        # the device takes a tile's work group and its local memory)
        self.all_levels: cl.Kernel | None = cl.Kernel(program, "fill_levels")
        info = self.all_levels.get_work_group_info
        most = info(cl.kernel_work_group_info.WORK_GROUP_SIZE, ctx.device)
        tile_bytes = info(cl.kernel_work_group_info.LOCAL_MEM_SIZE, ctx.device)
        if most < FILL_ITEMS * FILL_ITEMS or tile_bytes > ctx.device.local_mem_size:
            self.all_levels = None
        self._list: cl.Buffer | None = None
        self._pixels = 0
        # the list's count after each level's fill, gathered on the device and read back with
        # the frame's other results (no round trip of its own)
        self._listed = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, 4 * len(SUBSAMPLE_LEVELS))
        self._counts = np.zeros(len(SUBSAMPLE_LEVELS), dtype=np.uint32)
        self._counted = 0  # counts in _counts the last frame left

    def list_for(self, pixels: int) -> cl.Buffer:
        """The list of pixels to trace, for a frame of ``pixels`` at most."""
        if self._list is None or self._pixels < pixels:
            self._list = cl.Buffer(self.ctx.context, cl.mem_flags.READ_WRITE, 4 * (1 + pixels))
            self._pixels = pixels
        return self._list

    def passes(self, local: tuple[int, int], width: int, height: int, stride: int, single_pass: bool) -> list[Pass]:
        """The passes of one frame of ``stride`` (> 1): the first rays, then, level by level,
        the fills and the listed pixels' rays. ``single_pass``: every level filled first, in one
        launch where the device can, then one pass traces all the pixels listed
        (kernels/render_fill.cl); else a pass traces each level's before the next is filled."""
        self.list_for(width * height)
        lw, lh = local
        cols, rows = -(-width // stride), -(-height // stride)  # the first pass's rays
        out: list[Pass] = [TraceRays("render", (round_up(cols, lw), round_up(rows, lh)), stride, cols * rows)]

        def trace_listed(cols: int, rows: int, slot: int) -> TraceRays:
            # at most cols * rows pixels are listed: a launch that large, its surplus idle
            size = (round_up(cols, lw), round_up(-(-cols * rows // round_up(cols, lw)), lh))
            return TraceRays("render_list", size, 1, None, slot)

        levels = stride.bit_length() - 1
        if single_pass and self.all_levels is not None:
            out += [ClearList(), Fill(0, levels, *fill_levels_size(width, height)), trace_listed(width, height, 0)]
        else:
            for level in range(levels):
                h = stride >> (level + 1)
                cols, rows = -(-width // h), -(-height // h)
                if level == 0 or not single_pass:
                    out.append(ClearList())
                out.append(Fill(h, levels, (round_up(cols, 8), round_up(rows, 8)), (8, 8)))
                if h == 1 or not single_pass:
                    out.append(trace_listed(cols, rows, 0 if single_pass else level))
        out.append(CountListed(1 if single_pass else levels))
        return out

    def clear(self) -> None:
        q = self.ctx.queue
        assert self._list is not None
        self.timer.record("clear_list", cl.enqueue_fill_buffer(q, self._list, np.zeros(1, np.uint32), 0, 4))

    def fill(self, p: Fill, frame_args: tuple, tolerance: float, depth_tolerance: float, debug_pixel: int) -> None:
        """Enqueue fill pass ``p``; ``frame_args``: RGBA, depth, depth limit, colour in, whether
        each input is given, width, height."""
        tail = (np.float32(tolerance), np.float32(depth_tolerance), np.uint32(debug_pixel), self._list)
        if p.half == 0:
            assert self.all_levels is not None
            self.timer.launch(p.name, self.all_levels, p.global_size, p.local_size, *frame_args, np.uint32(p.levels),
                              *tail)  # fmt: skip
        else:
            self.timer.launch(p.name, self.kernel, p.global_size, p.local_size, *frame_args, np.uint32(p.half), *tail)

    def keep_count(self, slot: int) -> None:
        """After a listed pass: its count, copied where ``rays`` reads it."""
        assert self._list is not None
        cl.enqueue_copy(self.ctx.queue, self._listed, self._list, byte_count=4, dst_offset=4 * slot)

    def read_counts(self, lists: int) -> None:
        cl.enqueue_copy(self.ctx.queue, self._counts, self._listed, is_blocking=False)
        self._counted = lists

    def listed_rays(self) -> int:
        """Pixels the last frame's listed passes traced (after the queue has finished it)."""
        return int(self._counts[: self._counted].sum())
