"""The device plan (made once with the renderer) and the frame plan (a list of named passes,
walked by Renderer.render): what each frame launches, in order, decided in one place."""

from __future__ import annotations

import dataclasses

import pytest

from gv.runtime.passes import ClearList, CountListed, Fill, TraceRays
from gv.runtime.plan import frame_plan
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings

S = RenderSettings(density_scale=6.0)


def names(plan) -> list[str]:
    return [p.name + ("*" if isinstance(p, TraceRays) and p.segments > 1 else "") for p in plan.passes]


@pytest.fixture
def renderer(ctx, blob_file):
    with Renderer(ctx, blob_file) as r:
        yield r


def plan(r: Renderer, settings: RenderSettings, size=(41, 33), device=None, pixel=False):
    return frame_plan(
        device or r.plan, settings, *size, r.local_size, traced_pixel=pixel, bvh=False, subsampler=r._subsampler
    )


def test_the_device_plan_is_the_cpus(renderer) -> None:
    p = renderer.plan
    assert p.kind == "cpu" and p.filter == "sw" and p.zero_blocks and not p.specialize
    assert renderer.programs.defines.keys() >= {"GV_HALF_BITS", "GV_SPREAD_LIST"}
    assert "GV_LOCAL_COUNTERS" not in renderer.programs.defines


def test_a_traced_frame_is_one_pass(renderer) -> None:
    fp = plan(renderer, S)
    assert names(fp) == ["render"] and fp.stride == 1 and fp.first_rays == 41 * 33 and fp.defines == {}


def test_a_subsampled_frame_level_by_level(renderer) -> None:
    fp = plan(renderer, dataclasses.replace(S, subsample=4, subsample_passes="levels"))
    assert names(fp) == ["render", *["clear_list", "render_fill", "render_list"] * 2, "count_listed"]
    fills = [p for p in fp.passes if isinstance(p, Fill)]
    assert [f.half for f in fills] == [2, 1]
    assert fp.first_rays == 11 * 9 and fp.passes[-1] == CountListed(2)


def test_a_subsampled_frame_in_one_listed_pass(renderer) -> None:
    s = dataclasses.replace(S, subsample=8, subsample_passes="single")
    assert names(plan(renderer, s)) == ["render", "clear_list", "render_fill", "render_list", "count_listed"]
    renderer._subsampler().all_levels = None  # a device whose work groups cannot hold a tile
    fp = plan(renderer, s)
    assert names(fp) == ["render", "clear_list", *["render_fill"] * 3, "render_list", "count_listed"]
    assert sum(isinstance(p, ClearList) for p in fp.passes) == 1


def test_a_gpu_splits_the_passes_too_small_to_fill_it(renderer) -> None:
    gpu = dataclasses.replace(renderer.plan, kind="gpu", compute_units=132, specialize=True)
    auto = dataclasses.replace(S, ray_segments=0, level_filter="nearest")
    fp = plan(renderer, auto, device=gpu)
    assert names(fp) == ["render*"] and fp.passes[0].segments == 8  # type: ignore[union-attr]
    assert fp.defines == {"GV_ONLY_NEAREST": 1, "GV_UNLIT": 1, "GV_NO_TRACE": 1, "GV_NO_BVH": 1}
    assert names(plan(renderer, auto, device=gpu, pixel=True)) == ["render"]  # a traced ray is whole
    assert names(plan(renderer, auto, size=(1920, 1080), device=gpu)) == ["render"]  # it fills the device
    assert names(plan(renderer, auto)) == ["render"]  # CPUs trace whole rays
    sub = dataclasses.replace(auto, subsample=4)  # one listed pass on a GPU, split (counted on the device)
    assert names(plan(renderer, sub, size=(1920, 1080), device=gpu)) == [
        "render",
        "clear_list",
        "render_fill",
        "render_list*",
        "count_listed",
    ]
