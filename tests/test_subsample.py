"""Adaptive subsampling (runtime/subsample.py): exact where it must be, traced where it matters.

Bounds stated here: at tolerance 0 a pixel is filled only where its neighbours are identical
(an empty background: there the frame is the full frame bit for bit); at a tolerance t a
filled pixel's components lie within the range of its neighbours; through a uniform slab every
ray sees the same chord, and the fill is exact to float32 rounding (2e-6); the pixels by a
silhouette or by an occluder's edge are traced, so they equal the full frame's exactly.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pyopencl as cl
import pytest
from helpers.views import BASE, CAM, frame

from gv.cl.programs import build
from gv.errors import GvInputError
from gv.pipelines.cli_render import build_parser
from gv.runtime.camera import Camera
from gv.runtime.cli import settings_from
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.runtime.subsample import FILL_TILE, fill_levels_size, fitted_stride


@pytest.mark.parametrize("stride", [2, 4, 8])
def test_tolerance_zero_is_the_full_frame(ctx, blob_file, stride) -> None:
    # odd sizes: pixels at the right and bottom borders have no neighbour and are traced; in
    # this view the only identical neighbourhoods are the empty background's
    w, h = 37, 29
    with Renderer(ctx, blob_file) as r:
        full = frame(r, CAM, w, h, RenderSettings(**BASE))
        sub = frame(r, CAM, w, h, RenderSettings(**BASE, subsample=stride, subsample_tolerance=0.0))
    assert full.stats.rays == w * h
    first = -(-w // stride) * -(-h // stride)
    assert first <= sub.stats.rays < w * h  # the empty background is filled, not traced
    np.testing.assert_array_equal(sub.rgba, full.rgba)
    np.testing.assert_array_equal(sub.depth, full.depth)
    assert (full.rgba[..., 3] > 0.5).any() and (full.rgba[..., 3] == 0).any()


def test_a_uniform_slab_is_filled_from_one_ray_in_sixteen(ctx, slab_file) -> None:
    cam = Camera((0.5, 0.5, 4.0), (0.5, 0.5, 0.0), ortho_height=0.8)  # every ray crosses the same chord
    s = RenderSettings(density_scale=3.0, opacity_cutoff=1.0, subsample=4, subsample_tolerance=1e-4)
    with Renderer(ctx, slab_file, filter="sw") as r:
        full = frame(r, cam, 33, 33, RenderSettings(density_scale=3.0, opacity_cutoff=1.0))
        sub = frame(r, cam, 33, 33, s)
    assert sub.stats.rays == 9 * 9  # 33 = 4 * 8 + 1: every pixel has its neighbours
    assert np.abs(sub.rgba - full.rgba).max() < 2e-6
    assert np.abs(sub.depth - full.depth).max() < 1e-5


def test_silhouettes_are_traced(ctx, blob_file) -> None:
    """With any colour tolerance, a pixel whose neighbours mix background and volume (depth
    finite for some, infinite for others) is traced: the depth mask equals the full frame's
    wherever the mask of the first pass's neighbours would have told the two apart."""
    w = h = 48
    with Renderer(ctx, blob_file) as r:
        full = frame(r, CAM, w, h, RenderSettings(**BASE))
        sub = frame(r, CAM, w, h, RenderSettings(**BASE, subsample=2, subsample_tolerance=1.0))
    hit_full, hit_sub = np.isfinite(full.depth), np.isfinite(sub.depth)
    # a pixel can differ only if all its neighbours agree with each other and not with it:
    # a feature thinner than the stride; the blob has none
    assert np.count_nonzero(hit_full != hit_sub) == 0
    # the pixels between a left and a right neighbour (odd column, even row) one of which the
    # volume covers and the other not: traced, so exact
    left, right = hit_full[0::2, 0:-2:2], hit_full[0::2, 2::2]
    mixed = left != right
    assert mixed.any()
    np.testing.assert_array_equal(sub.rgba[0::2, 1:-1:2][mixed], full.rgba[0::2, 1:-1:2][mixed])
    assert sub.stats.rays < 0.6 * w * h


def test_error_grows_with_the_tolerance_and_stays_bounded(ctx, blob_file) -> None:
    w = h = 48
    errors = []
    with Renderer(ctx, blob_file) as r:
        full = frame(r, CAM, w, h, RenderSettings(**BASE))
        rays = []
        for tol in (0.0, 0.02, 0.1):
            sub = frame(r, CAM, w, h, RenderSettings(**BASE, subsample=4, subsample_tolerance=tol))
            errors.append(float(np.abs(sub.rgba - full.rgba).max()))
            rays.append(sub.stats.rays)
    assert errors[0] < 1e-4  # identical neighbours about a pixel that is not quite their value
    assert errors[0] <= errors[1] <= errors[2] < 0.2  # a filled pixel lies within its neighbours' range
    assert rays[0] > rays[1] > rays[2]


def test_an_occluders_edge_is_traced(ctx, blob_file) -> None:
    """Colour tolerance 1 (any colours agree): the pixels whose neighbours lie on both sides of
    an occluder's edge are traced all the same, and so is a pixel whose own input differs from
    its neighbours' (a line one pixel wide that the first pass's rays cannot see)."""
    w = h = 40
    edge = w // 2 + 1  # odd: its pixels lie between a neighbour on each side
    s_full = RenderSettings(**BASE)
    s_sub = RenderSettings(**BASE, subsample=2, subsample_tolerance=1.0)
    with Renderer(ctx, blob_file) as r:
        free_full, free_sub = frame(r, CAM, w, h, s_full), frame(r, CAM, w, h, s_sub)
        assert not np.array_equal(free_sub.rgba[:, edge], free_full.rgba[:, edge])  # filled there unoccluded
        for cols in (slice(0, edge), slice(edge, edge + 1)):
            limit = np.full((h, w), np.inf, np.float32)
            limit[:, cols] = 2.2  # an occluder in front of the blob's left half, or a thin line
            full = frame(r, CAM, w, h, s_full, depth_limit=limit)
            sub = frame(r, CAM, w, h, s_sub, depth_limit=limit)
            np.testing.assert_array_equal(sub.rgba[:, edge], full.rgba[:, edge])
            np.testing.assert_array_equal(sub.depth[:, edge], full.depth[:, edge])
        # a line in the colour behind the volume, brighter than the tolerance
        color = np.zeros((h, w, 4), np.float32)
        color[edge] = 1.0
        s_sub = RenderSettings(**BASE, subsample=2, subsample_tolerance=0.5)
        full = frame(r, CAM, w, h, s_full, color_in=color)
        sub = frame(r, CAM, w, h, s_sub, color_in=color)
    np.testing.assert_array_equal(sub.rgba[edge], full.rgba[edge])


def test_the_traced_pixel_is_traced(ctx, blob_file) -> None:
    s = RenderSettings(**BASE, subsample=4, subsample_tolerance=1.0)
    with Renderer(ctx, blob_file) as r:
        frame(r, CAM, 32, 32, s)
        full = r.render(CAM, 32, 32, RenderSettings(**BASE), pixel=(17, 15))
        sub = r.render(CAM, 32, 32, s, pixel=(17, 15))
    assert sub.trace is not None and len(sub.trace) > 0
    np.testing.assert_array_equal(sub.trace, full.trace)
    np.testing.assert_array_equal(sub.rgba[15, 17], full.rgba[15, 17])


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("subsample", 3, "subsample 3: must be one of 1, 2, 4, 8"),
        ("subsample_tolerance", -0.1, "must be in [0, 1]"),
        ("subsample_depth_tolerance", 2.0, "subsample-depth-tolerance 2.0: must be in [0, 1]"),
        ("subsample_passes", "twice", "subsample-passes twice: must be one of auto, levels, single"),
    ],
)
def test_bad_subsample_settings_are_refused(key, value, message) -> None:
    with pytest.raises(GvInputError, match=message.replace("[", r"\[").replace("]", r"\]")):
        RenderSettings(**{key: value})


@pytest.mark.parametrize(
    ("size", "single", "levels"),
    # the 132 compute units of an H100 or H200, and the strides their fast preset was quickest
    # with at each size (runtime/subsample.py), with one listed pass and with a pass per level
    [
        ((64, 64), 1, 1),
        ((512, 512), 1, 1),
        ((576, 576), 1, 1),
        ((640, 640), 4, 1),
        ((704, 704), 4, 1),
        ((768, 768), 4, 2),
        ((1024, 1024), 4, 2),
        ((1920, 1080), 4, 2),
        ((2560, 1440), 4, 4),
        ((3840, 2160), 4, 4),
    ],
)
def test_a_gpu_fits_the_stride_to_its_compute_units(size, single, levels) -> None:
    assert fitted_stride(4, *size, "gpu", 132, True) == single
    assert fitted_stride(4, *size, "gpu", 132, False) == levels
    assert fitted_stride(1, *size, "gpu", 132, True) == fitted_stride(1, *size, "gpu", 132, False) == 1
    for single_pass in (True, False):  # a CPU's pass costs its rays: always the stride asked
        assert fitted_stride(4, *size, "cpu", 2, single_pass) == 4


@pytest.mark.parametrize("stride", [2, 4, 8])
def test_one_listed_pass_fills_what_a_pass_per_level_fills(ctx, blob_file, stride) -> None:
    """Filled first and traced once, a pixel next to one still to be traced is traced too:
    every pixel is then the per-level frame's or the full frame's, and never NaN."""
    w, h = 45, 38
    s = RenderSettings(**BASE, subsample=stride, subsample_tolerance=0.15, subsample_depth_tolerance=0.2)
    with Renderer(ctx, blob_file) as r:
        full = frame(r, CAM, w, h, RenderSettings(**BASE))
        levels = frame(r, CAM, w, h, dataclasses.replace(s, subsample_passes="levels"))
        single = frame(r, CAM, w, h, dataclasses.replace(s, subsample_passes="single"))
        auto = frame(r, CAM, w, h, s)
    assert np.isfinite(single.rgba).all() and not np.isnan(single.depth).any()
    same_as_levels = (single.rgba == levels.rgba).all(axis=-1) & (single.depth == levels.depth)
    traced = (single.rgba == full.rgba).all(axis=-1) & (single.depth == full.depth)
    assert (same_as_levels | traced).all()
    assert levels.stats.rays <= single.stats.rays < w * h
    assert (
        single.stats.kernels["render_list"][0] == 1
        and levels.stats.kernels["render_list"][0] == stride.bit_length() - 1
    )
    kind_single = ctx.info.kind == "gpu"
    np.testing.assert_array_equal(auto.rgba, (single if kind_single else levels).rgba)


def test_one_listed_pass_traces_an_occluders_edge_and_keeps_the_inputs(ctx, blob_file) -> None:
    """With a depth limit and a colour behind the volume: the pixels just before an edge of
    either (their neighbours on both sides of it) are traced, and every pixel is the
    per-level frame's or the full frame's."""
    w, h = 40, 32
    limit = np.full((h, w), np.inf, np.float32)
    limit[:, w // 2 :] = 2.2  # an occluder over the right half, inside the blob
    color_in = np.zeros((h, w, 4), np.float32)
    color_in[h // 2 :] = (0.2, 0.1, 0.0, 1.0)  # a backdrop over the bottom half
    inputs = {"depth_limit": limit, "color_in": color_in}
    s = RenderSettings(**BASE, subsample=4, subsample_tolerance=0.3, subsample_depth_tolerance=0.2)
    with Renderer(ctx, blob_file) as r:
        full = frame(r, CAM, w, h, RenderSettings(**BASE), **inputs)
        levels = frame(r, CAM, w, h, dataclasses.replace(s, subsample_passes="levels"), **inputs)
        single = frame(r, CAM, w, h, dataclasses.replace(s, subsample_passes="single"), **inputs)
    assert np.isfinite(single.rgba).all()
    np.testing.assert_array_equal(single.rgba[:, w // 2 - 1], full.rgba[:, w // 2 - 1])
    np.testing.assert_array_equal(single.rgba[h // 2 - 1], full.rgba[h // 2 - 1])
    same_as_levels = (single.rgba == levels.rgba).all(axis=-1)
    assert (same_as_levels | (single.rgba == full.rgba).all(axis=-1)).all()


def test_a_subsampled_frame_times_each_kind_of_pass(ctx, blob_file) -> None:
    with Renderer(ctx, blob_file) as r:
        sub = frame(
            r, CAM, 48, 40, RenderSettings(**BASE, subsample=4, subsample_tolerance=0.2, subsample_passes="levels")
        )
        full = frame(r, CAM, 48, 40, RenderSettings(**BASE))
    launches = {name: n for name, (n, _) in sub.stats.kernels.items()}
    assert (launches["render"], launches["render_list"], launches["render_fill"]) == (1, 2, 2)  # stride 4: 2 levels
    assert sub.stats.render_s == sum(sub.stats.kernels[k][1] for k in ("render", "render_list", "render_fill")) > 0
    assert "render_list" not in full.stats.kernels and full.stats.render_s == full.stats.kernels["render"][1]


def test_fitting_leaves_a_cpu_frame_as_asked(ctx, blob_file) -> None:
    if ctx.info.kind == "gpu":
        pytest.skip("a GPU fits this small frame to no subsampling")
    s = RenderSettings(**BASE, subsample=4, subsample_tolerance=0.2)
    with Renderer(ctx, blob_file) as r:
        plain = frame(r, CAM, 48, 40, s)
        fitted = frame(r, CAM, 48, 40, dataclasses.replace(s, subsample_fit=True))
    assert plain.stats.subsample == fitted.stats.subsample == 4
    assert fitted.stats.rays == plain.stats.rays < 48 * 40
    np.testing.assert_array_equal(fitted.rgba, plain.rgba)


def test_the_fast_preset_fits_and_the_option_undoes_it() -> None:
    parse = build_parser().parse_args
    assert settings_from(parse(["render", "f.gvo", "--preset", "fast"])).subsample_fit is True
    assert settings_from(parse(["render", "f.gvo", "--no-subsample-fit", "--preset", "fast"])).subsample_fit is False
    assert settings_from(parse(["render", "f.gvo"])).subsample_fit is False
    assert settings_from(parse(["render", "f.gvo"])).subsample_passes == "auto"
    assert settings_from(parse(["render", "f.gvo", "--subsample-passes", "single"])).subsample_passes == "single"
    with pytest.raises(SystemExit):
        parse(["render", "f.gvo", "--subsample-passes", "twice"])


def fill_on_device(ctx, defines: dict, rgba: np.ndarray, depth: np.ndarray, launches: list, tol: float, **kw) -> tuple:
    """Fill launches of kernels/render_fill.cl, in order, on host arrays: (image, depth, listed
    pixels). ``launches``: (kernel, global size, local size, level or log2 of the stride); ``kw``: the
    inputs (``limit``, ``color_in``) and ``debug_pixel``."""
    mf = cl.mem_flags
    height, width = depth.shape
    program = build(ctx, "render_fill.cl", defines)
    img = cl.Buffer(ctx.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=rgba)
    dep = cl.Buffer(ctx.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=depth)
    inputs = []
    for key in ("limit", "color_in"):
        host = kw.get(key)
        if host is None:  # not read: a stand-in buffer
            inputs.append(cl.Buffer(ctx.context, mf.READ_ONLY, 16))
        else:
            inputs.append(cl.Buffer(ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=host))
    has = (np.uint32(kw.get("limit") is not None), np.uint32(kw.get("color_in") is not None))
    listed = cl.Buffer(ctx.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=np.zeros(1 + width * height, np.uint32))
    for name, gsize, lsize, level in launches:
        args = (img, dep, *inputs, *has, np.uint32(width), np.uint32(height), np.uint32(level))
        args += (np.float32(tol), np.float32(0.1), np.uint32(kw.get("debug_pixel", 0xFFFFFFFF)), listed)
        cl.Kernel(program, name)(ctx.queue, gsize, lsize, *args)
    out_rgba, out_depth = np.empty_like(rgba), np.empty_like(depth)
    out_list = np.empty(1 + width * height, np.uint32)
    cl.enqueue_copy(ctx.queue, out_rgba, img)
    cl.enqueue_copy(ctx.queue, out_depth, dep)
    cl.enqueue_copy(ctx.queue, out_list, listed)
    return out_rgba, out_depth, out_list[1 : 1 + out_list[0]]


def level_launch(width: int, height: int, h: int) -> tuple:
    cols, rows = -(-width // h), -(-height // h)
    return ("fill_level", (-(-cols // 8) * 8, -(-rows // 8) * 8), (8, 8), h)


def run_fill(ctx, defines: dict, rgba: np.ndarray, depth: np.ndarray, h: int, tol: float) -> tuple:
    """One fill pass of kernels/render_fill.cl on host arrays: (image, depth, listed pixels)."""
    height, width = depth.shape
    return fill_on_device(ctx, defines, rgba, depth, [level_launch(width, height, h)], tol)


@pytest.mark.parametrize("h", [1, 2])
def test_the_work_group_list_matches_the_per_pixel_list(ctx, h) -> None:
    """GPUs gather the pixels to trace per work group (GV_LOCAL_COUNTERS) before one global
    atomic; the list must hold the same pixels, and the filled image be the same, as with one
    atomic per pixel (the CPU build): in any order, none lost or repeated."""
    rng = np.random.default_rng(5)
    height, width = 45, 70  # not multiples of the 8x8 work groups
    smooth = np.linspace(0.0, 1.0, width, dtype=np.float32)[None, :, None] * np.ones((height, 1, 4), np.float32)
    noisy = rng.random((height, width, 4), dtype=np.float32)
    rgba = np.where((np.arange(width) < width // 2)[None, :, None], smooth, noisy).astype(np.float32)
    depth = np.where(rng.random((height, width)) < 0.1, np.inf, 2.0 + 0.01 * rng.random((height, width)))
    depth = depth.astype(np.float32)
    per_pixel = run_fill(ctx, {}, rgba, depth, h, 0.05)
    grouped = run_fill(ctx, {"GV_LOCAL_COUNTERS": 1}, rgba, depth, h, 0.05)
    np.testing.assert_array_equal(grouped[0], per_pixel[0])
    np.testing.assert_array_equal(grouped[1], per_pixel[1])
    assert len(np.unique(grouped[2])) == len(grouped[2])
    np.testing.assert_array_equal(np.sort(grouped[2]), np.sort(per_pixel[2]))
    # both kinds of pixel occur: some filled, some listed
    todo = ((np.arange(height)[:, None] // h) % 2 == 1) | ((np.arange(width)[None, :] // h) % 2 == 1)
    todo &= (np.arange(height)[:, None] % h == 0) & (np.arange(width)[None, :] % h == 0)
    assert 0 < len(per_pixel[2]) < np.count_nonzero(todo)


@pytest.mark.parametrize("shape", [(8, 8), (3, 5)])
def test_spread_and_packed_lists_trace_the_same_rays(ctx, blob_file, shape) -> None:
    """CPUs spread a fill pass's list over the work groups (GV_SPREAD_LIST), GPUs pack it into
    the first ones: both must trace every listed pixel once, so the frame and its work agree
    exactly, for any work-group shape (3x5: the list's length is no multiple of it)."""
    s = RenderSettings(**BASE, subsample=4, subsample_tolerance=0.05)
    results = {}
    for spread in (True, False):
        with Renderer(ctx, blob_file, local_size=shape) as r:
            r.use_plan(dataclasses.replace(r.plan, spread_list=spread))
            assert ("GV_SPREAD_LIST" in r.programs.defines) == spread
            results[spread] = frame(r, CAM, 41, 33, s)
    spread, packed = results[True], results[False]
    assert spread.stats.rays == packed.stats.rays and spread.stats.steps == packed.stats.steps
    assert 41 * 33 // 16 < packed.stats.rays < 41 * 33  # some pixels listed, some filled
    np.testing.assert_array_equal(spread.rgba, packed.rgba)
    np.testing.assert_array_equal(spread.depth, packed.depth)


@pytest.mark.parametrize("tile", sorted({16, FILL_TILE}))
@pytest.mark.parametrize("stride", [2, 4, 8])
@pytest.mark.parametrize("with_inputs", [False, True])
def test_every_level_at_once_fills_what_a_launch_per_level_fills(ctx, stride, with_inputs, tile) -> None:
    """A frame with one listed pass fills every level in one launch, a tile a work group
    (fill_levels): the pixels it fills, their values and the pixels it lists must be those of
    one launch per level (fill_level) bit for bit, across tiles, at the image's borders (no
    multiple of the tile) and with the inputs' edges; with tiles of as many pixels as a work
    group's items, and of four a work item."""
    rng = np.random.default_rng(stride)
    height, width = 45, 70
    x, y = np.meshgrid(np.arange(width), np.arange(height))
    # a gradient within the tolerance, noise beyond it
    smooth = ((x + 2 * y) / (4 * (width + 2 * height))).astype(np.float32)[..., None] * np.ones(4, np.float32)
    noisy = rng.random((height, width, 4), dtype=np.float32)
    first = (x % stride == 0) & (y % stride == 0)
    # the first pass's rays; every other pixel is NaN, as neither kernel reads a pixel's own value
    rgba = np.where((first & ((x < 40) | (y > 30)))[..., None], smooth, noisy)
    rgba = np.where(first[..., None], rgba, np.nan).astype(np.float32)
    depth = np.where(rng.random((height, width)) < 0.05, np.inf, 2.0 + 0.01 * rng.random((height, width)))
    depth = np.where(x > 60, np.inf, depth).astype(np.float32)
    kw: dict = {"debug_pixel": 20 * width + 33}
    if with_inputs:
        kw["limit"] = np.where(x < 25, np.inf, 2.5).astype(np.float32)
        kw["color_in"] = np.where((y > 20)[..., None], 0.3, 0.0).astype(np.float32) * np.ones(4, np.float32)
    fused = [("fill_levels", *fill_levels_size(width, height, tile), stride.bit_length() - 1)]  # log2 of the stride
    levels = [level_launch(width, height, h) for h in (stride >> k for k in range(1, stride.bit_length()))]
    for defines in ({}, {"GV_LOCAL_COUNTERS": 1}):
        at_once = fill_on_device(ctx, defines | {"GV_FILL_TILE": tile}, rgba, depth, fused, 0.05, **kw)
        per_level = fill_on_device(ctx, defines, rgba, depth, levels, 0.05, **kw)
        np.testing.assert_array_equal(at_once[0], per_level[0])
        np.testing.assert_array_equal(at_once[1], per_level[1])
        assert len(np.unique(at_once[2])) == len(at_once[2])
        np.testing.assert_array_equal(np.sort(at_once[2]), np.sort(per_level[2]))
    # many pixels filled and many listed; the --pixel ray listed
    filled = np.count_nonzero(np.isfinite(per_level[0][..., 3]) & ~first)
    assert filled > 0.2 * np.count_nonzero(~first) and len(per_level[2]) > 0.2 * np.count_nonzero(~first)
    assert 20 * width + 33 in per_level[2] or first[20, 33]


@pytest.mark.parametrize("stride", [2, 4, 8])
def test_a_frame_filled_at_once_is_the_frame_filled_level_by_level(ctx, blob_file, stride) -> None:
    """The renderer's frames with one listed pass: every level filled in one launch, or (on a
    device whose work groups cannot hold a tile) a launch per level: the same frame, bit for
    bit, with a depth limit and a colour behind."""
    w, h = 45, 38
    limit = np.full((h, w), np.inf, np.float32)
    limit[:, w // 2 :] = 2.2
    color_in = np.zeros((h, w, 4), np.float32)
    color_in[h // 2 :] = (0.2, 0.1, 0.0, 1.0)
    s = RenderSettings(**BASE, subsample=stride, subsample_tolerance=0.15, subsample_passes="single")
    with Renderer(ctx, blob_file) as r:
        at_once = frame(r, CAM, w, h, s, depth_limit=limit, color_in=color_in)
        assert at_once.stats.kernels["render_fill"][0] == 1
        r._subsampler().all_levels = None
        by_level = frame(r, CAM, w, h, s, depth_limit=limit, color_in=color_in)
    assert by_level.stats.kernels["render_fill"][0] == stride.bit_length() - 1
    np.testing.assert_array_equal(at_once.rgba, by_level.rgba)
    np.testing.assert_array_equal(at_once.depth, by_level.depth)
    assert at_once.stats.rays == by_level.stats.rays < w * h
