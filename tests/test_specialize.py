"""Render kernels built for a frame's settings (runtime/specialize.py) draw the same frames.

A build that leaves out what a frame's settings never run must change no pixel, no depth and
no count: each case here draws one frame with the renderer's one build and with the build for
its settings, and asserts them bit for bit equal (RGBA, depth, march steps, hits), over the
settings that pick a build: the level filter, a light, a --pixel ray, instances looped over or
through a BVH, whole and split rays, traced and subsampled.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import views
from helpers.views import CAM, grid

import gv.runtime.segments as segments_module
from gv.runtime.camera import Camera
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.runtime.specialize import frame_defines, specializes

BASE = RenderSettings(density_scale=6.0, step_factor=0.5)


def test_the_build_follows_the_settings() -> None:
    assert specializes(None, "gpu") and not specializes(None, "cpu")
    assert specializes(True, "cpu") and not specializes(False, "gpu")
    plain = frame_defines(BASE, traced_pixel=False, bvh=False)
    assert plain == {"GV_UNLIT": 1, "GV_NO_TRACE": 1, "GV_NO_BVH": 1}  # BASE blends two levels
    nearest = dataclasses.replace(BASE, level_filter="nearest", light=(0.0, 1.0, 0.0))
    assert frame_defines(nearest, traced_pixel=True, bvh=True) == {"GV_ONLY_NEAREST": 1}


def both_builds(ctx, path, settings, *, cam=CAM, size=(41, 33), pixel=None, instances=None, bvh=True):
    """The frame drawn with the one build, then with the build for its settings."""
    frames = []
    for specialize in (False, True):
        with Renderer(ctx, path, cache_mb=64, specialize=specialize) as r:
            if instances is not None:
                r.set_instances(instances, bvh=bvh)
            r.render_until_converged(cam, *size, settings)
            frames.append(r.render(cam, *size, settings, pixel=pixel))
    return frames


def assert_same(a, b) -> None:
    np.testing.assert_array_equal(a.rgba, b.rgba)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert (a.stats.steps, a.stats.hits, a.stats.misses) == (b.stats.steps, b.stats.hits, b.stats.misses)
    assert np.isfinite(a.rgba).all()


SETTINGS = {
    "linear": BASE,
    "nearest": dataclasses.replace(BASE, level_filter="nearest"),
    "nearest long steps": dataclasses.replace(BASE, level_filter="nearest", step_factor=8.0, lod_bias=0.5),
    "lit": dataclasses.replace(BASE, level_filter="nearest", light=(0.3, 0.9, 0.3)),
    "subsampled": dataclasses.replace(BASE, level_filter="nearest", subsample=4, subsample_tolerance=0.3),
    "split": dataclasses.replace(BASE, level_filter="nearest", ray_segments=4),
}


@pytest.mark.parametrize("case", list(SETTINGS))
def test_a_frame_is_the_same_with_its_own_build(ctx, blob_file, case, monkeypatch) -> None:
    # work items enough to split every pass of this small frame on any device
    monkeypatch.setattr(segments_module, "SEGMENT_ITEMS_PER_COMPUTE_UNIT", 1 << 14)
    assert_same(*both_builds(ctx, blob_file, SETTINGS[case]))


def test_the_pixel_ray_keeps_its_trace(ctx, blob_file) -> None:
    s = SETTINGS["nearest long steps"]
    plain, own = both_builds(ctx, blob_file, s, pixel=(20, 16))
    assert_same(plain, own)
    assert plain.trace is not None and len(plain.trace) > 0
    np.testing.assert_array_equal(plain.trace, own.trace)


@pytest.mark.parametrize("bvh", [False, True])
def test_instances_are_the_same_with_its_own_build(ctx, sphere, bvh) -> None:
    s = dataclasses.replace(views.SETTINGS, level_filter="nearest")
    cam = Camera((1.5, 1.1, 4.2), (0.0, 0.0, 0.0), fov=40.0)  # the whole grid in view
    plain, own = both_builds(ctx, sphere, s, cam=cam, instances=grid(2, 1.2), bvh=bvh)
    assert_same(plain, own)
    assert (plain.rgba[..., 3] > 0.5).mean() > 0.1  # the instances are drawn
