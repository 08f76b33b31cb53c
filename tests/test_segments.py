"""Rays split into segments (runtime/segments.py): the whole ray's picture, the exact depth.

Bounds stated here: through a uniform slab (terminal nodes, composited in closed form) a split
ray's colour, transmittance e^(-sigma d) and depth equal the whole ray's to float32 rounding,
also where the depth lies in a segment behind another (read off its optical-depth rungs, exact
within one extinction); through a varying field each segment's steps fall elsewhere, and a
split frame stays within 0.01 of the whole frame's RGBA (step 0.5 voxel) and within 1 % of its
depths where they are well posed (opacity not within 0.05 of the threshold), as close to a fine
march's depths as the whole frame's, and with steps of 8 voxels errs no more than it;
a pass with more rays than work items traces whole rays, bit for bit the unsplit frame; at
the stability matrix's extremes (scales 1e-4 and 1e4, a volume 1e5 from the origin, the camera
inside a brick or on its corner, an opaque cube up to sigma 1e7) a split frame keeps the whole
rays' bounds, with no NaN or Inf pixel.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import stability
from helpers.trees import DENSITY32, build_full_tree
from helpers.views import CAM, frame, grid, matrix

import gv.runtime.segments as segments_module
from gv.errors import GvInputError
from gv.format.builder import OctreeBuilder
from gv.format.channels import BrickLayout
from gv.pipelines.cli_render import build_parser
from gv.pipelines.reference import reference_gvo
from gv.runtime.camera import Camera
from gv.runtime.cli import settings_from
from gv.runtime.instances import Instance
from gv.runtime.renderer import Renderer
from gv.runtime.segments import ray_segments
from gv.runtime.settings import RenderSettings

# the scenes of the subsampling and instancing tests


@pytest.fixture(autouse=True)
def room_to_split(monkeypatch):
    """Work items enough to split every frame here on any device (a split pass has as many
    as the device's compute units times this)."""
    monkeypatch.setattr(segments_module, "SEGMENT_ITEMS_PER_COMPUTE_UNIT", 1 << 14)


BASE = RenderSettings(density_scale=6.0, step_factor=0.5)  # test_subsample's BASE


def assert_close_to(split, whole, rgba_tol: float = 0.01, depth_rel: float = 0.01, opacity=None) -> None:
    """RGBA within rgba_tol; the depth within depth_rel where it is well posed: where the
    volume's opacity (``opacity``, else the frame's alpha) ends near the depth threshold (0.5),
    the distance where it reaches it moves far for a small change of opacity (a whole ray's at
    step 0.5 is 0.004 off a fine march there, against 5e-4 elsewhere)."""
    assert "render_resolve" in split.stats.kernels and "render_resolve" not in whole.stats.kernels
    assert np.isfinite(split.rgba).all()
    assert np.abs(split.rgba - whole.rgba).max() <= rgba_tol
    posed = np.abs((whole.rgba[..., 3] if opacity is None else opacity) - 0.5) > 0.05
    hit = np.isfinite(whole.depth) & posed
    assert np.array_equal(np.isfinite(split.depth) & posed, hit)
    assert (np.abs(split.depth[hit] - whole.depth[hit]) <= depth_rel * whole.depth[hit]).all()
    assert hit.sum() > 20


@pytest.mark.parametrize("segments", [2, 3, 8])
def test_a_slab_split_is_the_whole_ray_and_its_exact_depth(ctx, slab_file, segments: int) -> None:
    # rays along z through the unit cube of density 0.5: a chord of 1, transmittance e^-1.5;
    # the depth threshold 0.5 is reached at ln 2 / 1.5 = 0.462 into it, in a segment behind the
    # first for every split here (the first ends at 1/2, 1/3, 1/8 of the chord)
    cam = Camera((0.5, 0.5, 4.0), (0.5, 0.5, 0.0), ortho_height=0.8)
    s = RenderSettings(density_scale=3.0, opacity_cutoff=1.0, depth_threshold=0.5)
    with Renderer(ctx, slab_file, filter="sw") as r:
        whole = frame(r, cam, 16, 16, s)
        split = frame(r, cam, 16, 16, dataclasses.replace(s, ray_segments=segments))
    assert "render_resolve" in split.stats.kernels and "render_resolve" not in whole.stats.kernels
    np.testing.assert_allclose(split.rgba[..., 3], 1.0 - math.exp(-1.5), atol=2e-6)
    np.testing.assert_allclose(split.rgba, whole.rgba, atol=2e-6)
    np.testing.assert_allclose(split.depth, 3.0 + math.log(2.0) / 1.5, rtol=1e-5)
    np.testing.assert_allclose(split.depth, whole.depth, rtol=1e-6)


@pytest.mark.parametrize("segments", [2, 4, 8, 16])
def test_a_varying_field_split_stays_close_to_the_whole_frame(ctx, blob_file, segments: int) -> None:
    with Renderer(ctx, blob_file) as r:
        fine = frame(r, CAM, 40, 32, dataclasses.replace(BASE, step_factor=0.05, opacity_cutoff=1.0))
        whole = frame(r, CAM, 40, 32, BASE)
        split = frame(r, CAM, 40, 32, dataclasses.replace(BASE, ray_segments=segments))
    assert_close_to(split, whole)
    # where the depth lies behind another segment it is read off the rungs: against a fine
    # march, as close as the whole ray's where it is well posed (measured: 2.7e-4 whole,
    # 2.6e-4 at most split, relative)
    posed = np.isfinite(fine.depth) & (fine.rgba[..., 3] > 0.55)

    def worst(a) -> float:
        return float(np.max(np.abs(a.depth[posed] - fine.depth[posed]) / fine.depth[posed]))

    assert worst(split) <= max(1.5 * worst(whole), 3e-4)
    assert split.stats.rays == whole.stats.rays
    # a segment starts afresh: it marches at least the steps of its piece of the whole ray
    assert split.stats.steps >= whole.stats.steps
    assert (whole.rgba[..., 3] > 0.5).any() and (whole.rgba[..., 3] == 0).any()


def test_long_steps_and_the_cutoff_split(ctx, blob_file) -> None:
    """The fast preset's kind of settings: steps of 8 voxels refined by halving, opacity cutoff
    0.98. A segment cannot know the opacity in front of it (it stops at its own cutoff, and
    refines its steps as if nothing lay in front), and starts with a short step: against a
    fine march, the split frame errs no more than the whole one."""
    s = RenderSettings(density_scale=12.0, step_factor=8.0, lod_bias=0.5, opacity_cutoff=0.98, level_filter="nearest")
    with Renderer(ctx, blob_file) as r:
        fine = frame(r, CAM, 40, 32, dataclasses.replace(s, step_factor=0.1, opacity_cutoff=1.0))
        whole = frame(r, CAM, 40, 32, s)
        split = frame(r, CAM, 40, 32, dataclasses.replace(s, ray_segments=8))

    def rmse(a) -> float:
        return float(np.sqrt(np.mean((a.rgba - fine.rgba) ** 2)))

    assert "render_resolve" in split.stats.kernels
    assert np.isfinite(split.rgba).all()
    assert rmse(split) <= 1.05 * rmse(whole)
    assert rmse(whole) > 0.01  # the steps are long enough to err


def test_subsampled_frames_split_their_passes(ctx, blob_file) -> None:
    s = dataclasses.replace(BASE, subsample=4, subsample_tolerance=0.1, subsample_passes="single")
    with Renderer(ctx, blob_file) as r:
        whole = frame(r, CAM, 48, 40, s)
        split = frame(r, CAM, 48, 40, dataclasses.replace(s, ray_segments=4))
    assert split.stats.kernels["render_resolve"][0] == 2  # the first pass and the listed one
    assert_close_to(split, whole, rgba_tol=0.02)


def test_more_rays_than_work_items_are_traced_whole(ctx, blob_file, monkeypatch) -> None:
    """With one work item per compute unit, rounded to a work group (64 on this device), a
    listed pass of more rays than that traces them whole, several to a work item: the frame
    is the unsplit frame bit for bit; the first pass (more rays still) is not split at all."""
    monkeypatch.setattr(segments_module, "SEGMENT_ITEMS_PER_COMPUTE_UNIT", 1)
    s = dataclasses.replace(BASE, subsample=2, subsample_tolerance=0.0, subsample_passes="single")
    with Renderer(ctx, blob_file) as r:
        whole = frame(r, CAM, 48, 40, s)
        split = frame(r, CAM, 48, 40, dataclasses.replace(s, ray_segments=8))
        assert r._split().items < split.stats.rays - 24 * 20  # the listed pass outnumbers the items
    assert split.stats.kernels["render_resolve"][0] == 1  # the listed pass's; the first is whole
    np.testing.assert_array_equal(split.rgba, whole.rgba)
    np.testing.assert_array_equal(split.depth, whole.depth)
    assert split.stats.steps == whole.stats.steps


@pytest.mark.parametrize("bvh", [False, True])
def test_instances_split_along_the_ray(ctx, sphere, bvh: bool) -> None:
    """27 overlapping rotated instances: each segment marches the instances it overlaps, in
    the order of their entries, through the loop or the BVH."""
    cam = Camera((3.5, 2.6, 4.4), (0.0, 0.0, 0.0), fov=40.0)
    s = RenderSettings(density_scale=6.0, step_factor=0.25, opacity_cutoff=1.0)
    frames = []
    for segments in (1, 4):
        with Renderer(ctx, sphere, cache_mb=64) as r:
            r.set_instances(grid(3, 1.0), bvh=bvh)
            frames.append(r.render_until_converged(cam, 40, 40, dataclasses.replace(s, ray_segments=segments)))
    whole, split = frames
    assert_close_to(split, whole, rgba_tol=0.02)
    assert (whole.rgba[..., 3] > 0.5).any()


def test_front_to_back_order_survives_the_split(ctx, sphere) -> None:
    cam = Camera((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), fov=20.0)
    red = Instance(matrix((0.0, 0.0, 1.0), 0.5), color=(1.0, 0.0, 0.0))
    blue = Instance(matrix((0.0, 0.0, -1.0), 0.5), color=(0.0, 0.0, 1.0))
    s = RenderSettings(density_scale=6.0, step_factor=0.25, ray_segments=8)
    for bvh in (False, True):
        with Renderer(ctx, sphere, cache_mb=64) as r:
            r.set_instances([blue, red], bvh=bvh)
            res = r.render_until_converged(cam, 16, 16, s)
        assert "render_resolve" in res.stats.kernels
        assert res.rgba[8, 8, 0] > 2 * res.rgba[8, 8, 2], bvh


def test_depth_limits_and_colour_behind_split(ctx, blob_file) -> None:
    """An occluder halfway into the volume on the left half, a colour behind: the split frame
    stops its rays there and composites over the colour as the whole frame does."""
    w, h = 40, 32
    with Renderer(ctx, blob_file) as r:
        plain = frame(r, CAM, w, h, BASE)
        near = np.nanmin(np.where(np.isfinite(plain.depth), plain.depth, np.nan))
        limit = np.full((h, w), np.inf, np.float32)
        limit[:, : w // 2] = near + 0.15
        behind = np.zeros((h, w, 4), np.float32)
        behind[..., 1], behind[..., 3] = 0.5, 0.5
        kw = {"depth_limit": limit, "color_in": behind}
        whole = frame(r, CAM, w, h, BASE, **kw)
        split = frame(r, CAM, w, h, dataclasses.replace(BASE, ray_segments=4), **kw)
        volume = frame(r, CAM, w, h, BASE, depth_limit=limit).rgba[..., 3]  # its own opacity
    assert_close_to(split, whole, opacity=volume)
    assert (split.depth[:, : w // 2] <= near + 0.15 + 1e-6).all()
    assert np.isfinite(split.depth[:, : w // 2]).all()  # the limit where the opacity never got there
    assert (split.rgba[..., 3] >= 0.5 - 1e-6).all()


def test_a_traced_pixel_is_traced_whole(ctx, blob_file) -> None:
    with Renderer(ctx, blob_file) as r:
        r.render_until_converged(CAM, 40, 32, BASE)
        whole = r.render(CAM, 40, 32, BASE, pixel=(20, 16))
        split = r.render(CAM, 40, 32, dataclasses.replace(BASE, ray_segments=8), pixel=(20, 16))
    assert "render_resolve" not in split.stats.kernels
    assert split.trace is not None and whole.trace is not None and len(split.trace) > 0
    np.testing.assert_array_equal(split.trace, whole.trace)


def test_the_setting_and_its_auto() -> None:
    assert ray_segments(0, "cpu") == 1 and ray_segments(0, "gpu") == segments_module.AUTO_RAY_SEGMENTS
    assert ray_segments(5, "cpu") == 5
    for bad in (-1, 17):
        with pytest.raises(GvInputError, match=f"ray-segments {bad}: must be in 0..16"):
            RenderSettings(ray_segments=bad)
    parse = build_parser().parse_args
    assert settings_from(parse(["render", "f.gvo"])).ray_segments == 1
    assert settings_from(parse(["render", "f.gvo", "--ray-segments", "0"])).ray_segments == 0


# ---- the stability matrix's extremes, split (tests/stability.py) ------------------------


@pytest.mark.parametrize("scale", [1e-4, 1e4])
def test_split_images_are_invariant_under_scale(ctx, tmp_path, scale: float) -> None:
    """The segments' windows are world distances: a volume scaled by 1e-4 or 1e4, seen from a
    camera scaled with it, gives the unit volume's split image (within 2e-4, the whole rays'
    bound) and depths scaled by it."""

    def view(s: float, path, origin: np.ndarray):
        cam = Camera(tuple(origin + s * np.array([1.3, 1.1, 2.0])), tuple(origin + s * 0.5), fov=45)
        settings = RenderSettings(density_scale=stability.SIGMA / s, opacity_cutoff=1.0, ray_segments=4)
        res = stability.render(ctx, path, cam, 24, s=settings)
        assert res.stats.kernels["render_resolve"][0] >= 1
        return res

    a = view(1.0, *stability.scaled_tree(tmp_path / "unit.gvo", 1.0))
    b = view(scale, *stability.scaled_tree(tmp_path / "scaled.gvo", scale))
    assert a.rgba[..., 3].max() > 0.3
    assert np.abs(a.rgba - b.rgba).max() < 2e-4
    hit = np.isfinite(a.depth)
    assert np.array_equal(hit, np.isfinite(b.depth))
    assert np.abs(b.depth[hit] / scale - a.depth[hit]).max() < 1e-5 * np.abs(a.depth[hit]).max()


def test_a_split_volume_far_from_the_origin(ctx, tmp_path) -> None:
    images = []
    for off in (0.0, 1e5):
        origin = np.array([off, -off, 0.5 * off]) + np.array([0.3, 0.2, 0.1])
        path = stability.offset_tree(tmp_path / f"o{off:g}.gvo", origin)
        cam = Camera(tuple(origin + np.array([1.3, 1.1, 2.0])), tuple(origin + 0.5), fov=45)
        s = RenderSettings(density_scale=stability.SIGMA, opacity_cutoff=1.0, ray_segments=4)
        images.append(stability.render(ctx, path, cam, 24, s=s))
    assert all("render_resolve" in im.stats.kernels for im in images)
    assert np.abs(images[0].rgba - images[1].rgba).max() < 2e-4
    assert np.array_equal(np.isfinite(images[0].depth), np.isfinite(images[1].depth))


@pytest.mark.parametrize("eye", [(0.4, 0.55, 0.45), (0.5, 0.5, 0.5)], ids=["inside", "corner"])
def test_a_split_camera_inside_or_on_a_brick_corner(ctx, tmp_path, eye) -> None:
    """The ray's extent starts at the camera: the first segment from there, the reference's
    alpha within the whole rays' bound (2e-3)."""
    path = build_full_tree(tmp_path / "blob.gvo", stability.blob, depth=2, res=4)
    cam = Camera(eye, (0.95, 0.3, 0.8), fov=70)
    s = dataclasses.replace(stability.FINEST, ray_segments=8)
    res = stability.render(ctx, path, cam, 24, s=s)
    assert "render_resolve" in res.stats.kernels
    ref = reference_gvo(path, cam, 24, 24, density_scale=stability.SIGMA, dt=1.0 / 16 / 16)
    assert np.abs(res.rgba[..., 3] - ref.rgba[..., 3]).max() < 2e-3


@pytest.mark.parametrize("sigma", [1.0, 1e3, 1e7])
def test_a_split_opaque_cube_keeps_its_exact_depth(ctx, tmp_path, sigma: float) -> None:
    """A terminal cube of density 1: opacity 1 - e^-sigma, depth 1 + ln 2 / sigma, whether the
    threshold is reached in the first segment (sigma 1e3, 1e7) or in a later one (sigma 1: at
    0.69 of the chord, in the third of four)."""
    with OctreeBuilder(tmp_path / "o.gvo", BrickLayout(4, 1, (DENSITY32,)), origin=(0.0, 0.0, 0.0), size=1.0) as b:
        b.set_terminal(b.root, {"density": 1.0})
        path = b.finish({"tool": "test"})
    cam = Camera((0.5, 0.5, 2.0), (0.5, 0.5, 0.0), ortho_height=2.0)
    with Renderer(ctx, path) as r:
        res = r.render(cam, 16, 16, RenderSettings(density_scale=sigma, opacity_cutoff=1.0, ray_segments=4))
    stability.assert_finite(res)
    assert "render_resolve" in res.stats.kernels
    inside = np.zeros((16, 16), dtype=bool)
    inside[4:12, 4:12] = True
    assert np.abs(res.rgba[..., 3][inside] - (1 - math.exp(-sigma))).max() < 1e-5
    assert np.isinf(res.depth[~inside]).all()
    expected = 1.0 + math.log(2.0) / sigma
    assert np.abs(res.depth[inside] - expected).max() < 1e-5 * expected
