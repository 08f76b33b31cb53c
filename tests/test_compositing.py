"""Compositing with triangle scenes (seed §2), judged by Embree pixel by pixel.

Known answer first: a constant medium cut by a plane, whose colour is exactly
(1 − e^(−σd))·emission + e^(−σd)·plane. Then boxes in front of and behind a volume, and a
baked mesh against the same mesh in Embree. Allowed mismatch for the latter: coverage may
differ only on pixels within one finest voxel (projected) of Embree's silhouette; depth
agrees within one finest voxel where the volume is opaque.
"""

from __future__ import annotations

import manifold3d
import numpy as np
import pytest

from gv.errors import GvInputError
from gv.format.builder import OctreeBuilder
from gv.format.channels import COLOR, DENSITY, BrickLayout
from gv.pipelines import Pipeline
from gv.pipelines.io_slots import Slot
from gv.pipelines.storage import DepthFormat, HostArray
from gv.runtime import depth as depthconv
from gv.runtime.camera import Camera, eye_depth_per_distance
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.runtime.triangles import TriangleMesh, TriangleScene
from gv.tools.mesh_bake import bake_mesh
from gv.tools.sample import bake_sphere

W = H = 48


def constant_cube(path, density: float = 1.0) -> None:
    layout = BrickLayout(8, 1, (DENSITY, COLOR))
    with OctreeBuilder(path, layout, origin=(-1.0, -1.0, -1.0), size=2.0) as b:
        b.set_terminal(b.root, {"density": density, "color": (1.0, 1.0, 1.0, 1.0)})
        b.finish()


def quad(z: float, half: float, color) -> TriangleMesh:
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return TriangleMesh(v, np.array([[0, 1, 2], [0, 2, 3]]), color=color)


def box(centre, half: float, color) -> TriangleMesh:
    cube = TriangleMesh.from_manifold(manifold3d.Manifold.cube((2 * half,) * 3, center=True), color=color)
    m = np.eye(4)
    m[:3, 3] = centre
    return TriangleMesh(cube.vertices, cube.faces, color=color, model_matrix=m)


def composite(ctx, path, camera, triangles: TriangleScene, settings: RenderSettings, size=(W, H)):
    tri = triangles.render(camera, *size)
    with Renderer(ctx, path, cache_mb=32) as r:
        res = r.render_until_converged(camera, *size, settings, max_frames=20)
        # the converged cache, now with the triangles as limit and background
        out = r.render(camera, *size, settings, depth_limit=tri.ray_distance, color_in=tri.rgba)
    return tri, res, out


@pytest.mark.parametrize("sigma", [0.3, 2.0])
def test_plane_cutting_a_constant_medium_is_exact(ctx, tmp_path, sigma: float) -> None:
    path = tmp_path / "cube.gvo"
    constant_cube(path)
    cam = Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), ortho_height=1.5)  # rays parallel to z
    plane = TriangleScene([quad(0.0, 10.0, (0.2, 0.4, 0.9))])
    tri, _, out = composite(ctx, path, cam, plane, RenderSettings(density_scale=sigma, opacity_cutoff=1.0))
    transmit = np.exp(-sigma * 1.0)  # the medium from z = 1 to the plane at z = 0
    expect = (1 - transmit) * 1.0 + transmit * tri.rgba[..., :3]
    np.testing.assert_allclose(out.rgba[..., :3], expect, atol=2e-5)
    np.testing.assert_allclose(out.rgba[..., 3], 1.0, atol=1e-6)
    # depth: where opacity reaches one half inside the medium, else the plane behind it
    want = 4.0 + np.log(2.0) / sigma if 1 - transmit >= 0.5 else 5.0
    np.testing.assert_allclose(out.depth, want, rtol=1e-5)


def test_boxes_in_front_and_behind(ctx, tmp_path) -> None:
    path = bake_sphere(tmp_path / "s.gvo", depth=3, radius=0.7, shell=0.2)
    cam = Camera((0.0, 0.0, 4.0), (0.0, 0.0, 0.0), fov=40.0)
    settings = RenderSettings(density_scale=40.0)
    front = TriangleScene([box((0.5, 0.5, 1.6), 0.3, (0.1, 0.9, 0.1))])
    tri, alone, out = composite(ctx, path, cam, front, settings)
    hit = tri.mesh_index == 0
    assert hit.sum() > 20
    # in front: the box hides the volume completely, colour and depth are the box's
    np.testing.assert_allclose(out.rgba[hit], tri.rgba[hit], atol=1e-6)
    np.testing.assert_allclose(out.depth[hit], tri.ray_distance[hit], rtol=1e-6)
    np.testing.assert_allclose(out.rgba[~hit], alone.rgba[~hit], atol=1e-6)

    behind = TriangleScene([box((0.0, 0.0, -2.0), 1.5, (0.9, 0.1, 0.1))])
    tri, alone, out = composite(ctx, path, cam, behind, settings)
    both = (tri.mesh_index == 0) & (alone.rgba[..., 3] > 0)
    assert both.sum() > 100
    # behind: the volume over the box, exactly "over" with premultiplied colours
    over = alone.rgba + (1 - alone.rgba[..., 3:4]) * tri.rgba
    np.testing.assert_allclose(out.rgba[both], over[both], atol=1e-5)
    opaque = both & (alone.rgba[..., 3] > 0.99)  # rays stop at the default opacity cutoff, 0.995
    assert opaque.sum() > 50
    np.testing.assert_allclose(out.rgba[opaque, 0], alone.rgba[opaque, 0], atol=0.01)  # box red barely shows


def test_baked_mesh_against_the_same_mesh_in_embree(ctx, tmp_path) -> None:
    """A sphere mesh baked at depth 4, against Embree on the same mesh.

    Coverage (opacity > ½) may differ only where the pixel's ray passes within one finest
    voxel of the silhouette: the baked surface is a one-voxel density ramp, and grazing rays
    through its outer half do become opaque. Depth agrees within one finest voxel, measured
    along the surface normal.
    """
    radius = 0.8
    sphere = TriangleMesh.from_manifold(manifold3d.Manifold.sphere(radius, 96))
    depth = 4
    bake_mesh(tmp_path / "m.gvo", sphere.vertices, sphere.faces, depth=depth)
    n = 64
    cam = Camera((0.3, 0.4, 3.0), (0.0, 0.0, 0.0), fov=40.0)
    tri = TriangleScene([sphere]).render(cam, n, n)
    with Renderer(ctx, tmp_path / "m.gvo", cache_mb=64) as r:
        voxel = r.gvo.size / (r.gvo.layout.brick_res << depth)
        vol = r.render_until_converged(cam, n, n, RenderSettings(density_scale=300.0, step_factor=0.25, lod_bias=0.1))
    origins, dirs = cam.rays(n, n)
    miss_distance = np.linalg.norm(np.cross(-origins, dirs), axis=-1)  # ray to the centre
    band = np.abs(miss_distance - radius) <= voxel
    embree_mask = tri.mesh_index == 0
    gv_mask = vol.rgba[..., 3] > 0.5
    mismatch = embree_mask != gv_mask
    assert embree_mask.sum() > 1000
    assert not np.any(mismatch & ~band), f"{int((mismatch & ~band).sum())} pixels disagree off the silhouette"
    # depth: within one finest voxel measured along the surface normal (a grazing ray crosses
    # the one-voxel ramp over a longer stretch: |Δt|·cos θ is the distance to the surface)
    inner = embree_mask & gv_mask & ~band
    cos_incidence = np.sqrt(np.clip(1 - (miss_distance / radius) ** 2, 0, 1))
    assert np.max(np.abs(vol.depth[inner] - tri.ray_distance[inner]) * cos_incidence[inner]) <= voxel


NEAR, FAR = 0.1, 100.0
# a buffer full of one value that means "nothing in front of the volume" (gv.runtime.depth):
# "limit" is the renderer's own input, a ray distance; the rest go through a convention
EMPTY_BUFFERS = [
    *[("limit", v) for v in (np.nan, np.inf, 0.0, -1.0)],
    ("gl", 1.0),
    ("reversed", 0.0),
    *[(c, v) for c in ("eye", "ray", "exr") for v in (0.0, np.nan, np.inf, -1.0)],
]


def eye_dirs(cam: Camera, w: int, h: int) -> np.ndarray:
    """The unit rays in eye space (camera looking down −z), as the depth conventions take them."""
    _, d = cam.rays(w, h)
    _, fwd, right, up = cam.basis(w, h)
    axes = [v / np.linalg.norm(v) for v in (right, up, fwd)]
    return np.stack([d @ axes[0], d @ axes[1], -(d @ axes[2])], axis=-1)


def limited_renders(ctx, path, cam, convention: str, buffer: np.ndarray, n: int = 32):
    """(free, host-converted, device-converted) renders against a depth buffer.

    Host: gv.runtime.depth.to_eye, then eye depth / cos is the ray limit. Device: the pipeline's
    depth input slot (kernels/depth.h). Both layers must read the buffer alike."""
    if convention == "limit":
        limit = buffer
    else:
        eye = depthconv.to_eye(buffer, convention, near=NEAR, far=FAR, dirs_eye=eye_dirs(cam, n, n))
        limit = (eye / eye_depth_per_distance(cam, n, n)).astype(np.float32)
    with Renderer(ctx, path, cache_mb=16) as r:
        free = r.render_until_converged(cam, n, n)
        host = r.render(cam, n, n, depth_limit=limit)
    if convention == "limit":
        return free, host, None
    with Pipeline(path, device=ctx, cache_mb=16) as gv:
        gv.set_io(Slot.I_DEPTH, HostArray(buffer, depth=DepthFormat(convention, NEAR, FAR)))
        device = gv.render(cam, n, n)
    return free, host, device


@pytest.mark.parametrize("convention, fill", EMPTY_BUFFERS)
def test_depth_buffers_without_occluders(ctx, tmp_path, convention: str, fill: float) -> None:
    """Cleared buffers (gl 1, reversed-Z 0), NaN, ±inf and linear depth <= 0 render exactly
    what no depth input renders, through the host conversion and the device one."""
    path = bake_sphere(tmp_path / "s.gvo", depth=2)
    cam = Camera((0.0, 0.5, 3.0), (0.0, 0.0, 0.0), fov=45.0)
    free, *limited = limited_renders(ctx, path, cam, convention, np.full((32, 32), fill, np.float32))
    assert free.rgba[..., 3].max() > 0.3  # there is a volume to hide
    for out in limited:
        if out is None:
            continue
        assert np.isfinite(out.rgba).all() and not np.isnan(out.depth).any()
        np.testing.assert_array_equal(out.rgba, free.rgba)
        np.testing.assert_array_equal(out.depth, free.depth)


@pytest.mark.parametrize("convention, fill", [("gl", 0.0), ("reversed", 1.0)])
def test_window_depth_at_the_near_plane_hides_the_volume(ctx, tmp_path, convention: str, fill: float) -> None:
    """gl 0 and reversed-Z 1 are a surface at the near plane: the volume, all of it beyond
    the near plane, contributes nothing, and the depth out is the near plane's."""
    path = bake_sphere(tmp_path / "s.gvo", depth=2)
    cam = Camera((0.0, 0.5, 3.0), (0.0, 0.0, 0.0), fov=45.0)
    free, host, device = limited_renders(ctx, path, cam, convention, np.full((32, 32), fill, np.float32))
    assert free.rgba[..., 3].max() > 0.3
    near_t = NEAR / eye_depth_per_distance(cam, 32, 32)  # the near plane along each unit ray
    for out in (host, device):
        assert np.isfinite(out.rgba).all() and np.isfinite(out.depth).all()
        np.testing.assert_array_equal(out.rgba, 0.0)
        np.testing.assert_allclose(out.depth, near_t, rtol=1e-6)  # float32 limit and depth


def test_wrong_depth_buffer_is_refused_before_device_work(ctx, tmp_path) -> None:
    path = bake_sphere(tmp_path / "s.gvo", depth=1)
    cam = Camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0))
    with Renderer(ctx, path, cache_mb=8) as r:
        frame = r.frame
        with pytest.raises(GvInputError, match="shape"):
            r.render(cam, 16, 16, depth_limit=np.zeros((16, 15), np.float32))
        with pytest.raises(GvInputError, match="dtype"):
            r.render(cam, 16, 16, depth_limit=np.zeros((16, 16), np.int32))
        with pytest.raises(GvInputError, match="shape"):
            r.render(cam, 16, 16, color_in=np.zeros((16, 16, 3), np.float32))
        assert r.frame == frame  # nothing was rendered
