"""What the renderer decides once per device, and what it decides per frame.

``DevicePlan`` is made with the renderer: the brick filter, the upload mode and the zero blocks
its cache chose, the render kernel's device build flags (counters gathered per work group on
GPUs; halves decoded with integer operations and listed rays spread over every thread on CPUs),
whether frames get builds for their settings, and what the settings' "auto" values mean on this
device (ray segments, listed passes, fitted strides). Every "GPU or CPU" choice of a frame is
read from it.

``FramePlan`` is made per frame by ``frame_plan``: the stride, the build defines for its
settings, and the named passes that ``Renderer.render`` walks in order: the rays of a grid or
of the listed pixels (whole or split into segments), and, for a subsampled frame, the
subsampler's list clears, fills and list counts (runtime/subsample.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from gv.cl.device import GvContext
from gv.runtime.passes import Pass, TraceRays
from gv.runtime.segments import ray_segments, split_pays
from gv.runtime.settings import RenderSettings
from gv.runtime.specialize import frame_defines, specializes
from gv.runtime.subsample import Subsampler, fitted_stride, round_up, single_listed_pass

if TYPE_CHECKING:
    from gv.runtime.cache import BrickCache


@dataclass(frozen=True)
class DevicePlan:
    kind: str  # "cpu", "gpu" or "other" (gv/cl/device.py)
    compute_units: int
    filter: str  # "hw" or "sw": the cache's brick filter
    scatter: bool  # uploads scattered by a kernel, else copied brick by brick
    zero_blocks: bool  # bricks' zero blocks crossed in one step
    specialize: bool  # frames drawn with a build for their settings (runtime/specialize.py)
    local_counters: bool  # a work group's counts gathered before one global atomic (GPUs)
    half_bits: bool  # halves decoded with integer operations (CPUs; kernels/render_sample.h)
    spread_list: bool  # a subsampled frame's listed rays spread over every thread (CPUs; render.cl)

    @classmethod
    def of(cls, ctx: GvContext, cache: BrickCache, specialize: bool | None) -> DevicePlan:
        """The plan of ``ctx``'s device for a renderer whose brick cache is ``cache``
        (runtime/cache.py BrickCache, which resolved the filter, uploads and zero blocks)."""
        kind = ctx.info.kind
        gpu = kind == "gpu"
        return cls(
            kind=kind,
            compute_units=int(ctx.device.max_compute_units),
            filter=cache.filter,
            scatter=bool(cache.scatter),
            zero_blocks=bool(cache.zero_blocks),
            specialize=specializes(specialize, kind),
            local_counters=gpu,
            half_bits=not gpu,
            spread_list=not gpu,
        )

    def defines(self) -> dict[str, object]:
        """The render kernel's build flags of the device (the pool's: BrickCache.defines)."""
        flags = {"GV_LOCAL_COUNTERS": self.local_counters, "GV_HALF_BITS": self.half_bits}
        flags["GV_SPREAD_LIST"] = self.spread_list
        return {name: 1 for name, on in flags.items() if on}


@dataclass(frozen=True)
class FramePlan:
    stride: int  # 1: every pixel traced; else subsampled (runtime/subsample.py)
    defines: dict[str, int]  # the frame's build (runtime/specialize.py; empty: the one build)
    passes: tuple[Pass, ...]
    first_rays: int  # rays of the first pass (the frame's, where it is not subsampled)


def frame_plan(
    device: DevicePlan,
    settings: RenderSettings,
    width: int,
    height: int,
    local: tuple[int, int],
    *,
    traced_pixel: bool,
    bvh: bool,
    subsampler: Callable[[], Subsampler],
) -> FramePlan:
    """The passes of one frame; ``subsampler`` gives the renderer's (made on the first
    subsampled frame)."""
    spec = frame_defines(settings, traced_pixel=traced_pixel, bvh=bvh) if device.specialize else {}
    # a ray traced for --pixel is traced whole: its trace is one ray's
    segments = 1 if traced_pixel else ray_segments(settings.ray_segments, device.kind)
    stride = frame_stride(device, settings, width, height)
    lw, lh = local
    if stride == 1:
        passes: list[Pass] = [TraceRays("render", (round_up(width, lw), round_up(height, lh)), 1, width * height)]
    else:
        passes = subsampler().passes(local, width, height, stride, single_pass(device, settings))
    split = [
        TraceRays(p.name, p.global_size, p.stride, p.rays, p.count_slot, segments)
        if isinstance(p, TraceRays) and segments > 1 and split_pays(p.rays, device.compute_units)
        else p
        for p in passes
    ]
    first = next(p for p in passes if isinstance(p, TraceRays)).rays
    return FramePlan(stride, spec, tuple(split), first or 0)


def single_pass(device: DevicePlan, settings: RenderSettings) -> bool:
    """Whether a subsampled frame traces all its listed pixels in one pass (``subsample_passes``)."""
    return single_listed_pass(settings.subsample_passes, device.kind)


def frame_stride(device: DevicePlan, settings: RenderSettings, width: int, height: int) -> int:
    """The stride a frame of ``settings`` is drawn with (``subsample_fit``: fitted to the device)."""
    if not settings.subsample_fit:
        return settings.subsample
    return fitted_stride(
        settings.subsample, width, height, device.kind, device.compute_units, single_pass(device, settings)
    )
