"""Zero blocks: the cells of a brick where every sample is <= 0 are crossed in one jump.

The masks are checked against their definition and against trilinear samples; a render with
them is checked against the same render with every mask cleared (nothing skipped).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pyopencl as cl
import pytest
from helpers.trees import DENSITY32, build_full_tree

from gv.format.builder import OctreeBuilder
from gv.format.channels import BrickLayout
from gv.runtime.camera import Camera
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.runtime.zero_blocks import zero_block_masks

EV_SAMPLE, EV_ZERO = 0.0, 3.0


def trilinear(brick: np.ndarray, lc: np.ndarray, res: int) -> float:
    """The kernel's software filter (render_sample.h) at lc in [0, 1]^3 of a (S, S, S) [z, y, x] brick."""
    q = np.clip(lc, -0.5 / res, 1 + 0.5 / res) * res + 0.5
    i0 = np.clip(np.floor(q).astype(int), 0, res)
    f = q - i0
    d = 0.0
    for k in range(8):
        o = np.array([k & 1, (k >> 1) & 1, (k >> 2) & 1])
        w = np.prod(np.where(o == 1, f, 1 - f))
        x, y, z = i0 + o
        d += w * brick[z, y, x]
    return d


@pytest.mark.parametrize("res", [8, 16])
def test_masks_follow_their_definition_and_bound_every_sample(res) -> None:
    rng = np.random.default_rng(res)
    side = res + 2
    bricks = np.where(rng.random((6, side, side, side)) < 0.004, rng.random((6, side, side, side)), 0.0)
    bricks[0] = 0.0  # all zero: every block
    bricks[1, 5, 5, 5] = np.nan  # NaN is never skipped
    bricks = bricks.astype(np.float32)
    masks = zero_block_masks(bricks, res)
    e = res // 4
    some_set = some_clear = False
    for n in range(len(bricks)):
        word = int(masks[n, 0]) | int(masks[n, 1]) << 32
        for b in range(64):
            kz, ky, kx = b // 16, b // 4 % 4, b % 4
            window = bricks[n, kz * e : kz * e + e + 2, ky * e : ky * e + e + 2, kx * e : kx * e + e + 2]
            zero = bool((window <= 0).all())
            assert bool(word >> b & 1) == zero, (n, b)
            some_set |= zero
            some_clear |= not zero
            if zero:
                for lc in (np.array([kx, ky, kz]) + rng.random((20, 3))) / 4:
                    assert trilinear(bricks[n], lc, res) <= 0
    assert masks[0, 0] == masks[0, 1] == 0xFFFFFFFF
    assert some_set and some_clear


def test_bricks_not_a_multiple_of_four_skip_nothing() -> None:
    assert not zero_block_masks(np.zeros((2, 8, 8, 8), np.float32), 6).any()


def ball(p: np.ndarray) -> np.ndarray:
    """A soft ball of radius 0.18 at the centre: the bricks around it are mostly zero."""
    r = np.linalg.norm(p - 0.5, axis=-1)
    return np.clip((0.18 - r) * 30, 0, 1)


@pytest.mark.parametrize("step_factor", [0.5, 2.0])
def test_skipping_zero_blocks_keeps_the_error_and_saves_samples(ctx, tmp_path, step_factor) -> None:
    path = build_full_tree(tmp_path / "ball.gvo", ball, depth=2, res=8)
    cam = Camera((1.6, 1.1, 1.9), (0.5, 0.5, 0.5), fov=40)
    s = RenderSettings(density_scale=25.0, light=(0.3, 0.8, 0.5), step_factor=step_factor)
    w = h = 48
    side, centre = (14, 14), (w // 2, h // 2)  # a ray by the ball's side, one through it
    with Renderer(ctx, path, filter="sw", zero_blocks=True) as r:
        fine = r.render_until_converged(cam, w, h, replace(s, step_factor=0.05))
        assert fine.stats.converged
        skipped = r.render(cam, w, h, s)
        traces = {p: r.render(cam, w, h, s, pixel=p).trace for p in (side, centre)}
        # the same frame with every mask cleared: each zero sample is taken
        cl.enqueue_fill_buffer(ctx.queue, r.cache.zero_masks, np.uint32(0), 0, r.cache.capacity * 8).wait()
        full = r.render(cam, w, h, s)
        assert full.stats.uploads == 0
        traces_full = {p: r.render(cam, w, h, s, pixel=p).trace for p in (side, centre)}
    for p in (side, centre):
        assert (traces[p]["event"] == EV_ZERO).any(), p
        assert not (traces_full[p]["event"] == EV_ZERO).any(), p
        assert (traces[p]["event"] == EV_SAMPLE).sum() < (traces_full[p]["event"] == EV_SAMPLE).sum(), p
    assert skipped.rgba[side[1], side[0], 3] == full.rgba[side[1], side[0], 3] == 0.0
    assert full.rgba[centre[1], centre[0], 3] > 0.9
    assert np.isfinite(skipped.rgba).all()
    # steps start elsewhere after a jump, so samples land elsewhere: the image differs by the
    # march's own error, which stays what it was (measured on PoCL, RMS against step 0.05:
    # 0.00071 against 0.00079 at step 0.5)
    rms = {k: float(np.sqrt(((im.rgba - fine.rgba) ** 2).mean())) for k, im in (("skip", skipped), ("full", full))}
    assert rms["skip"] <= 1.5 * rms["full"] + 1e-4, rms


def test_jumps_only_for_steps_up_to_a_block_and_only_where_asked(ctx, tmp_path) -> None:
    """A step longer than a block (2 voxels in 8^3 bricks) gains nothing from a jump: none is
    taken; a cache built with zero_blocks=False never jumps; by default only CPUs jump."""
    path = build_full_tree(tmp_path / "ball.gvo", ball, depth=2, res=8)
    cam = Camera((1.6, 1.1, 1.9), (0.5, 0.5, 0.5), fov=40)
    for factor, zero_blocks, jumps in ((8.0, True, False), (2.0, True, True), (0.5, False, False)):  # fmt: skip
        s = RenderSettings(density_scale=25.0, step_factor=factor)
        with Renderer(ctx, path, filter="sw", zero_blocks=zero_blocks) as r:
            assert r.render_until_converged(cam, 48, 48, s).stats.converged
            trace = r.render(cam, 48, 48, s, pixel=(14, 14)).trace
        assert len(trace) > 0
        assert bool((trace["event"] == EV_ZERO).any()) == jumps, (factor, zero_blocks)
    with Renderer(ctx, path, filter="sw") as r:
        assert r.cache.zero_blocks == (ctx.info.kind == "cpu")


@pytest.mark.parametrize("level_filter", ["nearest", "linear"])
@pytest.mark.parametrize("factor", [8.0, 4.0])
def test_samples_in_zero_blocks_read_nothing_and_change_nothing(ctx, tmp_path, factor, level_filter) -> None:
    """Steps longer than a block take no jumps, but a sample that falls in zero blocks of every
    brick it would read is not fetched (its value is <= 0): the frames, their depth and their
    counters are exactly those of a cache without zero blocks, from cold to converged."""
    path = build_full_tree(tmp_path / "ball.gvo", ball, depth=2, res=8)
    cam = Camera((1.6, 1.1, 1.9), (0.5, 0.5, 0.5), fov=40)
    s = RenderSettings(density_scale=25.0, step_factor=factor, level_filter=level_filter, lod_bias=0.6)
    frames = {}
    for zero_blocks in (True, False):
        with Renderer(ctx, path, filter="sw", zero_blocks=zero_blocks) as r:
            frames[zero_blocks] = [r.render(cam, 48, 40, s) for _ in range(6)]
    for a, b in zip(frames[True], frames[False], strict=True):
        assert (a.stats.hits, a.stats.misses, a.stats.steps) == (b.stats.hits, b.stats.misses, b.stats.steps)
        np.testing.assert_array_equal(a.rgba, b.rgba)
        np.testing.assert_array_equal(a.depth, b.depth)
    assert frames[True][-1].stats.converged and (frames[True][-1].rgba[..., 3] > 0.5).any()


@pytest.mark.parametrize(
    "eye, target, up",
    [
        ((0.5, 0.5, 3.0), (0.5, 0.5, 0.5), (0, 1, 0)),  # the centre ray along z, others near brick planes
        ((0.25, 0.25, 0.25), (0.5, 0.5, 0.5), (0, 1, 0)),  # from a corner of eight level-2 bricks
        ((0.1, 0.15, 0.2), (0.5, 0.55, 0.5), (0, 1, 0)),  # from inside a zero block
        ((0.25, 0.25, 3.0), (0.25, 0.25, 0.0), (0, 1, 0)),  # along a line of brick edges
    ],
    ids=["axis", "corner", "inside", "edges"],
)
@pytest.mark.parametrize("level_filter", ["linear", "nearest"])
def test_jumps_at_the_extremes_stay_finite_and_agree(ctx, tmp_path, eye, target, up, level_filter) -> None:
    path = build_full_tree(tmp_path / "ball.gvo", ball, depth=2, res=8)
    cam = Camera(eye, target, up, fov=50)
    s = RenderSettings(density_scale=25.0, step_factor=0.5, level_filter=level_filter, opacity_cutoff=1.0)
    images = []
    for zero_blocks in (True, False):
        with Renderer(ctx, path, filter="sw", zero_blocks=zero_blocks) as r:
            res = r.render_until_converged(cam, 33, 33, s)
        assert res.stats.converged and np.isfinite(res.rgba).all() and not np.isnan(res.depth).any()
        images.append(res.rgba)
    alpha = images[1][..., 3]
    assert alpha.max() > 0.5 and alpha.min() == 0.0  # the ball is in view, and rays pass it by
    # only where steps start moves (PoCL: 8e-6 to 0.0067 over these cases)
    assert np.abs(images[0] - images[1]).max() < 0.01


def two_balls(p: np.ndarray) -> np.ndarray:
    """Soft balls of radius 0.12 by opposite corners: most level-2 nodes between them are empty."""
    r = np.minimum(np.linalg.norm(p - 0.3, axis=-1), np.linalg.norm(p - 0.7, axis=-1))
    return np.clip((0.12 - r) * 30, 0, 1)


def build_sparse_balls(path, *, res: int = 8):
    """Two balls to depth 2, the level-2 nodes empty where every voxel they store is <= 0."""
    with OctreeBuilder(path, BrickLayout(res, 1, (DENSITY32,)), origin=(0.0, 0.0, 0.0), size=1.0) as b:
        frontier = [b.root]
        while frontier:
            nxt = []
            for node in frontier:
                density = two_balls(b.voxel_centers(node)).astype(np.float32)
                if b.level(node) == 2 and not (density > 0).any():
                    b.set_empty(node)
                    continue
                b.set_brick(node, {"density": density})
                if b.level(node) < 2:
                    nxt.extend(b.subdivide(node))
            frontier = nxt
        return b.finish({"tool": "test"})


def test_jumps_cross_a_coarser_brick_where_the_finer_level_is_empty(ctx, tmp_path) -> None:
    """Blending a level-1 brick with a level-2 node that is empty reads zero from the finer
    level: the coarser brick's zero blocks are jumped there as where both levels are bricks,
    and the frame is the one without jumps up to where the steps start."""
    path = build_sparse_balls(tmp_path / "balls.gvo")
    centre = np.array([0.5, 0.5, 0.5])
    eye = centre + 2.6 * np.array([1.1, 0.6, 1.4]) / np.linalg.norm([1.1, 0.6, 1.4])
    cam = Camera(tuple(eye), tuple(centre), fov=40)  # far enough that levels 1 and 2 blend
    s = RenderSettings(density_scale=25.0, step_factor=0.5)
    w = h = 32
    side = (9, 9)  # by the ball's side: through level-1 bricks over empty level-2 nodes
    out = {}
    for zero_blocks in (True, False):
        with Renderer(ctx, path, filter="sw", zero_blocks=zero_blocks) as r:
            res = r.render_until_converged(cam, w, h, s)
            assert res.stats.converged
            out[zero_blocks] = (res, r.render(cam, w, h, s, pixel=side).trace)
    (jumped, trace), (stepped, trace_full) = out[True], out[False]
    jumps = trace[trace["event"] == EV_ZERO]
    assert len(jumps) > 0 and ((jumps["lod"] > 1.0) & (jumps["lod"] < 2.0)).all()  # two levels blended
    assert (trace["event"] == EV_SAMPLE).sum() < 0.5 * (trace_full["event"] == EV_SAMPLE).sum()
    assert jumped.stats.steps < stepped.stats.steps
    assert jumped.rgba[..., 3].max() > 0.5 and np.isfinite(jumped.rgba).all()
    assert np.abs(jumped.rgba - stepped.rgba).max() < 0.01
