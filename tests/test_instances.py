"""Instancing (seed §3): scaled instances (0.25 … 4 against bigger bakes; 1e-4 … 1e4 against
the unit instance), BVH against the reference loop, refusals."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.views import SETTINGS, grid, matrix

from gv.errors import GvInputError
from gv.runtime.camera import Camera
from gv.runtime.instances import Instance, build_bvh, decompose, world_boxes
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.tools.sample import bake_sphere


def render(ctx, path, camera, size, instances=None, bvh=True, settings=SETTINGS):
    with Renderer(ctx, path, cache_mb=64) as r:
        if instances is not None:
            r.set_instances(instances, bvh=bvh)
        return r.render_until_converged(camera, size, size, settings)


@pytest.mark.parametrize("s", [0.25, 4.0])
def test_scaled_instance_renders_like_a_bigger_bake(ctx, sphere, tmp_path, s: float) -> None:
    """seed §2.3: an object scaled by s renders like the same object baked s times larger."""
    big = bake_sphere(tmp_path / "big.gvo", depth=3, radius=0.7, shell=0.3, scale=s)
    cam = Camera((1.2 * s, 0.9 * s, 3.4 * s), (0.0, 0.0, 0.0), fov=40.0)
    scaled = render(ctx, sphere, cam, 48, [Instance(matrix(scale=s), shading="lit")])
    baked = render(ctx, big, cam, 48)
    np.testing.assert_allclose(scaled.rgba, baked.rgba, atol=2e-3)
    hit = np.isfinite(baked.depth)
    assert np.array_equal(np.isfinite(scaled.depth), hit)
    np.testing.assert_allclose(scaled.depth[hit], baked.depth[hit], rtol=1e-3)


def test_bvh_matches_the_reference_loop_on_27_instances(ctx, sphere) -> None:
    """The seed's 3×3×3 grid: per-ray BVH traversal gives the loop's image.

    Instances are composited one after the other in the order the ray enters them; both
    paths follow that order exactly, whatever the overlaps of the boxes."""
    cam = Camera((2.5, 2.0, 6.0), (0.0, 0.0, 0.0), fov=45.0)
    inst = grid(3, 1.0)
    looped = render(ctx, sphere, cam, 64, inst, bvh=False)
    traversed = render(ctx, sphere, cam, 64, inst, bvh=True)
    np.testing.assert_allclose(traversed.rgba, looped.rgba, atol=1e-5)
    assert np.array_equal(np.isfinite(traversed.depth), np.isfinite(looped.depth))
    assert (looped.rgba[..., 3] > 0.5).mean() > 0.2  # the grid covers the image well


def test_cameras_taken_in_turn_each_get_their_own_placement(ctx, sphere) -> None:
    """Each frame places the instances for its own camera in one of two host copies: views
    taken in turn give each view's picture every time (a copy placed for the other camera,
    or not the one sent, would show the other view's instances)."""
    cams = [Camera((2.5, 2.0, 6.0), (0.0, 0.0, 0.0), fov=45.0), Camera((-5.0, 1.0, 3.5), (0.3, 0.0, 0.0), fov=45.0)]
    with Renderer(ctx, sphere, cache_mb=64) as r:
        r.set_instances(grid(3, 1.0))
        for cam in cams:
            r.render_until_converged(cam, 48, 48, SETTINGS)
        frames = [r.render(cams[k % 2], 48, 48, SETTINGS).rgba for k in range(5)]
    assert np.abs(frames[0] - frames[1]).max() > 0.1
    for k in range(2, 5):
        np.testing.assert_array_equal(frames[k], frames[k % 2])


def test_bvh_matches_the_loop_when_rays_cross_many_batches(ctx, sphere) -> None:
    """Rows of faint overlapping instances seen end-on: each ray enters up to ~40 of them,
    several BVH passes of GV_BATCH each, and the passes must neither skip nor repeat one."""
    cam = Camera((0.3, 0.25, 9.0), (0.0, 0.0, -10.0), fov=30.0)
    inst = []
    for k in range(40):
        for x in (-0.6, 0.0, 0.6):
            m = matrix((x + 0.05 * k % 0.3, 0.1 * (k % 3), -0.55 * k), 0.45, 0.4 * k)
            inst.append(Instance(m, color=(0.2 + 0.02 * k, 0.5, 1.0 - 0.02 * k), opacity=0.06))
    looped = render(ctx, sphere, cam, 40, inst, bvh=False)
    traversed = render(ctx, sphere, cam, 40, inst, bvh=True)
    np.testing.assert_allclose(traversed.rgba, looped.rgba, atol=1e-5)
    assert np.array_equal(np.isfinite(traversed.depth), np.isfinite(looped.depth))
    # the rows are faint: the middle of the image sees through many of them
    assert 0.3 < looped.rgba[20, 20, 3] < 0.99


def test_front_to_back_order_between_instances(ctx, sphere) -> None:
    """Two coloured instances on the view axis: the nearer one's colour dominates."""
    cam = Camera((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), fov=20.0)
    red = Instance(matrix((0.0, 0.0, 1.0), 0.5), color=(1.0, 0.0, 0.0))
    blue = Instance(matrix((0.0, 0.0, -1.0), 0.5), color=(0.0, 0.0, 1.0))
    for order in ([red, blue], [blue, red]):
        for bvh in (False, True):
            img = render(ctx, sphere, cam, 16, order, bvh=bvh).rgba
            centre = img[8, 8]
            assert centre[0] > 2 * centre[2], (order, bvh)


def test_bvh_boxes_contain_their_instances() -> None:
    inst = grid(4, 1.3)
    boxes = world_boxes(inst, np.array([-1.0, -1.0, -1.0]), 2.0, np.zeros(3))
    nodes, order = build_bvh(boxes)
    assert sorted(order.tolist()) == list(range(len(inst)))
    leaves = nodes[nodes["count"] > 0]
    assert int(leaves["count"].sum()) == len(inst)
    for leaf in leaves:
        for k in range(leaf["first"], leaf["first"] + leaf["count"]):
            b = boxes[order[k]]
            assert np.all(leaf["lo"][:3] <= b[0]) and np.all(leaf["hi"][:3] >= b[1])


@pytest.mark.parametrize(
    "m, message",
    [
        (np.diag([1.0, 2.0, 1.0, 1.0]), "non-uniform scale"),
        (np.diag([0.0, 0.0, 0.0, 1.0]), "singular"),
        (np.full((4, 4), np.nan), "finite"),
        (np.diag([-1.0, 1.0, 1.0, 1.0]), "mirror"),
        (np.eye(3), "4×4"),
    ],
)
def test_bad_model_matrices_are_refused(m, message: str) -> None:
    with pytest.raises(GvInputError, match=message):
        Instance(m)


def test_decompose_round_trip() -> None:
    r, s, t = decompose(matrix((1.0, 2.0, 3.0), 2.5, 0.7))
    assert s == pytest.approx(2.5) and np.allclose(t, (1, 2, 3)) and np.allclose(r @ r.T, np.eye(3))


def test_instance_list_with_nan_is_refused_before_device_work(ctx, sphere) -> None:
    with Renderer(ctx, sphere, cache_mb=8) as r:
        with pytest.raises(GvInputError):
            r.set_instances([Instance(np.eye(4)), Instance(matrix((np.nan, 0.0, 0.0)))])
        with pytest.raises(GvInputError, match="at least one"):
            r.set_instances([])


def test_occupied_box_and_sphere_hold_every_non_empty_leaf_and_little_else(tmp_path) -> None:
    from gv.format.layout import EMPTY, NONE
    from gv.format.occupancy import occupied_box, occupied_radius
    from gv.format.reader import GvoFile

    small = bake_sphere(tmp_path / "small.gvo", depth=4, radius=0.4, shell=0.2)
    with GvoFile(small) as f:
        nodes = f.nodes.copy()
    lo, hi = occupied_box(nodes)
    # the same box by recursion over the tree, leaf by leaf
    leaves = []

    def walk(node: int, cell: tuple[int, int, int], level: int) -> None:
        if nodes["kind"][node] == EMPTY:
            return
        if nodes["child"][node] == NONE:
            leaves.append((np.array(cell) / 2**level, (np.array(cell) + 1) / 2**level))
            return
        for k in range(8):
            walk(int(nodes["child"][node]) + k, tuple(2 * c + ((k >> a) & 1) for a, c in enumerate(cell)), level + 1)

    walk(0, (0, 0, 0), 0)
    assert leaves
    np.testing.assert_array_equal(lo, np.min([a for a, _ in leaves], axis=0))
    np.testing.assert_array_equal(hi, np.max([b for _, b in leaves], axis=0))
    # a sphere of radius 0.6 in a cube of half-edge 1 leaves the cube's rim empty
    assert np.all(lo >= 0.125) and np.all(hi <= 0.875)
    # the sphere about the box's centre reaches the farthest corner of a leaf, and no farther
    centre = 0.5 * (lo + hi)
    corners = [np.where([(k >> a) & 1 for a in range(3)], b, a) for a, b in leaves for k in range(8)]
    farthest = max(float(np.linalg.norm(c - centre)) for c in corners)
    assert occupied_radius(nodes, centre) == pytest.approx(farthest, rel=1e-12)
    # round: the sphere misses the box's corners (rays through them are not marched)
    assert farthest < 0.9 * float(np.linalg.norm(hi - centre))


def test_clipping_rays_to_the_occupied_box_changes_no_pixel(ctx, tmp_path, monkeypatch) -> None:
    """Outside the occupied box and sphere every node is empty: clipping the rays there (the default)
    renders what marching the whole root cube renders, from outside and from inside the cube."""
    import gv.runtime.renderer as renderer_mod

    small = bake_sphere(tmp_path / "small.gvo", depth=4, radius=0.4, shell=0.2)
    settings = RenderSettings(density_scale=8.0, step_factor=0.5, lod_bias=0.5)
    cams = [Camera((1.6, 1.1, 2.9), (0.0, 0.0, 0.0), fov=40.0), Camera((0.9, 0.1, 0.8), (0.0, 0.0, 0.0), fov=70.0)]
    clipped = [render(ctx, small, cam, 48, settings=settings) for cam in cams]
    monkeypatch.setattr(renderer_mod, "occupied_bounds", lambda nodes: (np.zeros(3), np.ones(3), 0.5 * 3**0.5))
    whole = [render(ctx, small, cam, 48, settings=settings) for cam in cams]
    for a, b in zip(clipped, whole, strict=True):
        assert (b.rgba[..., 3] > 0.5).mean() > 0.05  # the sphere is in view
        # the marches start from different points, so positions round differently: up to
        # 1.4e-6 on PoCL; 2.9e-5 in 2 of 9216 values on an H100, whose hardware filter has
        # 8-bit weights (a position rounded the other way can take the next weight)
        np.testing.assert_allclose(a.rgba, b.rgba, atol=1e-4)
        assert np.array_equal(np.isfinite(a.depth), np.isfinite(b.depth))
    # and the comparison can fail: a sphere 30% smaller cuts the object (the leaves' far
    # corners reach beyond the visible density, so 15-25% smaller still cut nothing seen)
    from gv.format.occupancy import occupied_bounds

    def shrunk(nodes):
        lo, hi, radius = occupied_bounds(nodes)
        return lo, hi, 0.7 * radius

    monkeypatch.setattr(renderer_mod, "occupied_bounds", shrunk)
    cut = render(ctx, small, cams[0], 48, settings=settings)
    assert np.abs(cut.rgba - whole[0].rgba).max() > 0.05


SCALES = (1e-4, 1e-2, 1.0, 1e2, 1e4)


def scaled_view(ctx, path, s: float, extinction: float = 1.0):
    """One instance, rotation · uniform scale s · translation, its camera scaled along.

    World extinction is density_scale · density per world unit and an instance scaled by s is
    s times longer along every ray, so density_scale / s keeps each ray's optical depth.
    Software filtering: a hardware filter's 8-bit weights would add their own rounding."""
    centre = s * np.array([0.3, -0.2, 0.1])
    cam = Camera(tuple(s * np.array([1.2, 0.9, 3.4])), tuple(centre), fov=40.0)
    settings = RenderSettings(density_scale=6.0 * extinction / s, step_factor=0.25, opacity_cutoff=1.0)
    with Renderer(ctx, path, cache_mb=64, filter="sw") as r:
        r.set_instances([Instance(matrix(centre, s, 0.7), shading="lit")], bvh=False)
        return r.render_until_converged(cam, 32, 32, settings)


@pytest.fixture(scope="module")
def unit_view(ctx, sphere):
    return scaled_view(ctx, sphere, 1.0)


@pytest.mark.parametrize("s", SCALES)
def test_instance_scales_keep_the_picture(ctx, sphere, unit_view, s: float) -> None:
    """Instance scales 1e-4 … 1e4 draw the s = 1 picture, depth scaled by s.

    On PoCL the images differ by at most 2.5e-6 and depth by 1e-6 relative (float32 rounding
    of model positions; the renderer keeps them relative to the camera): the bounds 1e-5 and
    1e-5 leave 4x and 10x room, and a 1 % error in the extinction moves pixels by 3.7e-3."""
    img = scaled_view(ctx, sphere, s)
    assert np.isfinite(img.rgba).all(), "NaN/Inf in the image"
    assert not np.isnan(img.depth).any() and not np.isneginf(img.depth).any()
    assert (unit_view.rgba[..., 3] > 0.5).mean() > 0.2  # the sphere fills much of the view
    assert np.abs(img.rgba - unit_view.rgba).max() <= 1e-5
    hit = np.isfinite(unit_view.depth)
    assert hit.any() and np.array_equal(np.isfinite(img.depth), hit)
    rel = np.abs(img.depth[hit] / s - unit_view.depth[hit]) / unit_view.depth[hit]
    assert rel.max() <= 1e-5
    if s != 1.0:  # the bound is tight enough to see 1 % more optical depth
        off = scaled_view(ctx, sphere, s, extinction=1.01)
        assert np.abs(off.rgba - unit_view.rgba).max() > 1e-3
