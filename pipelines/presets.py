"""Named render presets from the pipeline layer (chosen by measurement: gv.runtime.presets)."""

from __future__ import annotations

from gv.runtime.presets import PRESETS, Preset
from gv.runtime.presets import preset as _preset

PRESET_NAMES = tuple(PRESETS)


def preset(name: str) -> Preset:
    """Render preset ``name`` (one of ``PRESET_NAMES``: fast, balanced, accurate), as
    ``gv-render --preset`` applies it: ``preset(name).settings(**overrides)`` is its
    ``RenderSettings``, ``preset(name).knobs`` the fields it sets, ``preset(name).pool`` the
    pool options (the brick filter) that ``Pipeline(path, preset=name)`` takes from it."""
    return _preset(name)
