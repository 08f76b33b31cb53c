"""Drawing into an OpenGL application's framebuffer (seed §5.2, Fig. 15c), with moderngl.

The application draws its triangles, then calls ``draw``: gv reads the framebuffer's depth,
cone-traces the volume against it (rays stop at the triangles), and blends the result in
with one full-screen pass: colour by premultiplied alpha blending (ONE, ONE_MINUS_SRC_ALPHA),
depth by writing the volume's depth where it is opaque enough (the triangles' elsewhere).
Neither PoCL nor NVIDIA's OpenCL shares GL objects here, so the frame travels through host
copies (pipelines/storage.py, GLTexture, does the same for I/O slots).

OpenGL conventions: column-vector matrices (moderngl takes them transposed, as bytes),
window depth in [0, 1] with glDepthRange(0, 1), row 0 at the bottom.
"""

from __future__ import annotations

import math

import numpy as np

from gv.errors import GvInputError
from gv.runtime import depth as depthconv
from gv.runtime.camera import Camera

_VERTEX = """
#version 330
in vec2 corner;
out vec2 uv;
void main() { uv = corner * 0.5 + 0.5; gl_Position = vec4(corner, 0.0, 1.0); }
"""
_FRAGMENT = """
#version 330
uniform sampler2D rgba;
uniform sampler2D zbuf;
in vec2 uv;
out vec4 colour;
void main() { colour = texture(rgba, uv); gl_FragDepth = texture(zbuf, uv).r; }
"""


def camera_from_gl(view: np.ndarray, projection: np.ndarray) -> tuple[Camera, float, float]:
    """(Camera, near, far) of an OpenGL view matrix and symmetric perspective projection."""
    v = np.asarray(view, dtype=np.float64)
    p = np.asarray(projection, dtype=np.float64)
    if v.shape != (4, 4) or p.shape != (4, 4) or not (np.all(np.isfinite(v)) and np.all(np.isfinite(p))):
        raise GvInputError("view and projection must be finite 4×4 matrices")
    if p[3, 2] != -1.0 or abs(p[0, 2]) > 1e-9 or abs(p[1, 2]) > 1e-9:
        raise GvInputError("draw() supports symmetric perspective projections (glFrustum/gluPerspective)")
    inv = np.linalg.inv(v)
    eye = inv[:3, 3]
    forward = -inv[:3, 2]
    up = inv[:3, 1]
    fov = math.degrees(2.0 * math.atan(1.0 / p[1, 1]))
    c, d = p[2, 2], p[2, 3]  # C = (f+n)/(n-f), D = 2fn/(n-f)
    near, far = d / (c - 1.0), d / (c + 1.0)
    depthconv.check_near_far(near, far, "gl")
    cam = Camera(tuple(eye), tuple(eye + forward), tuple(up), fov)
    return cam, near, far


class GLCompositor:
    """The GL side of ``Pipeline.draw``: reads the framebuffer and blends the volume in."""

    def __init__(self, gl) -> None:
        self.gl = gl
        self.program = gl.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
        quad = np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4")
        self.vbo = gl.buffer(quad.tobytes())
        self.vao = gl.vertex_array(self.program, [(self.vbo, "2f", "corner")])

    def read(self, fbo, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """(window depth (H, W), colour (H, W, 4) float) with row 0 at the top."""
        depth = np.frombuffer(fbo.read(components=1, attachment=-1, dtype="f4"), dtype=np.float32).reshape(
            height, width
        )
        colour = np.frombuffer(fbo.read(components=4, dtype="f4"), dtype=np.float32).reshape(height, width, 4)
        return depth[::-1].copy(), colour[::-1].copy()

    def blend(self, fbo, rgba: np.ndarray, window_depth: np.ndarray) -> None:
        h, w = window_depth.shape
        gl = self.gl
        colour_tex = gl.texture((w, h), 4, np.ascontiguousarray(rgba[::-1], dtype=np.float32).tobytes(), dtype="f4")
        depth_tex = gl.texture(
            (w, h), 1, np.ascontiguousarray(window_depth[::-1], dtype=np.float32).tobytes(), dtype="f4"
        )
        for tex in (colour_tex, depth_tex):
            tex.filter = (gl.NEAREST, gl.NEAREST)
        try:
            fbo.use()
            colour_tex.use(0)
            depth_tex.use(1)
            self.program["rgba"].value = 0
            self.program["zbuf"].value = 1
            gl.enable(gl.BLEND)
            gl.blend_func = gl.ONE, gl.ONE_MINUS_SRC_ALPHA
            gl.depth_func = "1"  # always: the volume's depth already accounts for the triangles
            gl.enable(gl.DEPTH_TEST)
            self.vao.render(gl.TRIANGLE_STRIP)
        finally:
            gl.depth_func = "<"  # the application's state as moderngl sets it by default
            gl.disable(gl.BLEND)
            colour_tex.release()
            depth_tex.release()
