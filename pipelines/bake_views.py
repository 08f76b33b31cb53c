"""The views of a scene file, for a bake that refines only as deep as they resolve
(`gv-bake hypertexture --for-scene SCENE.toml`): the baker knows views, this layer knows
scenes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gv.errors import GvInputError
from gv.pipelines.scene import load_scene
from gv.tools.hypertexture import View


def scene_views(scene_file: str, output=None) -> tuple:
    """One View per instance of ``output`` (of every volume if None) in a scene file: its
    camera and frustum in the instance's object space (a uniform scale leaves the
    footprint-to-voxel ratio as it is)."""

    scene, base = load_scene(scene_file)
    c = scene.camera
    if c.ortho_height is not None:
        raise GvInputError(f"--for-scene {scene_file}: an orthographic camera is not supported")
    target = Path(output).resolve() if output is not None else None
    views = []
    for volume in scene.volume:
        if target is not None and (base / volume.file).resolve() != target:
            continue
        for instance in volume.instance:
            to_object = np.linalg.inv(instance.transform.matrix())
            cam = to_object @ np.array([*c.position, 1.0])
            look = to_object[:3, :3] @ (np.array(c.target, dtype=np.float64) - np.array(c.position))
            up = to_object[:3, :3] @ np.array(c.up, dtype=np.float64)
            views.append(
                View(
                    tuple(float(x) for x in cam[:3]),
                    c.fov,
                    scene.render.height,
                    scene.settings.lod_bias,
                    forward=tuple(float(x) for x in look),
                    up=tuple(float(x) for x in up),
                    aspect=scene.render.width / scene.render.height,
                )
            )
    if not views:
        raise GvInputError(f"--for-scene {scene_file}: no volume of the scene is {output}")
    return tuple(views)
