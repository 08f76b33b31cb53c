"""Out of core: a pool far smaller than a view's working set draws the whole object, as close to
full detail as the deepest level it can hold, settles, and gives up the right slots first."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pyopencl as cl
import pytest

from gv.format.layout import NONE
from gv.runtime.camera import Camera, orbit
from gv.runtime.image_io import read_image
from gv.runtime.renderer import Renderer
from gv.runtime.replacement import REQUEST_CAP
from gv.runtime.settings import RenderSettings
from gv.tools.hypertexture import HypertextureParams, bake

DEPTH = 5
SETTINGS = RenderSettings(density_scale=10.0)
# (distance, azimuth, elevation, pixels a side): outside, close by, far
VIEWS = {
    "outside": (3.2, 20.0, 35.0, 48),
    "near": (1.6, 0.0, 0.0, 40),
    "far": (5.0, 200.0, 50.0, 56),
}


@pytest.fixture(scope="module")
def torus(ctx, tmp_path_factory):
    path = tmp_path_factory.mktemp("ooc") / "torus.gvo"
    bake(ctx, HypertextureParams(max_depth=DEPTH), path)
    return path


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b) ** 2))
    return 10 * np.log10(1 / mse) if mse else 100.0


# The software filter: it reads a brick's bytes wherever its slot is, so pools of different
# sizes draw the same bits. Hardware filtering (3D images, the GPU default) has weights that
# depend on where a brick lands in the image pool: there pools agree to NVIDIA's 8-bit
# weights, not bit for bit. What this file tests (fallbacks, orders, settling) is the same
# with either.
FILTER = "sw"


def converge(ctx, path, view, settings=SETTINGS, **pool):
    """A renderer's converged result and the working set of its last frame (bricks sampled and
    their ancestors), rendered from a cold cache; the renderer stays open for more frames."""
    dist, az, el, w = view
    r = Renderer(ctx, path, filter=FILTER, **pool)
    res = r.render_until_converged(orbit(dist, az, el), w, w, settings)
    return r, res, len(r.cache.working_set(r.frame))


@pytest.fixture(scope="module")
def references(ctx, torus):
    """Per view: the full-detail image, its working set, and per --max-level L the PSNR of that
    render against full detail, its working set and its image (a pool big enough for everything)."""
    out = {}
    for name, view in VIEWS.items():
        r, full, ws = converge(ctx, torus, view)
        r.close()
        levels = {}
        for level in range(DEPTH):
            r, res, ws_l = converge(ctx, torus, view, RenderSettings(**{**SETTINGS.__dict__, "max_level": level}))
            r.close()
            levels[level] = (psnr(res.rgba, full.rgba), ws_l, res.rgba)
        out[name] = (full, ws, levels)
    return out


def whole(image: np.ndarray, full: np.ndarray, levels: dict, fits: int) -> bool:
    """No holes: every pixel the full-detail image covers shows at least half of what the
    faintest of the renders at the levels from the one the pool holds to full detail shows there
    (a coarse level blurs a silhouette, so a pixel's alpha at the levels it mixes can be lower
    than at full detail, never near nothing)."""
    floor = np.min([levels[level][2][..., 3] for level in range(fits, DEPTH)] + [full[..., 3]], axis=0)
    inside = full[..., 3] > 0.5
    return bool(np.all(image[..., 3][inside] >= 0.5 * floor[inside]))


@pytest.mark.parametrize(
    ("view", "share"), [("outside", 0.03), ("outside", 0.25), ("near", 0.05), ("near", 0.5), ("far", 0.1)]
)
def test_small_pool_draws_the_whole_object_as_close_as_the_level_it_holds(ctx, torus, references, view, share):
    full, ws, levels = references[view]
    cap = max(1, int(ws * share))
    fits = max(level for level, (_, need, _) in levels.items() if need <= cap)
    r, res, _ = converge(ctx, torus, VIEWS[view], cache_bricks=cap)
    with r:
        assert r.cache.capacity == cap < ws
        assert len(res.history) <= 8 and res.stats.settled and not res.stats.converged
        assert whole(res.rgba, full.rgba, levels, fits)
        assert psnr(res.rgba, full.rgba) >= levels[fits][0] - 0.5, (psnr(res.rgba, full.rgba), fits, levels)
        assert res.stats.complete_level >= min(fits, 1) and res.stats.rays_at_level < 1.0
        # settled: the same image, nothing uploaded or evicted, frame after frame
        dist, az, el, w = VIEWS[view]
        for _ in range(3):
            again = r.render(orbit(dist, az, el), w, w, SETTINGS)
            assert again.stats.uploads == 0 and again.stats.evictions == 0
            assert np.array_equal(again.rgba, res.rgba)


def test_a_pool_that_holds_the_view_converges_to_full_detail_bit_for_bit(ctx, torus, references) -> None:
    full, ws, _ = references["outside"]
    r, res, _ = converge(ctx, torus, VIEWS["outside"], cache_bricks=ws + 8)
    r.close()
    assert res.stats.converged and len(res.history) <= 8
    assert res.stats.complete_level == DEPTH and res.stats.rays_at_level == 1.0
    assert np.array_equal(res.rgba, full.rgba) and np.array_equal(res.depth, full.depth)


def test_cold_first_frame_is_the_whole_object_at_a_coarse_level(ctx, torus, references) -> None:
    full, _, levels = references["outside"]
    dist, az, el, w = VIEWS["outside"]
    with Renderer(ctx, torus, filter=FILTER) as r:
        first = r.render(orbit(dist, az, el), w, w, SETTINGS)
    assert first.stats.uploads > 0  # the coarse levels, before it was drawn
    assert whole(first.rgba, full.rgba, levels, 1)
    # as close as the level-1 render, not the blocks of node means
    assert psnr(first.rgba, full.rgba) >= levels[1][0] - 0.5


def resident_is_closed_under_parents(r: Renderer) -> bool:
    parent = r.cache.replacement.parent
    held = set(r.cache.resident)
    return all(parent[n] < 0 or int(parent[n]) in held for n in held)


def test_bricks_arrive_coarse_to_fine_and_keep_their_ancestors(ctx, torus, references) -> None:
    _, ws, _ = references["near"]
    dist, az, el, w = VIEWS["near"]
    settings = RenderSettings(**{**SETTINGS.__dict__, "max_uploads": 25})
    with Renderer(ctx, torus, filter=FILTER, cache_bricks=ws // 3) as r:
        levels = r.gvo.nodes["level"].astype(np.int64)
        seen_levels = []
        for _ in range(40):
            before = r.cache.slot_owner.copy()
            res = r.render(orbit(dist, az, el), w, w, settings)
            assert res.stats.uploads <= 25 + (9 if res.stats.frame == 1 else 0)
            assert resident_is_closed_under_parents(r), f"frame {res.stats.frame}: a brick without its parent"
            new = np.flatnonzero(r.cache.slot_owner != before)
            # the slots a frame fills are taken in order: their bricks' levels never go back up
            # (free slots ascending while the pool fills)
            if (before[new] < 0).all():
                got = levels[r.cache.slot_owner[new]]
                assert np.all(np.diff(got) >= 0), got
            seen_levels.append(levels[r.cache.slot_owner[new]])
            if res.stats.settled:
                break
        assert res.stats.settled and not res.stats.converged
    assert max(len(s) for s in seen_levels) > 1 and len(seen_levels) > 3


def test_the_most_wanted_coarsest_brick_is_served_first(ctx, torus) -> None:
    dist, az, el, w = VIEWS["outside"]
    cam = orbit(dist, az, el)
    with Renderer(ctx, torus, filter=FILTER) as r:
        r.render(cam, w, w, SETTINGS)
        nodes, counts = r.last_requests
        levels = r.gvo.nodes["level"][nodes]
    # frontier requests (parent resident) carry counts, the rest of their paths 1
    top = levels == levels.min()
    assert counts[top].max() > 1 and len(set(levels)) > 1
    assert np.all(counts[~top] == 1)  # the preload holds levels 0 and 1: the frontier is level 2
    capped = np.minimum(counts, REQUEST_CAP)
    best = capped[top].max()
    expected = int(nodes[top][capped[top] == best].min())
    with Renderer(ctx, torus, filter=FILTER) as r:
        levels = r.cache.brick_levels
        preloaded = {int(n) for n in np.flatnonzero((levels >= 0) & (levels <= 1))}  # levels 0 and 1
        first = r.render(cam, w, w, RenderSettings(**{**SETTINGS.__dict__, "max_uploads": 1}))
        assert first.stats.uploads == len(preloaded) + 1
        assert set(r.cache.resident) - preloaded == {expected}


def fill_pool(ctx, torus):
    """A renderer whose pool holds exactly levels 0-2 and four level-3 bricks under the level-2
    brick with the most brick children, loaded at frame 1; returns it with those nodes."""
    r = Renderer(ctx, torus, filter=FILTER, cache_bricks=45)
    nodes = r.gvo.nodes
    level = nodes["level"].astype(np.int64)
    bricks = nodes["brick"] != NONE
    coarse = np.flatnonzero(bricks & (level <= 2))
    assert len(coarse) == 41

    def brick_children(n: int) -> list[int]:
        first = int(nodes["child"][n])
        return [] if first == NONE else [first + k for k in range(8) if nodes["brick"][first + k] != NONE]

    parent2 = max((int(n) for n in coarse if level[n] == 2), key=lambda n: len(brick_children(n)))
    kids = brick_children(parent2)
    assert len(kids) >= 7, "the test needs a level-2 brick with 7 brick children"
    held = np.concatenate([coarse[np.argsort(level[coarse], kind="stable")], kids[:4]])
    r.cache.preloaded = True
    uploads, evictions, _, bad = r.cache.update(held, np.ones(len(held)), 1, r.producer)
    assert (uploads, evictions, bad) == (45, 0, 0) and r.cache.capacity == 45
    return r, held, parent2, kids


def set_times(r: Renderer, times: dict[int, int]) -> None:
    """The frame each slot's brick was last sampled in, as the render kernel writes it."""
    t = np.zeros(r.cache.capacity, dtype=np.uint32)
    for node, frame in times.items():
        t[r.cache.resident[node]] = frame
    cl.enqueue_copy(r.ctx.queue, r.cache.slot_time, t, is_blocking=True)


def test_full_pool_gives_up_least_recently_used_leaves_deepest_first_never_in_use(ctx, torus) -> None:
    r, held, parent2, kids = fill_pool(ctx, torus)
    with r:
        level = r.gvo.nodes["level"].astype(np.int64)
        frame = 20
        leaves2 = [int(n) for n in held if level[n] == 2 and n != parent2]
        times = {int(n): 10 for n in held}  # levels 0, 1 and parent2: ancestors of resident bricks
        times |= {n: 12 for n in leaves2}
        times[leaves2[5]] = 4  # a level-2 leaf as old as a level-3 one: the deeper goes first
        times |= {kids[0]: 6, kids[1]: 4, kids[2]: frame, kids[3]: 8}  # kids[2] sampled this frame
        times[leaves2[7]] = frame
        set_times(r, times)
        slot_of = dict(r.cache.resident)
        # three new level-3 bricks under parent2, served in node order (equal counts)
        new = np.array(kids[4:7], dtype=np.int64)
        r.cache.update(new, np.ones(3), frame, r.producer)
        expected = [slot_of[kids[1]], slot_of[leaves2[5]], slot_of[kids[0]]]
        assert [r.cache.resident[int(n)] for n in new] == expected
        assert kids[2] in r.cache.resident and leaves2[7] in r.cache.resident
        # ask for everything else: never an ancestor of a resident brick, never one in use
        set_times(r, {n: 15 for n in r.cache.resident} | {kids[2]: frame + 1, leaves2[7]: frame + 1})
        others = np.array([n for n in np.flatnonzero(r.gvo.nodes["brick"] != NONE) if level[n] == 3][:60])
        parent = r.cache.replacement.parent
        others = np.array([n for n in others if int(n) not in r.cache.resident and int(parent[n]) in r.cache.resident])
        r.cache.update(others, np.ones(len(others)), frame + 1, r.producer)
        assert kids[2] in r.cache.resident and leaves2[7] in r.cache.resident
        assert resident_is_closed_under_parents(r)
        for n in held[level[held] <= 1]:
            assert int(n) in r.cache.resident  # the root and level 1 keep their children's fallbacks


def gv_render(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_render", *args], capture_output=True, text=True)


@pytest.mark.slow
def test_cli_warns_once_when_the_pool_is_too_small_and_strict_detail_fails(torus, tmp_path) -> None:
    out = tmp_path / "small.png"
    base = (str(torus), "--width", "32", "--height", "32", "--camera", "orbit:3.2,20,35", "--cache-bricks", "30")
    res = gv_render(*base, "-q", "-o", str(out))
    assert res.returncode == 0, res.stderr
    lines = [line for line in res.stderr.splitlines() if line]
    assert len(lines) == 1 and "warning" in lines[0] and "too small" in lines[0], res.stderr
    assert read_image(out)[0].shape == (32, 32, 4)
    out.unlink()
    res = gv_render(*base, "-q", "--strict-detail", "-o", str(out))
    assert res.returncode == 1 and out.exists(), res.stderr
    res = gv_render(*base[:-1], "5000", "-q", "--strict-detail", "-o", str(out))
    assert res.returncode == 0 and res.stderr == "", res.stderr
    res = gv_render(*base[:-1], "5000", "-o", str(out))
    assert "deepest complete level   5 of 0..5" in res.stdout and "rays at their level      100.00%" in res.stdout


@pytest.mark.parametrize(("option", "value"), [("--cache-bricks", "0"), ("--cache-mb", "0.001")])
def test_a_pool_smaller_than_the_coarsest_level_is_refused(torus, tmp_path, option, value) -> None:
    out = tmp_path / "x.png"
    res = gv_render(str(torus), "--width", "8", "--height", "8", option, value, "-o", str(out))
    assert res.returncode == 2 and not out.exists()
    line = res.stderr.strip()
    assert f"{option} {value}" in line and "--cache-bricks 1 " in line and len(line.splitlines()) == 1, line


def test_upload_budgets_bound_every_frame_and_reach_the_same_image(ctx, torus, references) -> None:
    full, _, _ = references["far"]
    dist, az, el, w = VIEWS["far"]
    with Renderer(ctx, torus, filter=FILTER) as r:
        raw = r.cache.raw_size
    for budget in ({"max_uploads": 30}, {"max_upload_bytes": 20 * raw + raw // 2}):
        settings = RenderSettings(**{**SETTINGS.__dict__, **budget})
        with Renderer(ctx, torus, filter=FILTER) as r:
            res = r.render_until_converged(orbit(dist, az, el), w, w, settings)
        most = 30 if "max_uploads" in budget else 20
        assert all(s.uploads <= most + (9 if s.frame == 1 else 0) for s in res.history)
        assert res.stats.converged and len(res.history) > 3
        assert np.array_equal(res.rgba, full.rgba)


# a flight's stops: far outside, outside, close by, in the shell of the tube, and back out
STOPS = [
    orbit(8.0, 30.0, 40.0),
    orbit(3.2, 20.0, 35.0),
    orbit(1.4, 60.0, 10.0),
    Camera((0.87, 0.0, 0.0), (0.6, 0.3, 0.0), up=(0.0, 0.0, 1.0), fov=60.0),
    orbit(5.0, 200.0, 50.0),
]


def test_one_small_pool_serves_every_stop_of_a_flight(ctx, torus) -> None:
    """A pool of 5 % of the file's bricks: at each camera stop the image settles within 8 frames,
    whole, as close to full detail as the deepest max-level render that fits, then stays put."""
    w = 32
    with Renderer(ctx, torus, filter=FILTER, cache_bricks=250) as r:
        assert r.cache.capacity < 0.06 * len(r.gvo.bricks)
        for cam in STOPS:
            res = r.render_until_converged(cam, w, w, SETTINGS, max_frames=8)
            assert res.stats.settled, [(s.uploads, s.evictions) for s in res.history]
            again = r.render(cam, w, w, SETTINGS)
            assert again.stats.uploads == 0 and again.stats.evictions == 0
            refs = {}
            for level in [*range(DEPTH), None]:
                with Renderer(ctx, torus, filter=FILTER) as big:
                    settings = RenderSettings(**{**SETTINGS.__dict__, "max_level": level})
                    ref = big.render_until_converged(cam, w, w, settings)
                    refs[level] = (ref.rgba, len(big.cache.working_set(big.frame)))
            full = refs[None][0]
            levels = {lv: (psnr(img, full), n, img) for lv, (img, n) in refs.items() if lv is not None}
            fits = max(lv for lv, (_, n, _) in levels.items() if n <= r.cache.capacity)
            assert whole(res.rgba, full, levels, fits)
            assert psnr(res.rgba, full) >= levels[fits][0] - 0.5, (cam, psnr(res.rgba, full), fits, levels)
