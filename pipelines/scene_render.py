"""Rendering a scene file: triangles with Embree, then each voxel object cone-traced against
that depth, composited over the colour, written with OpenImageIO.

Volumes are drawn in the order of the file, each over the image so far and stopped by the
depth so far; each volume's instances share one cache and are composited in the order the
rays enter them.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gv.atomic import check_inside, refuse_inputs_as_outputs
from gv.cl.device import GvContext, get_context
from gv.errors import GvInputError
from gv.pipelines.scene import MeshSpec, Scene
from gv.runtime import depth as depthconv
from gv.runtime.camera import Camera, eye_depth_per_distance
from gv.runtime.image_io import check_image_output, write_image
from gv.runtime.instances import Instance
from gv.runtime.renderer import Renderer
from gv.runtime.triangles import TriangleMesh, TriangleScene

log = logging.getLogger("gv.pipelines")


def scene_camera(scene: Scene) -> Camera:
    c = scene.camera
    return Camera(c.position, c.target, c.up, c.fov, c.ortho_height)


def load_mesh(spec: MeshSpec, base: Path) -> TriangleMesh:
    kwargs = {"color": spec.color, "model_matrix": spec.transform.matrix()}
    if spec.file is not None:
        return TriangleMesh.load(base / spec.file, **kwargs)
    import manifold3d

    size = spec.size
    if spec.primitive == "cube":
        dims = size * 3 if len(size) == 1 else size
        if len(dims) != 3:
            raise GvInputError(f"a cube's size is one edge or three, not {list(size)}")
        solid = manifold3d.Manifold.cube(tuple(dims), center=True)
    elif spec.primitive == "sphere":
        solid = manifold3d.Manifold.sphere(size[0], 64)
    else:
        if len(size) != 2:
            raise GvInputError(f"a cylinder's size is (radius, height), not {list(size)}")
        solid = manifold3d.Manifold.cylinder(size[1], size[0], size[0], 64, center=True)
    return TriangleMesh.from_manifold(solid, **kwargs)


def output_depth(scene: Scene, camera: Camera, ray_distance: np.ndarray) -> np.ndarray:
    """The scene's depth (world distance along unit rays) in the output convention."""
    convention = scene.output.depth
    if convention == "ray":
        return ray_distance
    h, w = ray_distance.shape
    eye = ray_distance.astype(np.float64) * eye_depth_per_distance(camera, w, h)
    eye = np.where(np.isfinite(ray_distance), eye, np.inf)
    if convention in ("eye", "exr"):
        return eye.astype(np.float32)
    near, far = scene.render.near, scene.render.far
    depth = depthconv.from_eye(eye, convention, near=near, far=far).astype(np.float32)
    cleared = depthconv.from_eye(np.array([np.inf]), convention, near=near, far=far).astype(np.float32)[0]
    lost = int(np.count_nonzero((eye < far) & (depth == cleared)))
    if lost:  # float32 holds ~7 digits: with far/near huge, near surfaces round to "nothing there"
        log.warning(
            "output.depth %r with near %g and far %g cannot hold %d pixels' depths in float32: they read as "
            "nothing there; raise render.near",
            convention,
            near,
            far,
            lost,
        )
    return depth


def scene_inputs(scene: Scene, base: Path) -> list[Path]:
    """The files a scene reads: its volumes and mesh files."""
    return [base / v.file for v in scene.volume] + [base / m.file for m in scene.mesh if m.file is not None]


def output_images(
    scene: Scene, base: Path, root: Path | None = None, inputs: tuple[Path, ...] = ()
) -> list[tuple[Path, bool]]:
    """(path, with depth) of the output image, then of the PNG if any; refused before any
    rendering if they cannot be written, lie outside ``root`` (default: ``base``, the scene's
    folder: a scene file may come from someone else), are one file, or are an input (the
    scene's files, ``inputs``). Each is written atomically, missing folders made."""
    wanted = [("output.image", scene.output.image, True)]
    if scene.output.png:
        wanted.append(("output.png", scene.output.png, False))
    hint = " (gv-render scene --output-root allows another folder)"
    for key, value, _ in wanted:
        check_inside(base / value, base if root is None else root, f"'{key}' {value}", hint)
    refuse_inputs_as_outputs(
        [(f"'{key}' {value}", base / value) for key, value, _ in wanted], [*scene_inputs(scene, base), *inputs]
    )
    return [
        (
            check_image_output(base / value, f"'{key}' {value}", make_folders=True),
            depth and value.lower().endswith(".exr"),
        )
        for key, value, depth in wanted
    ]


def render_scene(
    scene: Scene,
    base: Path,
    *,
    device: str | GvContext | None = None,
    progress: Callable[[str], None] | None = None,
    output_root: Path | None = None,
    scene_file: Path | None = None,
) -> dict:
    """Render and write the outputs; returns a summary (outputs, frames, seconds). Outputs go
    only under ``output_root`` (default: ``base``); ``scene_file`` is never overwritten."""
    t0 = time.perf_counter()
    images = output_images(scene, base, output_root, (scene_file,) if scene_file else ())
    ctx = device if isinstance(device, GvContext) else get_context(device)
    camera = scene_camera(scene)
    w, h = scene.render.width, scene.render.height
    volumes = [(base / v.file, v) for v in scene.volume]
    for path, _ in volumes:
        if not path.is_file():
            raise GvInputError(f"volume file {path} does not exist")
    meshes = [load_mesh(m, base) for m in scene.mesh]
    tri = TriangleScene(meshes).render(camera, w, h)
    rgba, ray = tri.rgba, tri.ray_distance
    frames = []
    for path, spec in volumes:
        instances = [
            Instance(i.transform.matrix(), color=i.color or (1.0, 1.0, 1.0), shading=i.shading, opacity=i.opacity)
            for i in spec.instance
        ]
        with Renderer(ctx, path, cache_mb=scene.render.cache_mb, filter=scene.render.filter) as r:
            r.set_instances(instances, bvh=len(instances) > 1)
            inputs = {"depth_limit": ray, "color_in": rgba}
            result = r.render_frames(
                camera, w, h, scene.settings, frames=scene.render.frames, max_frames=scene.render.max_frames, **inputs
            )
            count = len(result.history)
            if not scene.render.allow_bad_bricks:
                r.check_bricks_read("; nothing written (render.allow_bad_bricks = true draws such bricks as missing)")
        frames.append(count)
        if progress:
            progress(f"{path.name}: {len(instances)} instance(s), {count} frames, {result.stats.line()}")
        rgba, ray = result.rgba, result.depth
    zdepth = output_depth(scene, camera, ray)
    outputs = []
    for image, with_depth in images:
        image.parent.mkdir(parents=True, exist_ok=True)
        outputs.append(str(write_image(image, rgba, zdepth if with_depth else None)))
    return {"outputs": outputs, "frames": frames, "seconds": time.perf_counter() - t0, "rgba": rgba, "depth": zdepth}
