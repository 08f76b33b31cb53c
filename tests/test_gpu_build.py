"""The render kernel as GPUs build it, run here: the frames of the CPU build, exactly.

GPUs build render.cl with per-work-group counters (GV_LOCAL_COUNTERS), halves read by
vload_half rather than decoded with integer operations (no GV_HALF_BITS), the subsampled
frame's list packed into the first work groups (no GV_SPREAD_LIST) and no zero-block jumps
(runtime/plan.py DevicePlan), and draw each frame with a build for its settings
(runtime/specialize.py). CI has no GPU, so these paths are built on PoCL too, and every frame,
counter and request must agree with the CPU build's.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gv.runtime.camera import Camera
from gv.runtime.plan import DevicePlan
from gv.runtime.presets import preset
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.tools.hypertexture import HypertextureParams, bake
from gv.tools.noise import FractalParams

CPU_ONLY = ("GV_HALF_BITS", "GV_SPREAD_LIST")


@pytest.fixture(scope="module")
def torus(ctx, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("gpu-build") / "torus.gvo"
    params = HypertextureParams(noise=FractalParams(seed=3, octaves=6, persistence=0.5), brick=8)
    bake(ctx, params, path, depth=3)
    return path


def gpu_plan(r: Renderer, specialized: bool) -> DevicePlan:
    """The renderer's device plan with a GPU's build flags; ``specialized``: a build for each
    frame's settings, as GPUs draw them (runtime/specialize.py)."""
    return dataclasses.replace(r.plan, local_counters=True, half_bits=False, spread_list=False, specialize=specialized)


def frames(ctx, path: Path, settings: RenderSettings, gpu: bool, specialized: bool = False) -> list:
    """Every frame from a cold cache until it converges, then one more (the warm one);
    ``specialized``: the GPU build for the settings' frames."""
    cam = Camera((2.2, 1.3, 2.6), (0.0, 0.0, 0.0), fov=40)
    with Renderer(ctx, path, filter="sw", zero_blocks=False, cache_mb=64, specialize=False) as r:
        if gpu:
            r.use_plan(gpu_plan(r, specialized))
            assert not set(CPU_ONLY) & set(r.programs.defines) and r.programs.defines["GV_LOCAL_COUNTERS"] == 1
        out = [r.render(cam, 45, 37, settings) for _ in range(12)]
    assert out[-1].stats.converged
    return out


@pytest.mark.parametrize(
    "settings",
    [
        RenderSettings(density_scale=20.0, light=(0.5, 0.8, 0.3)),
        preset("fast").settings(density_scale=20.0),
    ],
    ids=["defaults lit", "fast preset (subsampled)"],
)
@pytest.mark.parametrize("specialized", [False, True], ids=["one build", "built for the settings"])
def test_the_gpu_build_draws_what_the_cpu_build_draws(ctx, torus, settings, specialized) -> None:
    cpu, gpu = frames(ctx, torus, settings, False), frames(ctx, torus, settings, True, specialized)
    for a, b in zip(cpu, gpu, strict=True):
        for field in ("hits", "misses", "steps", "rays", "requests", "uploads"):
            assert getattr(a.stats, field) == getattr(b.stats, field), field
        np.testing.assert_array_equal(a.rgba, b.rgba)
        np.testing.assert_array_equal(a.depth, b.depth)
    assert cpu[0].stats.misses > 0 and cpu[-1].stats.misses == 0  # cold, then converged
    assert cpu[-1].stats.steps > 0 and (cpu[-1].rgba[..., 3] > 0.5).mean() > 0.1
