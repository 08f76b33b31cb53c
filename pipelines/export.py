"""Exports from the pipeline layer: a ``.gvo`` (or a scene) to the formats of other tools.

OpenVDB and usd-core are imported only when an export runs, so ``gv.pipelines`` imports
without them.
"""

from __future__ import annotations

import os


def export_vdb(
    gvo: str | os.PathLike[str],
    path: str | os.PathLike[str],
    *,
    level: int | None = None,
    surface: bool = False,
    normals: bool = False,
    band: float = 3.0,
) -> dict:
    """Write one level of ``gvo`` (default: the deepest) to the ``.vdb`` ``path`` as
    ``gv-bake export-vdb`` does: ``density`` (fog volume), ``Cd`` (colour, vec3), with
    ``surface`` a level set (signed distance over ±``band`` voxels), with ``normals`` ``N``.
    Needs pyopenvdb. Returns a summary (grids, voxel size, active voxels)."""
    from gv.tools.vdb_export import export_level

    return export_level(gvo, path, level, surface=surface, normals=normals, band=band)


def export_usd(source: str | os.PathLike[str], path: str | os.PathLike[str], *, level: int | None = None) -> dict:
    """Write a ``.gvo`` or a scene ``.toml`` to the USD file ``path`` (.usda/.usdc) as
    ``gv-bake export-usd`` does, its grids in ``.vdb`` files beside it. Needs usd-core and
    pyopenvdb. Returns a summary (outputs, grids, instance and mesh counts)."""
    from pathlib import Path

    if Path(source).suffix.lower() == ".toml":
        from gv.pipelines.usd_scene import export_scene_usd

        return export_scene_usd(source, path, level=level)
    from gv.tools.usd_export import export_gvo_usd

    return export_gvo_usd(source, path, level=level)
