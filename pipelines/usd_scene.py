"""A scene file as USD: read here, where scene files live, and written by
``gv.tools.usd_export`` (which knows nothing of scenes) from plain data."""

from __future__ import annotations

import os
from pathlib import Path

from gv.errors import GvInputError


def export_scene_usd(
    scene_file: str | os.PathLike[str], path_out: str | os.PathLike[str], *, level: int | None = None
) -> dict:
    """``path_out`` (.usda/.usdc) with the scene's volume instances, meshes and camera, each
    volume file's grids in ``<stem>_<volume>.vdb`` beside it. Every input is read and checked
    before anything is written."""
    from gv.pipelines.scene import load_scene
    from gv.pipelines.scene_render import load_mesh
    from gv.tools.usd_export import SceneForUsd, check_usd_target, write_scene_usd

    check_usd_target(path_out)
    scene, base = load_scene(scene_file)
    placed: dict[Path, list] = {}  # each volume file once, in order, with all its instances
    for v in scene.volume:
        gvo = base / v.file
        if not gvo.is_file():
            raise GvInputError(f"{scene_file}: volume file {gvo} does not exist")
        placed.setdefault(gvo, []).extend((i.transform.matrix(), i.color) for i in v.instance)
    r = scene.render
    plain = SceneForUsd(
        name=Path(scene_file).stem,
        volumes=list(placed.items()),
        meshes=[load_mesh(m, base) for m in scene.mesh],
        camera=scene.camera,
        width=r.width,
        height=r.height,
        near=r.near,
        far=r.far,
    )
    return write_scene_usd(plain, path_out, level=level)
