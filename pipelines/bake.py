"""Baking from the pipeline layer: one call from parameters to a ``.gvo`` file."""

from __future__ import annotations

import os
from pathlib import Path

from gv.cl.device import GvContext, get_context


def bake_hypertexture(
    path: str | os.PathLike[str],
    params=None,
    *,
    depth: int | None = None,
    device: str | GvContext | None = None,
):
    """Bake a hypertexture to ``path``; returns the bake summary.

    ``params``: a ``HypertextureParams``, a dict with the same schema as the TOML files of
    ``gv-bake hypertexture --config`` (e.g. ``{"shape": {"kind": "torus"}}``), the path of
    such a TOML file, or None for the defaults (a fiery torus). ``depth`` overrides
    ``max_depth``. The output folder is created if needed; the file is written atomically.
    """
    from gv.params import from_dict, load_toml
    from gv.tools.hypertexture import HypertextureParams, bake

    if params is None:
        params = HypertextureParams()
    elif isinstance(params, dict):
        params = from_dict(HypertextureParams, params)
    elif isinstance(params, (str, os.PathLike)):
        params = load_toml(HypertextureParams, params)
    ctx = device if isinstance(device, GvContext) else get_context(device)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return bake(ctx, params, path, depth=depth)


def _output(path: str | os.PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def _provenance(tool: str, **parameters) -> dict:
    from gv.version import __version__

    return {"tool": tool, "version": __version__, "parameters": parameters}


def bake_mesh(
    path: str | os.PathLike[str],
    mesh_file: str | os.PathLike[str],
    *,
    depth: int = 5,
    brick_res: int = 8,
    color: tuple[float, float, float, float] | None = None,
    merge_tolerance: float = 1e-5,
    max_hole: int = 100,
    codec: str = "zstd",
):
    """Bake a mesh file (OBJ, PLY, STL, glTF) to ``path`` as ``gv-bake mesh`` does: loaded,
    repaired (``gv.tools.mesh_repair``), turned into a signed distance and baked down to
    ``depth``, with the mesh's own colour where it has one, else ``color`` (linear RGBA).
    Returns the bake report (``gv.tools.mesh_bake.BakeReport``)."""
    from gv.tools.cli_mesh import check_scale
    from gv.tools.mesh_bake import DEFAULT_COLOUR
    from gv.tools.mesh_bake import bake_mesh as bake
    from gv.tools.mesh_io import load_mesh
    from gv.tools.mesh_repair import repair

    mesh = load_mesh(mesh_file)
    fixed = repair(mesh.vertices, mesh.faces, merge_tolerance=merge_tolerance, max_hole=max_hole)
    check_scale(fixed.vertices, fixed.faces, brick_res, depth)  # refused as gv-bake mesh refuses it
    colour = tuple(color) if color is not None else DEFAULT_COLOUR
    prov = _provenance("gv-bake mesh", input=Path(mesh_file).name, depth=depth, brick_res=brick_res)
    return bake(
        _output(path),
        fixed.vertices,
        fixed.faces,
        colour_mesh=mesh if mesh.has_colour else None,  # colour is a function of the faces as loaded
        depth=depth,
        brick_res=brick_res,
        codec=codec,
        colour=colour,
        provenance=prov,
    )


def bake_csg(
    path: str | os.PathLike[str],
    recipe_file: str | os.PathLike[str],
    *,
    depth: int = 5,
    brick_res: int = 8,
    color: tuple[float, float, float, float] | None = None,
    merge_tolerance: float = 1e-5,
    max_hole: int = 100,
    codec: str = "zstd",
):
    """Bake a CSG recipe (TOML, see ``gv.tools.csg_recipe``) to ``path`` as ``gv-bake csg``
    does; surfaces of solids without a ``color`` take ``color``. Returns the bake report."""
    from gv.tools.cli_mesh import check_scale
    from gv.tools.csg_build import build, colour_mesh, manifold_arrays
    from gv.tools.csg_recipe import load_recipe
    from gv.tools.mesh_bake import DEFAULT_COLOUR
    from gv.tools.mesh_bake import bake_mesh as bake

    colour = tuple(color) if color is not None else DEFAULT_COLOUR
    colours: dict[int, tuple] = {}
    solid, _ = build(load_recipe(recipe_file), merge_tolerance=merge_tolerance, max_hole=max_hole, colours=colours)
    vertices, faces = manifold_arrays(solid)
    check_scale(vertices, faces, brick_res, depth)  # refused as gv-bake csg refuses it, before any bake
    prov = _provenance("gv-bake csg", recipe=Path(recipe_file).name, depth=depth, brick_res=brick_res)
    return bake(
        _output(path),
        vertices,
        faces,
        colour_mesh=colour_mesh(solid, vertices, faces, colours, colour),
        depth=depth,
        brick_res=brick_res,
        codec=codec,
        colour=colour,
        provenance=prov,
    )


def bake_vdb(
    path: str | os.PathLike[str],
    vdb_file: str | os.PathLike[str],
    *,
    grid: str | None = None,
    color_grid: str | None = None,
    brick_res: int = 8,
    codec: str = "zstd",
) -> Path:
    """Bake an OpenVDB float grid (``grid``; default ``density``, else ``surface``, else the
    first float grid) and its vec3 colour grid (default ``Cd``, else ``color``) to ``path``,
    as ``gv-bake vdb`` does. Needs pyopenvdb. Returns the path."""
    from gv.tools.vdb_bake import bake_vdb as bake

    out, _ = bake(vdb_file, _output(path), grid=grid, colour_grid=color_grid, brick_res=brick_res, codec=codec)
    return out


def bake_sample(
    path: str | os.PathLike[str], *, depth: int = 3, brick_res: int = 8, radius: float = 0.8, shell: float = 0.1
) -> Path:
    """Bake the soft analytic sphere of ``gv-bake sample`` (in the cube [-1, 1]³) to ``path``."""
    from gv.tools.sample import bake_sphere

    return bake_sphere(_output(path), depth=depth, brick_res=brick_res, radius=radius, shell=shell)
