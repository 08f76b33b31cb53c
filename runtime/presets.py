"""Named render presets: ``gv-render --preset fast|balanced|accurate``, ``Pipeline(path,
preset=...)``, ``render.preset`` in scene files.

A preset is one frozen object: the pool options it sets (the brick filter, which the renderer
takes when it is made) and the ``RenderSettings`` fields it sets (``knobs``). Whatever a caller
gives explicitly overrides the preset, whatever the order it is given in. Each preset is the
fastest configuration of the trade-off sweep (pipelines/tradeoff.py, ``bench/bench_tradeoff.py``)
whose worst PSNR against the analytic reference reaches its target; the figures that chose them
are in bench/RESULTS.md and docs/GUIDE.md (its table is ``python -m gv.runtime.presets
--markdown``).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from gv.errors import GvInputError
from gv.runtime.settings import FILTERS, RenderSettings


@dataclass(frozen=True)
class Preset:
    """Pool options and render settings, chosen together."""

    name: str
    target: str  # what it was chosen to reach (worst PSNR over the sweep's views)
    knobs: Mapping[str, Any]  # RenderSettings fields: RenderSettings(**preset.knobs)
    filter: str = "auto"  # the brick filter, a pool option (runtime/cache.py resolve_filter)
    pool: Mapping[str, Any] = field(init=False)  # every pool option: Renderer(..., **preset.pool)

    def __post_init__(self) -> None:
        if self.filter not in FILTERS:
            raise ValueError(f"preset {self.name}: filter {self.filter!r}")
        object.__setattr__(self, "knobs", MappingProxyType(dict(self.knobs)))
        object.__setattr__(self, "pool", MappingProxyType({"filter": self.filter}))
        RenderSettings(**self.knobs)  # a preset names only settings that exist, with valid values

    def settings(self, **overrides: Any) -> RenderSettings:
        """The preset's settings, ``overrides`` (RenderSettings fields) taking precedence."""
        return RenderSettings(**{**self.knobs, **overrides})


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset(
            "fast",
            "31 dB",
            {
                "step_factor": 8.0,
                "lod_bias": 0.5,
                "opacity_cutoff": 0.98,
                "level_filter": "nearest",
                "subsample": 4,
                "subsample_tolerance": 0.3,
                "subsample_depth_tolerance": 0.1,
                "subsample_fit": True,  # on GPUs subsampling pays only where the frame fills the device
                "ray_segments": 0,  # split where a pass cannot fill a GPU (whole rays on CPUs)
            },
        ),
        Preset(
            "balanced",
            "38 dB",
            {
                "step_factor": 8.0,
                "lod_bias": 0.25,
                "opacity_cutoff": 0.98,
                "level_filter": "nearest",
                "ray_segments": 0,
            },
        ),
        Preset(
            "accurate",
            "45 dB",
            {
                "step_factor": 2.0,
                "lod_bias": 0.25,
                "opacity_cutoff": 0.995,
                "level_filter": "nearest",
                "ray_segments": 0,
            },
        ),
    )
}


def preset(name: str) -> Preset:
    if name not in PRESETS:
        raise GvInputError(f"unknown preset {name!r} (one of {', '.join(PRESETS)})")
    return PRESETS[name]


def settings_for(name: str | None, **given: Any) -> RenderSettings:
    """RenderSettings of preset ``name`` (the defaults where None), the fields ``given`` overriding it."""
    return preset(name).settings(**given) if name is not None else RenderSettings(**given)


def pool_for(name: str | None, **given: Any) -> dict[str, Any]:
    """The pool options of preset ``name`` (the renderer's defaults where None), those ``given``
    and not None overriding them: keyword arguments for ``Renderer``."""
    pool = dict(preset(name).pool) if name is not None else {"filter": "auto"}
    pool.update({k: v for k, v in given.items() if v is not None})
    return pool


def markdown_table() -> str:
    """The presets as docs/GUIDE.md shows them (tests/test_presets.py checks the guide's copy)."""
    d = RenderSettings()
    rows = ["| preset | target | step | LOD bias | cutoff | levels | subsample | ray segments | filter |"]
    rows.append("|---|---|---|---|---|---|---|---|---|")
    for p in PRESETS.values():
        s = p.settings()
        sub = (
            "none"
            if s.subsample == 1
            else f"{s.subsample} / {s.subsample_tolerance:g} / {s.subsample_depth_tolerance:g}"
        )
        if s.subsample > 1 and s.subsample_fit != d.subsample_fit:
            sub += ", fit"
        segments = "auto" if s.ray_segments == 0 else str(s.ray_segments)
        rows.append(
            f"| {p.name} | {p.target} | {s.step_factor:g} | {s.lod_bias:g} | {s.opacity_cutoff:g} | "
            f"{s.level_filter} | {sub} | {segments} | {p.filter} |"
        )
    return "\n".join(rows)


if __name__ == "__main__":
    if sys.argv[1:] != ["--markdown"]:
        raise SystemExit("usage: python -m gv.runtime.presets --markdown")
    print(markdown_table())
