"""The OpenGL path (seed Fig. 15c): an application draws triangles with moderngl, then
``Pipeline.draw`` composites the volume into its framebuffer; checked against the Embree
path on the same scene. Headless: Mesa's EGL (llvmpipe)."""

from __future__ import annotations

import math

import moderngl
import numpy as np
import pytest

from gv.pipelines import Pipeline
from gv.pipelines.opengl import camera_from_gl
from gv.runtime import depth as depthconv
from gv.runtime.camera import eye_depth_per_distance
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.runtime.triangles import TriangleMesh, TriangleScene
from gv.tools.sample import bake_sphere

W, H = 64, 48
NEAR, FAR = 0.5, 20.0
PLANE_COLOUR = (0.2, 0.5, 0.9)
# the left half of the z = 0 plane: it cuts the sphere in half there, and leaves the right half
# of the frame at the cleared depth, where only draw() can write a depth
PLANE = np.array([[-3, -3, 0.0], [0, -3, 0.0], [-3, 3, 0.0], [0, 3, 0.0]])


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    f = (target - eye) / np.linalg.norm(target - eye)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov: float, aspect: float, n: float, f: float) -> np.ndarray:
    t = 1.0 / math.tan(math.radians(fov) / 2)
    return np.array(
        [[t / aspect, 0, 0, 0], [0, t, 0, 0], [0, 0, (f + n) / (n - f), 2 * f * n / (n - f)], [0, 0, -1, 0]]
    )


def draw_plane(gl, fbo, mvp: np.ndarray) -> None:
    prog = gl.program(
        vertex_shader="#version 330\nuniform mat4 mvp; in vec3 p; void main() { gl_Position = mvp * vec4(p, 1.0); }",
        fragment_shader="#version 330\nuniform vec3 c; out vec4 o; void main() { o = vec4(c, 1.0); }",
    )
    quad = PLANE.astype("f4")
    vao = gl.vertex_array(prog, [(gl.buffer(quad.tobytes()), "3f", "p")])
    prog["mvp"].write(mvp.T.astype("f4").tobytes())  # moderngl takes column-major bytes
    prog["c"].value = PLANE_COLOUR
    fbo.use()
    fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
    gl.enable(gl.DEPTH_TEST)
    vao.render(gl.TRIANGLE_STRIP)


@pytest.fixture(scope="module")
def gl():
    context = moderngl.create_standalone_context(backend="egl")
    yield context
    context.release()


def test_camera_from_gl_matrices() -> None:
    view, proj = look_at((1.0, 2.0, 4.0), (0.0, 0.0, 0.0)), perspective(40.0, W / H, NEAR, FAR)
    cam, n, f = camera_from_gl(view, proj)
    assert (n, f) == pytest.approx((NEAR, FAR))
    assert cam.fov == pytest.approx(40.0)
    np.testing.assert_allclose(cam.position, (1.0, 2.0, 4.0), atol=1e-12)


def read_depth(fbo) -> np.ndarray:
    """The framebuffer's window depth, row 0 at the top."""
    return np.frombuffer(fbo.read(components=1, attachment=-1, dtype="f4"), np.float32).reshape(H, W)[::-1].copy()


def test_draw_composites_like_the_embree_path(gl, tmp_path) -> None:
    path = bake_sphere(tmp_path / "s.gvo", depth=3, radius=0.8, shell=0.2)
    eye = (0.0, 0.0, 4.0)
    view, proj = look_at(eye, (0.0, 0.0, 0.0)), perspective(40.0, W / H, NEAR, FAR)
    fbo = gl.framebuffer(
        color_attachments=[gl.texture((W, H), 4, dtype="f4")], depth_attachment=gl.depth_texture((W, H))
    )
    draw_plane(gl, fbo, proj @ view)
    before = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(H, W, 4)[::-1].copy()
    zbuf_before = read_depth(fbo)
    settings = RenderSettings(density_scale=15.0)
    with Pipeline.open(path) as gv:
        gv.render(camera_from_gl(view, proj)[0], W, H, settings=settings)  # warm the cache
        drawn = gv.draw(gl, view, proj, fbo=fbo, settings=settings)
    after = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(H, W, 4)[::-1]
    zbuf = read_depth(fbo)
    # the framebuffer now holds the volume over the plane, premultiplied
    expect = drawn.rgba + (1 - drawn.rgba[..., 3:4]) * before
    np.testing.assert_allclose(after, expect, atol=1e-5)

    # the Embree path on the same scene: the plane as the judge of occlusion
    cam = camera_from_gl(view, proj)[0]
    plane = TriangleMesh(PLANE, np.array([[0, 1, 2], [1, 3, 2]]), PLANE_COLOUR)
    tri = TriangleScene([plane]).render(cam, W, H)
    with Renderer(None, path) as r:
        r.render_until_converged(cam, W, H, settings)
        judged = r.render(cam, W, H, settings, depth_limit=tri.ray_distance)
    # the GL depth buffer (24-bit) and Embree's t give the same occlusion
    np.testing.assert_allclose(drawn.rgba, judged.rgba, atol=2e-3)
    covered = judged.rgba[..., 3] > 0.1
    assert covered.mean() > 0.2

    # depth: draw() writes the volume's depth where its opacity reached depth_threshold
    # (0.5), and leaves the plane's or the cleared depth elsewhere
    cleared = zbuf_before == 1.0
    assert 0.3 < cleared.mean() < 0.7  # the right half of the frame has no triangle
    alpha = judged.rgba[..., 3]
    opaque, clear = alpha > 0.9, alpha < 0.01
    # both halves have volume over them: over the plane and over nothing
    assert np.count_nonzero(opaque & cleared) > 50 and np.count_nonzero(opaque & ~cleared) > 50
    assert np.count_nonzero(clear & cleared) > 50 and np.count_nonzero(clear & ~cleared) > 50
    assert np.all(zbuf[opaque] < zbuf_before[opaque])  # in front of the plane, and of the far plane
    # at the Embree path's depth (ray distance to eye depth): within 1e-3 units, 30x below the
    # finest voxel (2 / 64 units) and far above the 24-bit depth buffer's step (~1e-6 units here)
    cos = eye_depth_per_distance(cam, W, H)
    written = depthconv.to_eye(zbuf, "gl", near=NEAR, far=FAR)
    np.testing.assert_allclose(written[opaque], (judged.depth * cos)[opaque], atol=1e-3)
    # where the volume is transparent the depth goes through to eye distance and back: the
    # plane's depth within 16 steps of the 24-bit buffer (2^-24 each), the cleared one exactly
    np.testing.assert_allclose(zbuf[clear], zbuf_before[clear], rtol=0, atol=16 * 2.0**-24)
    assert np.all(zbuf[clear & cleared] == 1.0)
