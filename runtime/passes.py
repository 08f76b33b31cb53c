"""The passes of a frame (runtime/plan.py FramePlan), each named as its launches are timed."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TraceRays:
    """Rays of a grid of pixels ``stride`` apart ("render"), or of the pixels a subsampled
    frame listed ("render_list", ``rays`` None: counted on the device, the count kept in
    ``count_slot``); ``segments`` > 1: each ray traced as that many segments (runtime/segments.py)."""

    name: str
    global_size: tuple[int, int]
    stride: int
    rays: int | None
    count_slot: int = 0
    segments: int = 1

    @property
    def listed(self) -> bool:
        return self.rays is None


@dataclass(frozen=True)
class ClearList:
    """Empty the subsampler's list of pixels to trace."""

    name: str = "clear_list"


@dataclass(frozen=True)
class Fill:
    """Fill the pixels ``half`` apart between traced ones, listing those to trace
    (kernels/render_fill.cl fill_level); ``half`` 0: every level of a stride ``1 << levels``
    in one launch (fill_levels)."""

    half: int
    levels: int
    global_size: tuple[int, int]
    local_size: tuple[int, int]
    name: str = "render_fill"


@dataclass(frozen=True)
class CountListed:
    """Read back the counts of the ``lists`` listed passes with the frame's other results."""

    lists: int
    name: str = "count_listed"


Pass = TraceRays | ClearList | Fill | CountListed
