"""Render settings: every speed-for-accuracy knob of the cone tracer, named and checked.

| setting | meaning |
|---|---|
| step_factor | step over the voxel size of the level sampled (smaller: slower, more exact; above 2: crosses bricks) |
| lod_bias | voxel size sought = cone diameter × lod_bias (> 1: coarser levels, faster, blurrier) |
| level_filter | "linear": blend the two levels about that size (no popping); "nearest": the nearest (half the reads) |
| opacity_cutoff | stop a ray once its opacity reaches this (1: never stop early) |
| density_scale | extinction σ = density × density_scale, in 1 / model units |
| depth_threshold | depth = first distance where the opacity reaches this |
| light | unit direction towards a directional light, or None (emission only) |
| ambient | unlit fraction of the emission when lit |
| subsample | rays through one pixel in subsample² first, the rest filled where neighbours agree (1: all traced) |
| subsample_tolerance | how far (each RGBA component) neighbours may differ for a pixel to be filled, not traced |
| subsample_depth_tolerance | how far neighbours' depths may differ, relative to the nearest, for the same |
| subsample_fit | on a GPU, no subsampling for a frame too small to fill the device (runtime/subsample.py) |
| subsample_passes | listed pixels traced level by level ("levels") or in one pass ("single"); "auto": single on GPUs |
| ray_segments | rays of a pass too small for a GPU traced as up to this many segments (1: whole; 0: auto) |
| max_level | deepest level used (None: the file's deepest) |
| max_steps | bound on the steps of one ray |
| max_uploads | bricks uploaded per frame at most (None: as many as there are free slots) |
| max_upload_bytes | brick bytes uploaded per frame at most, one brick at least (None: no bound) |
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gv.errors import GvInputError

SUBSAMPLES = (1, 2, 4, 8)  # pixels between a subsampled frame's first rays (runtime/subsample.py)

SUBSAMPLE_PASSES = ("auto", "levels", "single")  # when a subsampled frame traces its listed pixels
LEVEL_FILTERS = ("linear", "nearest")
MAX_RAY_SEGMENTS = 16
FILTERS = ("auto", "hw", "sw")  # brick filters: runtime/cache.py resolve_filter


@dataclass(frozen=True)
class RenderSettings:
    step_factor: float = 0.5
    lod_bias: float = 1.0
    level_filter: str = "linear"
    opacity_cutoff: float = 0.995
    density_scale: float = 10.0
    depth_threshold: float = 0.5
    light: tuple[float, float, float] | None = None
    ambient: float = 0.3
    subsample: int = 1
    subsample_tolerance: float = 0.05
    subsample_depth_tolerance: float = 0.05
    subsample_fit: bool = False
    subsample_passes: str = "auto"
    ray_segments: int = 1
    max_level: int | None = None
    max_steps: int = 1 << 16
    max_uploads: int | None = None
    max_upload_bytes: int | None = None

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, why: str) -> None:
            if not ok:
                value = getattr(self, name)
                # a string with a newline or a control character is quoted: the error stays one line
                shown = repr(value) if isinstance(value, str) and not value.isprintable() else value
                raise GvInputError(f"{name.replace('_', '-')} {shown}: {why}")

        finite = math.isfinite
        check("step_factor", finite(self.step_factor) and 1e-4 <= self.step_factor <= 64, "must be in [1e-4, 64]")
        check("lod_bias", finite(self.lod_bias) and 1e-6 <= self.lod_bias <= 1e6, "must be in [1e-6, 1e6]")
        check("level_filter", self.level_filter in LEVEL_FILTERS, f"must be one of {', '.join(LEVEL_FILTERS)}")
        check("opacity_cutoff", 0 < self.opacity_cutoff <= 1, "must be in (0, 1]")
        check("density_scale", finite(self.density_scale) and self.density_scale >= 0, "must be finite, >= 0")
        check("depth_threshold", 0 < self.depth_threshold < 1, "must be in (0, 1)")
        check("ambient", 0 <= self.ambient <= 1, "must be in [0, 1]")
        check("subsample", self.subsample in SUBSAMPLES, f"must be one of {', '.join(map(str, SUBSAMPLES))}")
        check("subsample_tolerance", 0 <= self.subsample_tolerance <= 1, "must be in [0, 1]")
        check("subsample_depth_tolerance", 0 <= self.subsample_depth_tolerance <= 1, "must be in [0, 1]")
        check(
            "subsample_passes",
            self.subsample_passes in SUBSAMPLE_PASSES,
            f"must be one of {', '.join(SUBSAMPLE_PASSES)}",
        )
        check("ray_segments", 0 <= self.ray_segments <= MAX_RAY_SEGMENTS, f"must be in 0..{MAX_RAY_SEGMENTS}")
        check("max_steps", 1 <= self.max_steps <= 1 << 24, "must be in 1..2^24")
        check("max_level", self.max_level is None or 0 <= self.max_level <= 16, "must be in 0..16")
        check("max_uploads", self.max_uploads is None or self.max_uploads >= 1, "must be >= 1")
        check("max_upload_bytes", self.max_upload_bytes is None or self.max_upload_bytes >= 1, "must be >= 1")
        if self.light is not None:
            n = math.hypot(*(float(c) for c in self.light))  # no overflow for a component of 1e300
            check("light", finite(n) and n > 0, "must be a non-zero finite direction")
            object.__setattr__(self, "light", tuple(float(c) / n for c in self.light))
