"""Named render presets from the pipeline layer (chosen by measurement: gv.runtime.presets)."""

from __future__ import annotations

from gv.runtime.presets import PRESETS
from gv.runtime.presets import preset as _preset

PRESET_NAMES = tuple(PRESETS)


def preset(name: str) -> dict[str, object]:
    """The settings of render preset ``name`` (one of ``PRESET_NAMES``: fast, balanced,
    accurate), as ``gv-render --preset`` applies them: ``RenderSettings`` fields, and
    ``filter``, the brick filter, which ``Pipeline(path, filter=...)`` takes."""
    return _preset(name)
