"""The seed's hello world with OpenGL (Fig. 15c): an application draws a floor with moderngl
(headless EGL), then calls ``draw`` and gv composites a baked volume into its framebuffer,
stopped by the framebuffer's depth.

    python samples/opengl_draw.py [--quick] [--out out] [--device nvidia]
"""

import argparse
import math
from pathlib import Path

import moderngl
import numpy as np

from gv.pipelines import Pipeline, RenderSettings
from gv.runtime.image_io import write_image
from gv.tools.sample import bake_sphere


def look_at(eye, target, up=(0.0, 1.0, 0.0)):
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    f = (target - eye) / np.linalg.norm(target - eye)
    s = np.cross(f, up) / np.linalg.norm(np.cross(f, up))
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, np.cross(s, f), -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov, aspect, n, f):
    t = 1.0 / math.tan(math.radians(fov) / 2)
    c, d = (f + n) / (n - f), 2 * f * n / (n - f)  # seed §2.1's C and D
    return np.array([[t / aspect, 0, 0, 0], [0, t, 0, 0], [0, 0, c, d], [0, 0, -1, 0]])


ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--quick", action="store_true", help="small and fast (what the tests run)")
ap.add_argument("--out", default="out")
ap.add_argument("--device", default=None)
args = ap.parse_args()
w, h = (96, 72) if args.quick else (960, 720)
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)
volume = bake_sphere(out / "ball.gvo", depth=3 if args.quick else 5, radius=0.7, shell=0.25)

gl = moderngl.create_standalone_context(backend="egl")
fbo = gl.framebuffer(color_attachments=[gl.texture((w, h), 4, dtype="f4")], depth_attachment=gl.depth_texture((w, h)))
view, proj = look_at((0.0, 1.2, 3.5), (0.0, -0.2, 0.0)), perspective(40.0, w / h, 0.1, 50.0)
floor = gl.program(
    vertex_shader="#version 330\nuniform mat4 mvp; in vec3 p; out vec3 q;"
    "void main() { q = p; gl_Position = mvp * vec4(p, 1.0); }",
    fragment_shader="#version 330\nin vec3 q; out vec4 o;"
    "void main() { float c = mod(floor(q.x * 2.0) + floor(q.z * 2.0), 2.0); o = vec4(vec3(0.35 + 0.3 * c), 1.0); }",
)
quad = np.array([[-4, -0.3, -4], [4, -0.3, -4], [-4, -0.3, 4], [4, -0.3, 4]], dtype="f4")
floor["mvp"].write((proj @ view).T.astype("f4").tobytes())
fbo.use()
fbo.clear(0.05, 0.05, 0.08, 1.0, depth=1.0)
gl.enable(gl.DEPTH_TEST)
gl.vertex_array(floor, [(gl.buffer(quad.tobytes()), "3f", "p")]).render(gl.TRIANGLE_STRIP)

lit = RenderSettings(density_scale=20.0, light=(0.3, 1.0, 0.4))
with Pipeline.open(volume, device=args.device, settings=lit) as gv:
    gv.draw(gl, view, proj, fbo=fbo, frames=4)  # streaming: each frame refines, the first is complete
pixels = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(h, w, 4)[::-1]
write_image(out / "opengl_draw.png", np.ascontiguousarray(pixels))
print(f"{out}/opengl_draw.png")
