"""Refinement of long steps, checked from the pixel traces: every long step the kernel kept obeys
its rule, T * |exp(-sigma_prev * ds) - exp(-sigma * ds)| <= tau (kernels/render.cl), with sigma_prev
the extinction of the event before it (0 after empty nodes and zero blocks, the constant after a
terminal node), recomputed here in float64 from what the trace recorded."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.trees import bricks_above

from gv.format.builder import OctreeBuilder
from gv.format.channels import BrickLayout, Channel
from gv.runtime.camera import Camera, orbit
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.runtime.structs import EV_EMPTY, EV_SAMPLE, EV_TERMINAL, EV_ZERO
from gv.tools.hypertexture import HypertextureParams, bake

TAU = 0.05  # GV_REFINE_TAU
LONG_ABOVE = 2.0  # GV_LONG_STEPS_ABOVE: steps of more voxels than this are refined
DENSITY_SCALE = 10.0
STEP = 8.0  # the step factor of every render here: long steps


@pytest.fixture(scope="module")
def torus(ctx, tmp_path_factory):
    path = tmp_path_factory.mktemp("refine") / "torus.gvo"
    bake(ctx, HypertextureParams(max_depth=4), path)
    return path


def check_trace(trace: np.ndarray, voxel0: float) -> tuple[int, int]:
    """(long steps checked, steps shorter than the step factor's) of one ray; fails on a kept
    long step that breaks the rule. voxel0: the voxel size at level 0 (size / brick side)."""
    checked = shortened = 0
    sigma_prev, transmittance = 0.0, 1.0
    for e in trace:
        ds = float(e["dt"])
        if e["event"] == EV_SAMPLE:
            sigma = max(float(e["density"]), 0.0) * DENSITY_SCALE
            voxel = voxel0 / 2.0 ** min(float(e["lod"]), float(e["level"]))
            if ds > LONG_ABOVE * voxel * (1 + 1e-4):
                change = transmittance * abs(math.exp(-sigma_prev * ds) - math.exp(-sigma * ds))
                assert change <= TAU + 1e-4, (e, sigma_prev, transmittance, change)
                checked += 1
            if ds < 0.75 * STEP * voxel:
                shortened += 1
        elif e["event"] == EV_TERMINAL:
            sigma = max(float(e["density"]), 0.0) * DENSITY_SCALE
        else:  # empty nodes and zero blocks hold nothing
            assert e["event"] in (EV_EMPTY, EV_ZERO)
            sigma = 0.0
        sigma_prev = sigma
        transmittance = 1.0 - float(e["opacity"])
    return checked, shortened


@pytest.mark.parametrize("lod_bias, cutoff", [(0.7, 0.95), (0.25, 0.98)])
def test_kept_long_steps_obey_the_refinement_rule(ctx, torus, lod_bias, cutoff) -> None:
    s = RenderSettings(
        density_scale=DENSITY_SCALE, step_factor=STEP, lod_bias=lod_bias, opacity_cutoff=cutoff, level_filter="nearest"
    )
    checked = shortened = rays = 0
    with Renderer(ctx, torus, filter="sw") as r:
        voxel0 = r.gvo.size / r.gvo.layout.brick_res
        for view in [(3.0, 30.0, 35.0), (2.4, 150.0, 5.0)]:
            cam = orbit(*view)
            r.render_until_converged(cam, 32, 32, s)
            for x in range(2, 32, 4):
                for y in range(2, 32, 4):
                    trace = r.render(cam, 32, 32, s, pixel=(x, y)).trace
                    if trace is None or len(trace) == 0:
                        continue
                    c, sh = check_trace(trace, voxel0)
                    checked, shortened, rays = checked + c, shortened + sh, rays + 1
    # the views cross the shell: many long steps kept, and some taken again shorter
    assert rays > 20 and checked > 50 and shortened > 10, (rays, checked, shortened)


def build_terminal_checkerboard(path):
    """Level-2 leaves (a 4^3 grid of 8^3-voxel nodes) alternately terminal (a constant density
    of 0.1) and bricks of a wavy density in 0..0.5: rays go through both, one after the other."""

    def wavy(pts: np.ndarray) -> np.ndarray:
        return (0.25 + 0.25 * np.sin(9.0 * pts[..., 0]) * np.cos(7.0 * pts[..., 1] + 5.0 * pts[..., 2])).astype(
            np.float32
        )

    with OctreeBuilder(path, BrickLayout(8, 1, (Channel("density", "f32", 1),)), origin=(0.0, 0.0, 0.0), size=1.0) as b:
        for leaf in bricks_above(b, wavy, 2):
            if sum(b.coords(leaf)) % 2:
                b.set_terminal(leaf, {"density": 0.1})
            else:
                b.set_brick(leaf, {"density": wavy(b.voxel_centers(leaf))})
        return b.finish({"tool": "test"})


def test_long_steps_after_terminal_nodes_obey_the_rule(ctx, tmp_path) -> None:
    """After a terminal node the test compares with the terminal's extinction, not with that of
    the sample before it (which a step of the same length could otherwise reuse)."""
    path = build_terminal_checkerboard(tmp_path / "checker.gvo")
    s = RenderSettings(
        density_scale=DENSITY_SCALE, step_factor=STEP, lod_bias=0.25, opacity_cutoff=1.0, level_filter="nearest"
    )
    checked = terminals = 0
    with Renderer(ctx, path, filter="sw") as r:
        voxel0 = r.gvo.size / r.gvo.layout.brick_res
        for eye in [(2.2, 1.7, 1.3), (-1.1, 1.9, 2.4)]:
            cam = Camera(eye, (0.5, 0.5, 0.5), fov=35)
            r.render_until_converged(cam, 24, 24, s)
            for x in range(1, 24, 3):
                for y in range(1, 24, 3):
                    trace = r.render(cam, 24, 24, s, pixel=(x, y)).trace
                    if trace is not None and len(trace):
                        checked += check_trace(trace, voxel0)[0]
                        terminals += int((trace["event"] == EV_TERMINAL).sum())
    assert checked > 100 and terminals > 50, (checked, terminals)
