"""Make a triangle mesh closed and consistently oriented with pymeshlab, or refuse it.

Steps, in order (each reports what it changed): merge vertices closer than a fraction of
the bounding-box diagonal (OBJ seams and STL triangle soups duplicate them), remove
duplicate faces, remove zero-area faces, drop unreferenced vertices, close holes of at
most ``max_hole`` edges, orient faces coherently, and flip them all if the enclosed volume
comes out negative (normals must point outward for the signed distance). A mesh that still
has open boundary edges or non-manifold edges after that is refused: its inside is not
defined.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pymeshlab

from gv.errors import GvInputError


@dataclass
class Repaired:
    vertices: np.ndarray  # (N, 3) float64
    faces: np.ndarray  # (M, 3) int64
    changes: list[str] = field(default_factory=list)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    v = vertices[faces]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def boundary_length(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Total length of the edges used by exactly one face."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, counts = np.unique(edges, axis=0, return_counts=True)
    open_edges = uniq[counts == 1]
    return float(np.linalg.norm(vertices[open_edges[:, 0]] - vertices[open_edges[:, 1]], axis=1).sum())


def _flipped_faces(before: np.ndarray, after: np.ndarray) -> int:
    """Faces whose corner cycle was reversed (same faces, same order, in both arrays)."""
    same = np.zeros(len(before), dtype=bool)
    for shift in range(3):
        same |= np.all(np.roll(after, shift, axis=1) == before, axis=1)
    return int(np.count_nonzero(~same))


def repair(vertices: np.ndarray, faces: np.ndarray, *, merge_tolerance: float = 1e-5, max_hole: int = 100) -> Repaired:
    ms = pymeshlab.MeshSet()
    ms.add_mesh(
        pymeshlab.Mesh(
            vertex_matrix=np.asarray(vertices, dtype=np.float64), face_matrix=np.asarray(faces, dtype=np.int32)
        )
    )
    changes: list[str] = []

    def counts() -> tuple[int, int]:
        m = ms.current_mesh()
        return m.vertex_number(), m.face_number()

    def step(what: str, run, unit: str) -> None:
        v0, f0 = counts()
        run()
        v1, f1 = counts()
        n = (v0 - v1) if unit == "vertices" else (f0 - f1)
        if n:
            changes.append(f"{what}: {abs(n)} {unit}")

    step(
        "merged close vertices",
        lambda: ms.meshing_merge_close_vertices(threshold=pymeshlab.PercentageValue(100.0 * merge_tolerance)),
        "vertices",
    )
    step("removed duplicate faces", ms.meshing_remove_duplicate_faces, "faces")
    step("removed zero-area faces", ms.meshing_remove_null_faces, "faces")
    step("removed unreferenced vertices", ms.meshing_remove_unreferenced_vertices, "vertices")
    # closing holes and orienting faces need every edge on at most two faces (pymeshlab
    # refuses both otherwise, and reports -1 holes): such a mesh is refused here
    topo = ms.get_topological_measures()
    if int(topo["non_two_manifold_edges"]):
        raise GvInputError(
            f"the mesh has {int(topo['non_two_manifold_edges'])} non-manifold edges (edges of more than two faces): "
            "its inside is not defined"
        )
    holes = int(topo["number_holes"])
    if holes:
        _, f0 = counts()
        ms.meshing_close_holes(maxholesize=int(max_hole), selfintersection=False)
        left = int(ms.get_topological_measures()["number_holes"])
        if holes - left:
            changes.append(f"closed {holes - left} holes of at most {max_hole} edges: {counts()[1] - f0} faces added")
    before = ms.current_mesh().face_matrix().copy()
    ms.meshing_re_orient_faces_coherently()
    after = ms.current_mesh().face_matrix()
    if len(before) == len(after):
        flipped = _flipped_faces(before, after)
        if flipped:
            changes.append(f"oriented faces coherently: {flipped} faces flipped")
    m = ms.current_mesh()
    v, f = np.asarray(m.vertex_matrix(), dtype=np.float64), np.asarray(m.face_matrix(), dtype=np.int64)
    topo = ms.get_topological_measures()
    open_edges, nonmanifold = int(topo["boundary_edges"]), int(topo["non_two_manifold_edges"])
    if open_edges or nonmanifold:
        diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) if len(v) else 0.0
        raise GvInputError(
            f"the mesh is not closed after repair: {open_edges} open boundary edges "
            f"(length {boundary_length(v, f):.4g}, bounding-box diagonal {diag:.4g}, "
            f"{int(topo['number_holes'])} holes left open: larger than {max_hole} edges or not fillable), "
            f"{nonmanifold} non-manifold edges"
        )
    if len(f) == 0:
        raise GvInputError("the mesh has no faces left after repair")
    if signed_volume(v, f) < 0:
        f = f[:, ::-1].copy()
        changes.append(f"flipped all {len(f)} faces to point outward")
    return Repaired(v, f, changes)
