"""Numerical stability at the extremes: each case states the behaviour it must show, and no
case may produce a NaN or Inf pixel (depth is +inf exactly where the threshold is never met).

- near/far 1e-1..1e-7, every convention: rendered ray distances survive conversion to each
  convention and back within the bounds of tests/test_depth.py (host, float64).
- volume scale 1e-4..1e4 (size and origin): the image equals the unit-scale image within
  2e-4, depth scales with the volume within 1e-5 relative. Instances scaled 1e-4..1e4 by
  their model matrix: tests/test_instances.py.
- deepest level (16): a thin chain down to level 16 is streamed and drawn; opacity through
  the leaf is Beer-Lambert's within 1e-3.
- 24 octaves: they cost what 10 cost and draw as well (octaves past a level's Nyquist limit
  are not evaluated); lattice coordinates up to 1e5: none is evaluated, the bare shape is
  stored.
- persistence +-0.999: the image is > 4 dB nearer its own analytic reference than the
  opposite sign's; +-1e-6: both signs give one image.
- rays exactly along x, y, z and in brick faces: within 2e-3 of the dense reference (finest
  level); a ray in the volume's own face is drawn as the limit from inside or from outside.
- camera inside a brick, on a corner of 8 bricks, on a level-2 corner: within 2e-3 of the
  dense reference.
- camera inside a terminal (constant) node: opacity 1 - exp(-sigma L) per ray, L its way out.
- a unit volume far from the origin (1e3..1e6), camera beside it: the image at the origin
  within 2e-4 (the host makes positions camera-relative in float64 before the kernel sees them).
- camera facing away from the object: nothing drawn, nothing requested.
- empty object: nothing drawn; fully opaque object (sigma up to 1e7): opacity and depth of a
  constant medium in closed form.

Depth buffers full of NaN, Inf, 0 and 1 belong to the compositing tests, rendered in every
convention (tests/test_depth.py covers the conversions of those values).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers.stability import FINEST, RATIOS, SIGMA, assert_finite, blob, offset_tree, render, scaled_tree
from helpers.trees import DENSITY32, build_full_tree

from gv.format.builder import OctreeBuilder
from gv.format.channels import BrickLayout
from gv.pipelines.reference import image_errors, reference_gvo, reference_hypertexture
from gv.runtime import depth as depth_conv
from gv.runtime.camera import Camera, orbit
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings


@pytest.fixture(scope="module")
def blob_file(tmp_path_factory):
    return build_full_tree(tmp_path_factory.mktemp("stab") / "blob.gvo", blob, depth=2, res=4)


def against_reference(ctx, path, cam, w, h=None) -> np.ndarray:
    res = render(ctx, path, cam, w, h)
    ref = reference_gvo(path, cam, w, h or w, density_scale=SIGMA, dt=1.0 / 16 / 16)  # 1/16 voxel
    return np.abs(res.rgba[..., 3] - ref.rgba[..., 3])


# ---- depth: near/far ratios --------------------------------------------------------------------


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize("convention", depth_conv.CONVENTIONS)
def test_rendered_depth_survives_every_convention(ctx, blob_file, convention, ratio) -> None:
    cam = Camera((0.5, 0.6, 2.2), (0.5, 0.5, 0.5), fov=50)
    res = render(ctx, blob_file, cam, 32, s=RenderSettings(density_scale=SIGMA))
    t = res.depth.astype(np.float64).reshape(-1)
    assert np.isfinite(t).any() and np.isinf(t).any(), "the view must hold both hits and misses"
    _, d = cam.rays(32, 32)
    pos, fwd, right, up = cam.basis(32, 32)
    unit = [v / np.linalg.norm(v) for v in (right, up, fwd)]
    d = d.reshape(-1, 3)
    dirs_eye = np.stack([d @ unit[0], d @ unit[1], -(d @ unit[2])], axis=-1)
    eye = t * -dirs_eye[:, 2]  # eye depth of a unit ray direction's distance t
    near = 0.5 * np.nanmin(eye[np.isfinite(eye)])
    far = near / ratio
    value = depth_conv.from_eye(eye, convention, near=near, far=far, dirs_eye=dirs_eye)
    back = depth_conv.to_eye(value, convention, near=near, far=far, dirs_eye=dirs_eye)
    assert not np.isnan(value).any() and not np.isnan(back).any()
    hit = np.isfinite(eye) & (eye <= far)
    rel = np.abs(back[hit] - eye[hit]) / eye[hit]
    assert np.all(rel <= 1e-15 * (1 + eye[hit] / near) + 1e-15)  # the bound of tests/test_depth.py
    assert np.all(np.isinf(back[np.isinf(eye)])), "no hit must stay 'no occluder'"


# ---- scale of the volume -----------------------------------------------------------------------


@pytest.mark.parametrize("scale", [1e-4, 1e-2, 1e2, 1e4])
def test_image_is_invariant_under_scale(ctx, tmp_path, scale) -> None:
    def view(s: float, origin: np.ndarray):
        cam = Camera(tuple(origin + s * np.array([1.3, 1.1, 2.0])), tuple(origin + s * 0.5), fov=45)
        settings = RenderSettings(density_scale=SIGMA / s, opacity_cutoff=1.0)
        return render(ctx, path_s if s == scale else path_1, cam, 24, s=settings)

    path_1, o1 = scaled_tree(tmp_path / "unit.gvo", 1.0)
    path_s, os_ = scaled_tree(tmp_path / "scaled.gvo", scale)
    a, b = view(1.0, o1), view(scale, os_)
    assert a.rgba[..., 3].max() > 0.3
    assert np.abs(a.rgba - b.rgba).max() < 2e-4
    hit = np.isfinite(a.depth)
    assert np.array_equal(hit, np.isfinite(b.depth))
    assert np.abs(b.depth[hit] / scale - a.depth[hit]).max() < 1e-5 * np.abs(a.depth[hit]).max()


@pytest.mark.parametrize(
    "offset",
    [
        1e3,
        1e4,
        1e5,
        1e6,
    ],
)
def test_unit_volume_far_from_the_origin(ctx, tmp_path, offset) -> None:
    """A unit volume at |origin| = offset, the camera beside it: the image is the one at the
    origin within 2e-4 (float32 relative to the volume would allow it)."""
    images = []
    for off in (0.0, offset):
        origin = np.array([off, -off, 0.5 * off]) + np.array([0.3, 0.2, 0.1])
        path = offset_tree(tmp_path / f"o{off:g}.gvo", origin)
        cam = Camera(tuple(origin + np.array([1.3, 1.1, 2.0])), tuple(origin + 0.5), fov=45)
        images.append(render(ctx, path, cam, 24, s=RenderSettings(density_scale=SIGMA, opacity_cutoff=1.0)))
    assert np.abs(images[0].rgba - images[1].rgba).max() < 2e-4
    assert np.array_equal(np.isfinite(images[0].depth), np.isfinite(images[1].depth))


# ---- the deepest level -------------------------------------------------------------------------


def deep_chain(path, depth: int, rho: float, target=(0.3, 0.6, 0.45)):
    """Level by level, only the child holding ``target`` is subdivided; the leaf is constant rho."""
    with OctreeBuilder(path, BrickLayout(4, 1, (DENSITY32,)), origin=(0.0, 0.0, 0.0), size=1.0, codec="none") as b:
        node, side = b.root, 6
        for level in range(depth + 1):
            if level == depth:
                b.set_brick(node, {"density": np.full((side,) * 3, rho, dtype=np.float32)})
                break
            b.set_brick(node, {"density": np.zeros((side,) * 3, dtype=np.float32)})
            children = b.subdivide(node)
            cell = np.floor(np.asarray(target) * 2 ** (level + 1)).astype(int) & 1
            keep = int(cell[0] | (cell[1] << 1) | (cell[2] << 2))
            for k, child in enumerate(children):
                if k != keep:
                    b.set_empty(child)
            node = children[keep]
        lo, edge = b.node_box(node)
        return b.finish({"tool": "test"}), lo, edge


def test_deepest_level_is_drawn(ctx, tmp_path) -> None:
    from gv.format.layout import MAX_DEPTH

    rho = 1.0
    path, lo, edge = deep_chain(tmp_path / "deep.gvo", MAX_DEPTH, rho)
    sigma = 1.0 / edge  # optical depth 1 across the leaf
    centre = lo + edge / 2
    cam = Camera(tuple(centre + np.array([0, 0, 3 * edge])), tuple(centre), ortho_height=2 * edge)
    s = RenderSettings(density_scale=sigma, opacity_cutoff=1.0, lod_bias=1e-3, step_factor=0.25)
    with Renderer(ctx, path) as r:
        res = r.render_until_converged(cam, 16, 16, s)
        trace = r.render(cam, 16, 16, s, pixel=(8, 8)).trace
    assert_finite(res)
    assert res.stats.converged
    assert trace is not None and trace["level"].max() == MAX_DEPTH
    inside = res.rgba[5:11, 5:11, 3]  # pixel centres well inside the leaf's footprint
    assert np.abs(inside - (1 - math.exp(-rho * sigma * edge))).max() < 1e-3
    assert res.rgba[[0, -1], :, 3].max() == 0.0, "outside the leaf there is nothing"


# ---- noise: many octaves, far lattice coordinates, persistence ---------------------------------


def torus(**kw):
    from gv.tools.hypertexture import HypertextureParams
    from gv.tools.noise import FractalParams

    noise = FractalParams(seed=3, octaves=kw.pop("octaves", 10), persistence=kw.pop("persistence", 0.5))
    return HypertextureParams(noise=noise, max_depth=kw.pop("max_depth", 3), **kw)


def test_24_octaves_bake_only_what_levels_hold(ctx, tmp_path) -> None:
    """Octaves 10..23 are all finer than a depth-3 voxel: 24 octaves cost what 10 cost, and
    the image is as close to its (24-octave) reference as the 10-octave one is to its own."""
    from gv.tools.hypertexture import bake

    cam, psnr, octaves = orbit(3.0, 30, 35), {}, {}
    for n in (10, 24):
        p = torus(octaves=n)
        summary = bake(ctx, p, tmp_path / f"t{n}.gvo")
        octaves[n] = [s.plain_octaves for s in summary.levels]
        res = render(ctx, tmp_path / f"t{n}.gvo", cam, 32, s=RenderSettings(density_scale=10.0))
        ref = reference_hypertexture(p, cam, 32, 32, density_scale=10.0, dt=0.005)
        psnr[n] = image_errors(res.rgba, ref.rgba)["psnr"]
    assert octaves[24] == octaves[10]
    assert psnr[24] > psnr[10] - 0.5


def test_noise_far_out_on_the_lattice(ctx, tmp_path) -> None:
    """frequency 1.2e5: lattice coordinates reach 1e5 over the object and every octave is far
    finer than the finest voxel: the bake evaluates none and stores the bare shape."""
    from gv.format.reader import GvoFile
    from gv.pipelines.reference import dense_finest
    from gv.tools.hypertexture import bake, transfer

    p = torus(octaves=24, frequency=1.2e5)
    summary = bake(ctx, p, tmp_path / "far.gvo")
    assert sum(s.octaves for s in summary.levels) == 0
    assert sum(s.brick for s in summary.levels) > 0
    with GvoFile(tmp_path / "far.gvo") as f:
        dens, _ = dense_finest(f)
        n, lo, size = dens.shape[0] - 2, np.asarray(f.origin), f.size
    t = (np.arange(n) + 0.5) / n * size
    z, y, x = np.meshgrid(lo[2] + t, lo[1] + t, lo[0] + t, indexing="ij")
    bare = transfer(p.base_shape().distance(np.stack([x, y, z], axis=-1)) / p.shell)
    assert np.abs(dens[1:-1, 1:-1, 1:-1] - bare).max() < 1e-3  # f16 storage
    render(ctx, tmp_path / "far.gvo", orbit(3.0, 30, 35), 32, s=RenderSettings(density_scale=10.0))


@pytest.mark.parametrize("persistence", [0.999, -0.999, 1e-6, -1e-6])
def test_extreme_persistence(ctx, tmp_path, persistence) -> None:
    from gv.tools.hypertexture import bake

    big = abs(persistence) > 0.5
    # 5 octaves at frequency 1 all fit a depth-4 level: the render can tell the signs apart
    p = torus(octaves=5 if big else 12, persistence=persistence, amplitude=0.06, frequency=1.0, max_depth=4)
    bake(ctx, p, tmp_path / "p.gvo")
    cam = orbit(3.0, 30, 35)
    s = RenderSettings(density_scale=10.0, lod_bias=0.5, step_factor=0.25, opacity_cutoff=0.999)
    res = render(ctx, tmp_path / "p.gvo", cam, 32, s=s)
    own = reference_hypertexture(p, cam, 32, 32, density_scale=10.0, dt=0.005)
    flipped = dataclasses.replace(p, noise=dataclasses.replace(p.noise, persistence=-persistence))
    other = reference_hypertexture(flipped, cam, 32, 32, density_scale=10.0, dt=0.005)
    e_own, e_other = image_errors(res.rgba, own.rgba)["psnr"], image_errors(res.rgba, other.rgba)["psnr"]
    if big:  # the odd octaves change sign: the image must be nearer its own field (6-7 dB measured)
        assert e_own > e_other + 4.0
    else:  # octave 0 alone to 1e-6: both signs give the same image
        assert image_errors(own.rgba, other.rgba)["max_error"] < 1e-4
        assert abs(e_own - e_other) < 0.01


# ---- ray geometry ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "eye, up",
    [((0.5, 0.5, 3.0), (0, 1, 0)), ((3.0, 0.5, 0.5), (0, 1, 0)), ((0.5, 3.0, 0.5), (0, 0, 1))],
    ids=["z", "x", "y"],
)
def test_rays_exactly_along_an_axis(ctx, blob_file, eye, up) -> None:
    # 33 pixels: the centre pixel's ray is the axis itself; the others hit brick planes nearby
    err = against_reference(ctx, blob_file, Camera(eye, (0.5, 0.5, 0.5), up, fov=30), 33)
    assert err.max() < 2e-3


def test_rays_grazing_brick_faces(ctx, blob_file) -> None:
    # orthographic along -y, pixels 1/16 apart (exact in float32): column (row) k lies in the
    # plane x (z) = 1.5 - k/16, so 12, 16, 20 lie in faces between bricks, 8 and 24 in the
    # volume's own faces, and those rays run along the faces
    cam = Camera((0.5 + 1 / 32, 3.0, 0.5 + 1 / 32), (0.5 + 1 / 32, 0.0, 0.5 + 1 / 32), (0, 0, 1), ortho_height=2.0)
    res = render(ctx, blob_file, cam, 32)
    ref = reference_gvo(blob_file, cam, 32, 32, density_scale=SIGMA, dt=1.0 / 16 / 16).rgba[..., 3]
    alpha = res.rgba[..., 3]
    on_outer = np.zeros((32, 32), dtype=bool)
    on_outer[[8, 24], :] = on_outer[:, [8, 24]] = True
    on_inner = np.zeros((32, 32), dtype=bool)
    on_inner[[12, 16, 20], :] = on_inner[:, [12, 16, 20]] = True
    assert np.abs(alpha - ref)[on_inner & ~on_outer].max() < 2e-3
    # a ray in the volume's own face is a measure-zero case: it may be drawn as the limit from
    # inside (the reference) or from outside (nothing), but as nothing else
    face = on_outer & (np.abs(ref) > 0)
    assert np.all((np.abs(alpha[face] - ref[face]) < 2e-3) | (alpha[face] == 0.0))


@pytest.mark.parametrize(
    "eye", [(0.4, 0.55, 0.45), (0.5, 0.5, 0.5), (0.25, 0.75, 0.5)], ids=["inside", "corner8", "corner_lvl2"]
)
def test_camera_inside_or_on_a_brick_corner(ctx, blob_file, eye) -> None:
    err = against_reference(ctx, blob_file, Camera(eye, (0.95, 0.3, 0.8), fov=70), 24)
    assert err.max() < 2e-3


def test_camera_facing_away(ctx, blob_file) -> None:
    cam = Camera((0.5, 0.5, 1.5), (0.5, 0.5, 4.0), fov=60)
    with Renderer(ctx, blob_file) as r:
        res = r.render(cam, 24, 24, FINEST)
    assert_finite(res)
    assert res.rgba.max() == 0.0 and np.isinf(res.depth).all()
    assert res.stats.requests == 0 and res.stats.hits + res.stats.misses == 0


# ---- empty and opaque objects ------------------------------------------------------------------


def test_empty_object(ctx, tmp_path) -> None:
    with OctreeBuilder(tmp_path / "e.gvo", BrickLayout(4, 1, (DENSITY32,)), origin=(0.0, 0.0, 0.0), size=1.0) as b:
        b.set_empty(b.root)
        path = b.finish({"tool": "test"})
    with Renderer(ctx, path) as r:
        res = r.render(Camera((0.5, 0.5, 0.5), (0.5, 0.5, 0.0), fov=90), 16, 16, FINEST)
    assert_finite(res)
    assert res.rgba.max() == 0.0 and np.isinf(res.depth).all() and res.stats.requests == 0


@pytest.mark.parametrize("sigma", [1.0, 1e3, 1e7])
def test_fully_opaque_object(ctx, tmp_path, sigma) -> None:
    with OctreeBuilder(tmp_path / "o.gvo", BrickLayout(4, 1, (DENSITY32,)), origin=(0.0, 0.0, 0.0), size=1.0) as b:
        b.set_terminal(b.root, {"density": 1.0})
        path = b.finish({"tool": "test"})
    cam = Camera((0.5, 0.5, 2.0), (0.5, 0.5, 0.0), ortho_height=2.0)
    s = RenderSettings(density_scale=sigma, opacity_cutoff=1.0)
    with Renderer(ctx, path) as r:
        res = r.render(cam, 16, 16, s)
    assert_finite(res)
    inside = np.zeros((16, 16), dtype=bool)
    inside[4:12, 4:12] = True  # the cube's footprint: x, y in [0, 1] of [-0.5, 1.5]
    alpha = res.rgba[..., 3]
    assert np.abs(alpha[inside] - (1 - math.exp(-sigma))).max() < 1e-5
    assert alpha[~inside].max() == 0.0 and np.isinf(res.depth[~inside]).all()
    expected = 1.0 + math.log(2.0) / sigma  # entry at distance 1, then opacity 1/2
    if sigma > math.log(2.0):
        assert np.abs(res.depth[inside] - expected).max() < 1e-5 * expected


@pytest.mark.parametrize("sigma", [1.0, 3.0])
def test_camera_inside_a_terminal_node(ctx, tmp_path, sigma) -> None:
    """From inside a constant medium each ray's opacity is 1 - exp(-sigma L), L its way out."""
    from gv.pipelines.reference import box_chords

    with OctreeBuilder(tmp_path / "o.gvo", BrickLayout(4, 1, (DENSITY32,)), origin=(0.0, 0.0, 0.0), size=1.0) as b:
        b.set_terminal(b.root, {"density": 1.0})
        path = b.finish({"tool": "test"})
    cam = Camera((0.4, 0.55, 0.5), (0.9, 0.3, 1.0), fov=80)
    with Renderer(ctx, path) as r:
        res = r.render(cam, 16, 16, RenderSettings(density_scale=sigma, opacity_cutoff=1.0))
    assert_finite(res)
    o, d = cam.rays(16, 16)
    t0, t1 = box_chords(o.reshape(-1, 3), d.reshape(-1, 3), np.zeros(3), 1.0)
    expected = 1 - np.exp(-sigma * (t1 - t0)).reshape(16, 16)
    assert np.abs(res.rgba[..., 3] - expected).max() < 1e-5
