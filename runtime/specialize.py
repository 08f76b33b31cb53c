"""Render kernels built for a frame's settings: code the settings never run left out.

The render kernel reads most settings at run time, so one build draws every frame. Some of
them decide whole stretches of the march: the second brick sample of a blended level, the
shading's six extra reads, the --pixel ray's trace records, the BVH's traversal. A frame
whose settings leave them unused can be drawn by a build without them (kernels/render.cl,
GV_ONLY_NEAREST, GV_UNLIT, GV_NO_TRACE, GV_NO_BVH), which draws the same pixels bit for bit.
On an H200 the presets' build holds 80 registers where the one build holds 127, so a compute
unit holds more rays at once: frames that fill the device took 17-19 % less time, passes
bound by their longest ray 1-5 % (bench/RESULTS.md). On PoCL the builds were within the
run-to-run spread, so CPUs keep one build (and compile one program) unless asked.
"""

from __future__ import annotations

import pyopencl as cl

from gv.cl.device import GvContext
from gv.cl.programs import build
from gv.runtime.settings import RenderSettings


def specializes(setting: bool | None, kind: str) -> bool:
    """Whether a renderer builds for each frame's settings (``None``: on GPUs only)."""
    return kind == "gpu" if setting is None else setting


def frame_defines(settings: RenderSettings, *, traced_pixel: bool, bvh: bool) -> dict[str, int]:
    """The build options of kernels/render.cl that a frame of ``settings`` can be drawn with:
    ``traced_pixel`` when the frame traces a --pixel ray, ``bvh`` when its instances are drawn
    through a BVH."""
    d: dict[str, int] = {}
    if settings.level_filter == "nearest":
        d["GV_ONLY_NEAREST"] = 1
    if settings.light is None:
        d["GV_UNLIT"] = 1
    if not traced_pixel:
        d["GV_NO_TRACE"] = 1
    if not bvh:
        d["GV_NO_BVH"] = 1
    return d


class RenderPrograms:
    """Every build of kernels/render.cl for one renderer, each made once (gv/cl/programs.py
    caches the programs per context, this the kernels): ``defines`` (the pool's and the
    device's flags), with a frame's defines (frame_defines) or not, whole or split rays."""

    def __init__(self, ctx: GvContext, defines: dict[str, object]) -> None:
        self.ctx = ctx
        self.defines = defines
        self._kernels: dict[tuple[tuple[str, int], ...], cl.Kernel] = {}

    def kernel(self, spec: dict[str, int] | None = None, *, split: bool = False) -> cl.Kernel:
        """The ``render`` kernel for a frame's defines (None or empty: every frame's build);
        ``split``: the build that traces rays as segments (runtime/segments.py)."""
        key = tuple(sorted(((spec or {}) | ({"GV_SPLIT_RAYS": 1} if split else {})).items()))
        if key not in self._kernels:
            self._kernels[key] = cl.Kernel(build(self.ctx, "render.cl", self.defines | dict(key)), "render")
        return self._kernels[key]
