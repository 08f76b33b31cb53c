"""The brick cache under pressure, determinism, stats, and damaged bricks."""

from __future__ import annotations

import logging
import shutil

import numpy as np
import pytest

from gv.format.reader import GvoFile
from gv.runtime.camera import orbit
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.tools.sample import bake_sphere

SETTINGS = RenderSettings(density_scale=20.0, light=(1.0, 1.0, 1.0))
W = H = 48
VIEWS = [orbit(3.0, az, 20.0) for az in (0.0, 90.0, 200.0)]


def close(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal up to float rounding: an image pool's filter coordinates depend on the slot a
    brick landed in, so the same bricks in other slots may differ in the last bits."""
    finite = np.isfinite(b)
    return bool(np.array_equal(finite, np.isfinite(a)) and np.abs(a[finite] - b[finite]).max(initial=0) < 1e-5)


@pytest.fixture(scope="module")
def pool_filter(ctx) -> str:
    """The filter the slot-independence tests run with. GPUs filter images with 8-bit
    weights computed from the slot's coordinates, so a brick's samples change in the last
    digits when it lands in another slot: there the same test runs on the buffer pool."""
    return "hw" if ctx.info.platform == "Portable Computing Language" else "sw"


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    return bake_sphere(tmp_path_factory.mktemp("cache") / "s.gvo", depth=3)


@pytest.fixture(scope="module")
def reference_images(ctx, sphere, pool_filter):
    """Each view converged with a pool that holds the whole file."""
    with Renderer(ctx, sphere, cache_mb=64, filter=pool_filter) as r:
        assert r.cache.capacity == len(r.gvo.bricks)
        return [r.render_until_converged(v, W, H, SETTINGS) for v in VIEWS]


def test_pool_smaller_than_the_file_converges_to_the_same_images(ctx, sphere, reference_images, pool_filter) -> None:
    # bricks each view needs at full detail (all it uploaded from a cold cache)
    need = [sum(s.uploads for s in ref.history) for ref in reference_images]
    with GvoFile(sphere) as f:
        assert max(need) + 8 < len(f.bricks)
    with Renderer(ctx, sphere, cache_bricks=max(need) + 8, filter=pool_filter) as r:
        evictions = 0
        for view, ref in zip(VIEWS, reference_images, strict=True):
            res = r.render_until_converged(view, W, H, SETTINGS)
            evictions += sum(s.evictions for s in res.history)
            assert res.stats.converged
            assert close(res.rgba, ref.rgba) and close(res.depth, ref.depth)
    assert evictions > 0, "the views together must not fit: the test is about replacement"


def test_few_uploads_per_frame_converge_over_more_frames(ctx, sphere, reference_images, pool_filter) -> None:
    with Renderer(ctx, sphere, cache_mb=64, filter=pool_filter) as r:
        res = r.render_until_converged(VIEWS[0], W, H, RenderSettings(**{**SETTINGS.__dict__, "max_uploads": 40}))
    assert res.stats.converged and len(res.history) > len(reference_images[0].history)
    assert close(res.rgba, reference_images[0].rgba)


def test_pool_far_smaller_than_a_frame_settles_instead_of_thrashing(ctx, sphere, reference_images, pool_filter) -> None:
    ref = reference_images[0]
    need = ref.history[0].requests
    with Renderer(ctx, sphere, cache_bricks=need // 4, filter=pool_filter) as r:
        history, images = [], []
        for _ in range(40):
            res = r.render(VIEWS[0], W, H, SETTINGS)
            history.append(res.stats)
            images.append(res.rgba)
    assert history[-1].requests > 0, "the pool must really be too small"
    assert all(s.evictions == 0 and s.uploads == 0 for s in history[-5:]), [s.evictions for s in history]
    assert np.array_equal(images[-1], images[-2])
    # every frame is a whole image: where the full-detail image is opaque, so is this one
    opaque = ref.rgba[..., 3] > 0.9
    assert np.all(images[-1][..., 3][opaque] > 0.5)
    assert np.abs(images[-1][..., 3] - ref.rgba[..., 3]).mean() < 0.2


def test_first_frame_draws_a_whole_image_from_fallbacks(ctx, sphere, reference_images, pool_filter) -> None:
    with Renderer(ctx, sphere, filter=pool_filter) as r:
        first = r.render(VIEWS[0], W, H, SETTINGS)
    assert first.stats.hit_rate == 0.0 and first.stats.requests > 0
    # nothing was resident: the node means alone give a blocky but whole silhouette
    ref = reference_images[0].rgba[..., 3]
    assert np.all(first.rgba[..., 3][ref > 0.9] > 0.5)
    assert np.abs(first.rgba[..., 3] - ref).mean() < 0.35
    last = reference_images[0].stats
    assert last.hit_rate == 1.0 and last.requests == 0 and last.uploads == 0


def test_stats_count_what_was_read(ctx, sphere, reference_images, pool_filter) -> None:
    with GvoFile(sphere) as f:
        stored = f.bricks["stored_size"].astype(np.int64)
        brick_of = f.nodes["brick"].astype(np.int64)
    with Renderer(ctx, sphere, filter=pool_filter) as r:
        res = r.render_until_converged(VIEWS[0], W, H, SETTINGS)
        resident = np.array(sorted(r.cache.resident), dtype=np.int64)
        assert sum(s.uploads for s in res.history) == len(resident)
        assert sum(s.bytes_read for s in res.history) == int(stored[brick_of[resident]].sum())
        assert res.history[0].bytes_uploaded == res.history[0].uploads * r.cache.raw_size
        assert {"render", "compact_count", "compact_write", "upload_bricks"} <= set(res.history[0].kernels)


def test_rendering_is_deterministic(ctx, sphere, reference_images, pool_filter) -> None:
    with Renderer(ctx, sphere, cache_mb=64, filter=pool_filter) as r:
        again = r.render_until_converged(VIEWS[0], W, H, SETTINGS)
    assert np.array_equal(again.rgba, reference_images[0].rgba)
    assert np.array_equal(again.depth, reference_images[0].depth)
    assert [s.requests for s in again.history] == [s.requests for s in reference_images[0].history]


def test_software_filter_agrees_with_images_on_pocl(ctx, sphere, reference_images) -> None:
    if ctx.info.platform != "Portable Computing Language":
        pytest.skip("hardware filter weights differ by design on GPUs")
    with Renderer(ctx, sphere, filter="sw") as r:
        sw = r.render_until_converged(VIEWS[0], W, H, SETTINGS)
    assert np.abs(sw.rgba - reference_images[0].rgba).max() < 1e-4


def test_corrupt_brick_is_reported_once_and_rendered_as_missing(
    ctx, sphere, reference_images, tmp_path, caplog, pool_filter
):
    ref = reference_images[0]
    with Renderer(ctx, sphere, filter=pool_filter) as r:
        r.render_until_converged(VIEWS[0], W, H, SETTINGS)
        # a deep brick the view uses, so the damage is visible but local
        with GvoFile(sphere) as f:
            levels = f.nodes["level"]
            node = max(r.cache.resident, key=lambda n: (int(levels[n]), n))
            brick = int(f.nodes["brick"][node])
            offset = int(f.bricks["offset"][brick])
    bad = tmp_path / "bad.gvo"
    shutil.copy(sphere, bad)
    with open(bad, "r+b") as fh:
        fh.seek(offset + 3)
        byte = fh.read(1)
        fh.seek(offset + 3)
        fh.write(bytes([byte[0] ^ 0x5A]))
    caplog.set_level(logging.WARNING, logger="gv.runtime")
    with Renderer(ctx, bad, filter=pool_filter) as r:
        res = r.render_until_converged(VIEWS[0], W, H, SETTINGS)
        again = r.render(VIEWS[0], W, H, SETTINGS)
    warnings = [rec for rec in caplog.records if "unreadable" in rec.getMessage()]
    assert len(warnings) == 1 and f"brick {brick}" in warnings[0].getMessage()
    assert sum(s.bad_bricks for s in res.history) == 1 and again.stats.requests == 0
    assert res.stats.converged
    diff = np.abs(res.rgba - ref.rgba).max(axis=-1)
    assert 0 < np.count_nonzero(diff > 1e-4) < 0.1 * W * H


@pytest.mark.parametrize("filter", ["hw", "sw"])
def test_scattered_uploads_fill_the_pool_as_copies_do(ctx, sphere, filter) -> None:
    """One scatter launch per batch against one copy command per brick and channel: the
    same pool contents, hence the same image, bit for bit."""
    if filter == "hw" and not ctx.supports_images:
        pytest.skip("no image support")
    images = {}
    for scatter in (True, False):  # scatter forced: PoCL too, where "auto" copies into images
        with Renderer(ctx, sphere, cache_mb=64, filter=filter, upload="scatter" if scatter else "copy") as r:
            res = r.render_until_converged(VIEWS[1], W, H, SETTINGS)
            kernels = set().union(*(h.kernels for h in res.history))
            images[scatter] = res.rgba
            if scatter and r.cache.scatter:
                assert "pool_scatter" in kernels and "pool_copy" not in kernels
            if not scatter:
                assert "pool_copy" in kernels and "pool_scatter" not in kernels
    assert np.array_equal(images[True], images[False])


def test_unknown_upload_method_is_refused(ctx, sphere) -> None:
    from gv.errors import GvInputError

    with pytest.raises(GvInputError, match="upload 'fast'"):
        Renderer(ctx, sphere, upload="fast")


def test_auto_filter_is_the_software_one_on_cpus_and_images_on_gpus(ctx, sphere) -> None:
    from gv.errors import GvInputError
    from gv.runtime.cache import resolve_filter

    want = "hw" if ctx.info.kind == "gpu" and ctx.supports_images else "sw"
    assert resolve_filter(ctx, "auto") == want
    assert [resolve_filter(ctx, f) for f in ("hw", "sw")] == ["hw", "sw"]
    with Renderer(ctx, sphere) as r:  # the default
        assert r.cache.filter == want
    with pytest.raises(GvInputError, match="filter 'linear'"):
        Renderer(ctx, sphere, filter="linear")


def test_work_group_shape_changes_no_pixel(ctx, sphere) -> None:
    """The render kernel's work-group shape is a tuning knob of the device: every shape draws
    the same image and counts the same hits and steps (the counters are summed per group on GPUs); a
    shape of no pixels or larger than the device takes is refused naming the limit."""
    from gv.errors import GvInputError

    results = []
    for shape in [(8, 8), (16, 4), (32, 1), (5, 3)]:  # (5, 3): groups that do not tile 48 x 48
        with Renderer(ctx, sphere, local_size=shape) as r:
            r.render_until_converged(VIEWS[0], W, H, SETTINGS)
            frame = r.render(VIEWS[0], W, H, SETTINGS)
            results.append((frame.rgba, frame.depth, frame.stats.hits, frame.stats.misses, frame.stats.steps))
    for rgba, depth, hits, misses, steps in results[1:]:
        assert np.array_equal(rgba, results[0][0]) and np.array_equal(depth, results[0][1])
        assert (hits, misses, steps) == results[0][2:] and steps > 0
    with pytest.raises(GvInputError, match="local size"):
        Renderer(ctx, sphere, local_size=(0, 8))
    with pytest.raises(GvInputError, match="work items on"):
        Renderer(ctx, sphere, local_size=(1 << 12, 1 << 12))
