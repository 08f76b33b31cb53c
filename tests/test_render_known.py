"""Known-answer renders: Beer–Lambert slabs, exact coverage, linear fields across levels.

Tolerances (stated once): on PoCL, whose image filtering is exact, transmittance matches
e^(−σ·d) to 2e-5 absolute (float32 arithmetic over a few hundred steps); other devices' 8-bit
hardware filter weights get 2e-3 on the image path.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pyopencl as cl
import pytest
from helpers.trees import build_full_tree, build_level2_blocks, unit_cube_chords

from gv.cl.device import POCL_PLATFORM
from gv.cl.programs import build_source
from gv.errors import GvInputError
from gv.runtime.camera import Camera
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings

EXACT = 2e-5


def tol(ctx, filter: str) -> float:
    return EXACT if filter == "sw" or ctx.info.platform == POCL_PLATFORM else 2e-3


def converged(r: Renderer, cam: Camera, w: int, h: int, s: RenderSettings):
    result = r.render_until_converged(cam, w, h, s)
    assert result.stats.converged
    return result


@pytest.fixture(scope="module")
def slab_file(tmp_path_factory):
    # constant density 0.5 everywhere in the cube, stored as bricks over two levels
    return build_full_tree(tmp_path_factory.mktemp("slab") / "slab.gvo", lambda p: np.full(p.shape[:-1], 0.5), depth=1)


@pytest.mark.parametrize("filter", ["hw", "sw"])
@pytest.mark.parametrize("step_factor", [0.25, 1.0, 4.0])
def test_slab_transmittance_is_beer_lambert(ctx, slab_file, filter, step_factor) -> None:
    sigma_scale = 3.0
    cam = Camera((0.5, 0.5, 4.0), (0.5, 0.5, 0.0), ortho_height=0.8)
    s = RenderSettings(step_factor=step_factor, density_scale=sigma_scale, opacity_cutoff=1.0)
    with Renderer(ctx, slab_file, filter=filter) as r:
        res = converged(r, cam, 8, 8, s)
    expected = 1 - math.exp(-sigma_scale * 0.5 * 1.0)
    assert np.abs(res.rgba[..., 3] - expected).max() < tol(ctx, filter)
    # emission without a colour channel is white: premultiplied RGB equals alpha
    assert np.abs(res.rgba[..., :3] - res.rgba[..., 3:4]).max() < 1e-6
    # depth: entry at t = 3, plus the distance where the opacity reaches 0.5
    assert np.abs(res.depth - (3.0 + math.log(2) / (sigma_scale * 0.5))).max() < 1e-4


@pytest.mark.parametrize("inside", [False, True])
def test_slab_oblique_and_from_inside(ctx, slab_file, inside) -> None:
    """Every pixel's chord through the cube, perspective, grazing edges included."""
    sigma_scale = 2.0
    cam = Camera((0.5, 0.55, 0.45), (1.0, 0.9, 0.1), fov=90) if inside else Camera((1.7, 1.3, 2.1), (0.5, 0.5, 0.5))
    s = RenderSettings(density_scale=sigma_scale, opacity_cutoff=1.0, step_factor=1.0)
    with Renderer(ctx, slab_file, filter="sw") as r:
        res = converged(r, cam, 24, 20, s)
    o, d = cam.rays(24, 20)
    t0, t1 = unit_cube_chords(o, d)
    expected = 1 - np.exp(-sigma_scale * 0.5 * np.maximum(t1 - t0, 0))
    assert np.abs(res.rgba[..., 3] - expected).max() < 1e-4
    assert (t1 > t0).any() and ((t1 <= t0).any() or inside)


def test_terminal_nodes_are_integrated_in_closed_form(ctx, tmp_path) -> None:
    path = build_level2_blocks(tmp_path / "t.gvo", lambda ijk: 0.5)
    cam = Camera((1.7, 1.3, 2.1), (0.5, 0.5, 0.5))
    s = RenderSettings(density_scale=2.0, opacity_cutoff=1.0, lod_bias=0.1)  # level 2 everywhere
    o, d = cam.rays(24, 20)
    t0, t1 = unit_cube_chords(o, d)
    expected = 1 - np.exp(-1.0 * np.maximum(t1 - t0, 0))
    for runs in (False, True):
        with Renderer(ctx, path, empty_runs=runs) as r:
            res = converged(r, cam, 24, 20, s)
            trace = r.render(cam, 24, 20, s, pixel=(12, 10)).trace
        assert np.abs(res.rgba[..., 3] - expected).max() < 1e-4
        # all terminal, no sampling at all: one event per level-2 node crossed, or with runs
        # one for the whole cube of one value
        assert trace is not None and np.all(trace["event"] == 2)
        assert len(trace) == 1 if runs else 3 <= len(trace) <= 10


@pytest.mark.parametrize("filter", ["hw", "sw"])
def test_brick_aligned_cube_face_on_has_exact_coverage(ctx, tmp_path, filter) -> None:
    """The central 2×2×2 level-2 nodes are dense, the rest empty: coverage is exactly [¼, ¾]²."""
    path = build_level2_blocks(tmp_path / "c.gvo", lambda ijk: 1.0 if all(1 <= c <= 2 for c in ijk) else None)
    cam = Camera((0.5, 0.5, 3.0), (0.5, 0.5, 0.0), ortho_height=1.0)
    s = RenderSettings(density_scale=4.0, opacity_cutoff=1.0, lod_bias=0.5)  # level 2 everywhere
    with Renderer(ctx, path, filter=filter) as r:
        res = converged(r, cam, 16, 16, s)
    inside = np.zeros((16, 16), dtype=bool)
    inside[4:12, 4:12] = True
    alpha = res.rgba[..., 3]
    assert np.all(alpha[~inside] == 0.0)
    assert np.abs(alpha[inside] - (1 - math.exp(-4.0 * 0.5))).max() < 1e-5
    assert np.all(np.isinf(res.depth[~inside]))
    assert np.abs(res.depth[inside] - (2.25 + math.log(2) / 4.0)).max() < 1e-5


@pytest.mark.parametrize("filter", ["hw", "sw"])
def test_linear_field_is_exact_across_bricks_and_levels(ctx, tmp_path, filter) -> None:
    """Trilinear reproduces a linear field at every level, so any LOD blend must be exact.

    The camera is close to a corner so the level of detail sweeps 0..2 within each ray and
    across the image; a seam at a brick or level boundary would show as an error here.
    """
    lin = lambda p: 0.3 + 0.4 * p[..., 0] + 0.2 * p[..., 1] + 0.1 * p[..., 2]  # noqa: E731
    path = build_full_tree(tmp_path / "lin.gvo", lin, depth=2)
    cam = Camera((1.4, 1.2, 1.6), (0.4, 0.45, 0.5), fov=60)
    s = RenderSettings(density_scale=2.0, opacity_cutoff=1.0, lod_bias=1.5, step_factor=0.7)
    with Renderer(ctx, path, filter=filter) as r:
        res = converged(r, cam, 32, 32, s)
        trace = r.render(cam, 32, 32, s, pixel=(16, 16)).trace
    assert trace is not None
    lods = trace["lod"][trace["event"] == 0]
    assert lods.min() < 1.0 and lods.max() > 1.5, "the scene must cross level boundaries"
    o, d = cam.rays(32, 32)
    t0, t1 = unit_cube_chords(o, d)
    mid = o + d * ((t0 + t1) / 2)[..., None]
    integral = lin(mid) * np.maximum(t1 - t0, 0)  # a linear function integrates to its midpoint value
    expected = 1 - np.exp(-2.0 * integral)
    assert np.abs(res.rgba[..., 3] - expected).max() < 10 * tol(ctx, filter)


def test_nearest_level_filter_reads_one_level_and_stays_exact_on_a_linear_field(ctx, tmp_path) -> None:
    """level_filter "nearest": each sample is the level nearest the cone's (the traced lod is
    that level, a whole number, the blend's rounded), and a linear field, exact at every level,
    stays exact."""
    lin = lambda p: 0.3 + 0.4 * p[..., 0] + 0.2 * p[..., 1] + 0.1 * p[..., 2]  # noqa: E731
    path = build_full_tree(tmp_path / "lin.gvo", lin, depth=2)
    cam = Camera((1.4, 1.2, 1.6), (0.4, 0.45, 0.5), fov=60)
    blend = RenderSettings(density_scale=2.0, opacity_cutoff=1.0, lod_bias=1.5, step_factor=0.7)
    nearest = dataclasses.replace(blend, level_filter="nearest")
    with Renderer(ctx, path, filter="sw") as r:
        res = converged(r, cam, 32, 32, nearest)
        t_near = r.render(cam, 32, 32, nearest, pixel=(16, 16)).trace
        t_blend = r.render(cam, 32, 32, blend, pixel=(16, 16)).trace
    lod_near = t_near["lod"][t_near["event"] == 0]
    lod_blend = t_blend["lod"][t_blend["event"] == 0]
    assert set(np.unique(lod_near)) == {1.0, 2.0}
    assert np.any(lod_blend != np.round(lod_blend))
    # the same steps (the step follows the level sampled): the rounded blend's levels
    assert len(lod_near) > 5 and np.array_equal(lod_near[:3], np.round(lod_blend[:3]))
    o, d = cam.rays(32, 32)
    t0, t1 = unit_cube_chords(o, d)
    mid = o + d * ((t0 + t1) / 2)[..., None]
    expected = 1 - np.exp(-2.0 * lin(mid) * np.maximum(t1 - t0, 0))
    assert np.abs(res.rgba[..., 3] - expected).max() < 10 * tol(ctx, "sw")
    with pytest.raises(GvInputError, match="level-filter"):
        RenderSettings(level_filter="cubic")


@pytest.mark.parametrize("step_factor", [0.25, 1.0])
def test_march_steps_are_counted(ctx, slab_file, step_factor) -> None:
    """FrameStats.steps sums the march iterations of every ray: through the slab's unit chord at
    its finest level (voxels of 1/8), a step factor f takes 8/f steps a ray; a view that misses
    the object takes none."""
    cam = Camera((0.5, 0.5, 4.0), (0.5, 0.5, 0.0), ortho_height=0.8)
    s = RenderSettings(step_factor=step_factor, density_scale=3.0, opacity_cutoff=1.0)
    with Renderer(ctx, slab_file, filter="sw") as r:
        res = converged(r, cam, 8, 8, s)
        away = r.render(Camera((0.5, 0.5, 4.0), (0.5, 0.5, 8.0), ortho_height=0.8), 8, 8, s)
    per_ray = 8 / step_factor
    assert 64 * per_ray <= res.stats.steps <= 64 * (per_ray + 1)
    assert away.stats.steps == 0


def test_the_wide_step_count_carries(ctx) -> None:
    """The frame's step count is two 32-bit words added with a carry (kernels/gv_common.h): adds
    that pass 2^32 carry into the high word, exactly."""
    source = '#include "gv_common.h"\n__kernel void add(__global uint *c, uint v) { gv_add_wide(c, v); }'
    program = build_source(ctx, source, "wide")
    counts = np.array([0xFFFF_0000, 7], dtype=np.uint32)
    buf = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR, hostbuf=counts)
    program.add(ctx.queue, (4096,), None, buf, np.uint32(1000))
    cl.enqueue_copy(ctx.queue, counts, buf)
    assert int(counts[0]) + (int(counts[1]) << 32) == 0xFFFF_0000 + (7 << 32) + 4096 * 1000
