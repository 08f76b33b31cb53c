"""Rays split along their length: a pass of too few rays to fill a GPU, traced as segments.

On a GPU a pass that does not fill the device lasts about as long as its longest ray (a step
costs its dependent memory reads, whatever the rays beside it do: bench/RESULTS.md). Such a
pass (a small frame, or the few pixels a subsampled frame lists) can instead trace each ray as
``RenderSettings.ray_segments`` pieces of an even split of its extent, side by side, and
composite them in order (kernels/render.cl): front-to-back compositing is associative, so the
colour and transmittance are those of the whole ray, up to where each segment's steps fall. A
segment cannot stop at the opacity cutoff reached in front of it, so a split pass does more
work in all; it pays only where the device has room for it, and the kernel splits a pass only
so far as its work items allow (``SEGMENT_ITEMS_PER_COMPUTE_UNIT``). The depth is the whole
ray's where the segment that takes the opacity to the depth threshold had nothing in front of
it; else it is read off where that segment's optical depth reached even parts of the
threshold's (``gv_segment`` in kernels/render_types.h): exact within a stretch of one
extinction, off by less than the distance between two such points elsewhere.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from gv.cl.device import GvContext
from gv.cl.timing import KernelTimer
from gv.runtime.specialize import RenderPrograms
from gv.runtime.structs import SEGMENT_DTYPE
from gv.runtime.subsample import round_up

# ray_segments = 0 ("auto"): segments a ray at most on GPUs; CPUs trace whole rays (a pass
# there costs its rays, and a split adds to them)
AUTO_RAY_SEGMENTS = 8
# work items of a split pass per compute unit: the rays' segments share them (a pass of more
# rays than that is not split)
SEGMENT_ITEMS_PER_COMPUTE_UNIT = 512


def ray_segments(setting: int, kind: str) -> int:
    """The segments a ray may be split into (1: whole rays) for ``RenderSettings.ray_segments``."""
    if setting == 0:
        return AUTO_RAY_SEGMENTS if kind == "gpu" else 1
    return setting


def split_pays(rays: int | None, compute_units: int) -> bool:
    """Whether a pass of ``rays`` (None: a listed pass, counted on the device) is launched
    split: where it has at most half the work items; the kernel splits it only so far as they
    allow."""
    return rays is None or 2 * rays <= max(compute_units, 1) * SEGMENT_ITEMS_PER_COMPUTE_UNIT


class RaySegments:
    """The work items of a split pass and the buffers of their segments, for one renderer."""

    def __init__(
        self, ctx: GvContext, programs: RenderPrograms, compute_units: int, local_size: tuple[int, int]
    ) -> None:
        """``programs``: the renderer's builds of the render kernel; ``local_size``: its work
        groups, whose pixels a split pass's groups take in a row."""
        self.ctx = ctx
        self._programs = programs
        self.kernel = programs.kernel(split=True)
        # the split build holds more per work item: its groups may have to be smaller
        most = self.kernel.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE, ctx.device)
        self.local = (min(local_size[0] * local_size[1], most), 1)
        self.items = round_up(max(compute_units, 1) * SEGMENT_ITEMS_PER_COMPUTE_UNIT, self.local[0])
        self.records = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, SEGMENT_DTYPE.itemsize * self.items)

    def launch(
        self, timer: KernelTimer, name: str, pass_args: tuple, segments: int, spec: dict[str, int] | None = None
    ) -> None:
        """The two launches of a split pass: the segments, then their compositing per ray;
        ``spec``: the frame's defines (runtime/specialize.py frame_defines)."""
        kernel = self._programs.kernel(spec, split=True)
        for resolve in (0, 1):
            timer.launch(
                "render_resolve" if resolve else name,
                kernel,
                (self.items, 1),
                self.local,
                *pass_args,
                np.uint32(segments),
                np.uint32(resolve),
                self.records,
            )
