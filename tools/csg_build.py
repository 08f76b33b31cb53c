"""Evaluate a CSG recipe (``gv.tools.csg_recipe``) with manifold3d into one closed mesh.

manifold3d's booleans are exact on oriented 2-manifolds and always return one, so the
result can be baked without further repair; a mesh solid is repaired first (as by
``gv-bake mesh``) because manifold3d refuses anything that is not closed and manifold.
Colours go through the booleans: each solid with a ``color`` is made an "original" of
manifold3d, which then tags every triangle of the result with the original it came from; a
boolean with a ``color`` paints all of its result. Mesh files' own colours are not carried.
"""

from __future__ import annotations

from functools import reduce

import manifold3d as mf
import numpy as np

from gv.errors import GvInputError
from gv.tools.csg_recipe import Boolean, Cube, Cylinder, MeshSolid, Recipe, Solid, Sphere
from gv.tools.mesh_io import load_mesh
from gv.tools.mesh_repair import repair


def _mesh_solid(name: str, s: MeshSolid, merge_tolerance: float, max_hole: int, log: list[str]) -> mf.Manifold:
    mesh = load_mesh(s.path)
    fixed = repair(mesh.vertices, mesh.faces, merge_tolerance=merge_tolerance, max_hole=max_hole)
    log.extend(f"{name}: repair: {c}" for c in fixed.changes)
    m = mf.Manifold(
        mf.Mesh(
            vert_properties=np.ascontiguousarray(fixed.vertices, dtype=np.float32),
            tri_verts=np.ascontiguousarray(fixed.faces, dtype=np.uint32),
        )
    )
    if m.status() != mf.Error.NoError:
        raise GvInputError(f"solid {name!r} ({s.path}): manifold3d refuses the mesh: {m.status()}")
    return m


def _primitive(s: Solid) -> mf.Manifold:
    if isinstance(s, Sphere):
        return mf.Manifold.sphere(s.radius, s.segments)
    if isinstance(s, Cube):
        return mf.Manifold.cube(s.size3, s.center)
    if isinstance(s, Cylinder):
        top = s.radius if s.radius_top is None else s.radius_top
        return mf.Manifold.cylinder(s.height, s.radius, top, s.segments, s.center)
    raise AssertionError(s.op)


def build(
    recipe: Recipe, *, merge_tolerance: float = 1e-5, max_hole: int = 100, colours: dict[int, tuple] | None = None
) -> tuple[mf.Manifold, list[str]]:
    """The recipe's result solid, and lines saying what repair changed in its mesh solids.

    ``colours``, if given, is filled with {manifold original id: RGB} for the coloured solids.
    """
    done: dict[str, mf.Manifold] = {}
    log: list[str] = []

    def solid(name: str) -> mf.Manifold:
        if name in done:
            return done[name]
        s = recipe.solids[name]
        if isinstance(s, MeshSolid):
            m = _mesh_solid(name, s, merge_tolerance, max_hole, log)
        elif isinstance(s, Boolean):
            ops = {"union": lambda a, b: a + b, "difference": lambda a, b: a - b, "intersection": lambda a, b: a ^ b}
            m = reduce(ops[s.op], (solid(n) for n in s.of))
        else:
            m = _primitive(s)
        m = m.scale(s.scale3).rotate(s.rotate).translate(s.translate)
        if s.color is not None and colours is not None:
            m = m.as_original()  # a new id: the result's triangles from here on carry it
            colours[m.original_id()] = tuple(s.color)
        done[name] = m
        return m

    result = solid(recipe.result)
    if result.is_empty():
        raise GvInputError(f"{recipe.path}: the result {recipe.result!r} is empty")
    return result, log


def manifold_arrays(m: mf.Manifold) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float64 (N, 3), faces int64 (M, 3)) of a manifold, outward-oriented."""
    mesh = m.to_mesh()
    return (
        np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3].copy(),
        np.asarray(mesh.tri_verts, dtype=np.int64).copy(),
    )


def face_colours(m: mf.Manifold, colours: dict[int, tuple], default: tuple) -> np.ndarray:
    """(M, 4) linear RGBA per face of ``m.to_mesh()`` (the order of :func:`manifold_arrays`)."""
    mesh = m.to_mesh()
    n_faces = len(np.asarray(mesh.tri_verts))
    rgba = np.tile(np.asarray(default, dtype=np.float32), (n_faces, 1))
    runs = np.asarray(mesh.run_index, dtype=np.int64) // 3
    for r, original in enumerate(np.asarray(mesh.run_original_id, dtype=np.int64)):
        if int(original) in colours:
            rgba[runs[r] : runs[r + 1], :3] = colours[int(original)]
    return rgba


def colour_mesh(m: mf.Manifold, vertices, faces, colours: dict[int, tuple], default: tuple):
    """The mesh (``m``'s arrays, from manifold_arrays) whose faces carry the solids' colours
    (``default`` where a solid has none), for the bake to colour the surface; None when no
    solid has a colour (the bake's own colour then)."""
    from gv.tools.mesh_io import Mesh

    if not colours:
        return None
    return Mesh(vertices, faces, "face", face_rgba=face_colours(m, colours, default))
