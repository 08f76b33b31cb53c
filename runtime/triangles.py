"""Triangle scenes rendered with Embree: the triangles gv composites volumes against, and the
judge of that compositing (occlusion is validated pixel by pixel against these images).

Shading is deliberately simple: base colour × (ambient + diffuse from a headlight). Depth
comes out as Embree's ray distance t along the camera's unit rays, and as linear eye depth.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gv.errors import GvInputError
from gv.runtime.camera import Camera

AMBIENT = 0.2


@dataclass(frozen=True)
class TriangleMesh:
    """Vertices (N, 3) and faces (M, 3) in model space, a base colour and a model matrix."""

    vertices: np.ndarray
    faces: np.ndarray
    color: tuple[float, float, float] = (0.8, 0.8, 0.8)
    model_matrix: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        v, f = np.asarray(self.vertices), np.asarray(self.faces)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise GvInputError(f"a triangle mesh needs vertices (N, 3) and faces (M, 3), got {v.shape} and {f.shape}")
        if not np.all(np.isfinite(v)):
            raise GvInputError("triangle mesh vertices must be finite")
        if f.min() < 0 or f.max() >= len(v):
            raise GvInputError("triangle mesh faces index missing vertices")
        m = np.asarray(self.model_matrix, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)) or abs(np.linalg.det(m[:3, :3])) < 1e-300:
            raise GvInputError("model matrix must be a finite, invertible 4×4 matrix")

    def world_vertices(self) -> np.ndarray:
        m = np.asarray(self.model_matrix, dtype=np.float64)
        v = np.asarray(self.vertices, dtype=np.float64)
        return v @ m[:3, :3].T + m[:3, 3]

    @classmethod
    def load(cls, path: str | os.PathLike[str], **kwargs) -> TriangleMesh:
        """Any mesh file trimesh reads (OBJ, PLY, STL, OFF, glTF), merged into one mesh."""
        import trimesh  # mesh files only: the runtime itself does not need trimesh

        if not os.path.isfile(path):
            raise GvInputError(f"{path}: no such mesh file")
        try:
            mesh: Any = trimesh.load(str(path), force="mesh")
        except Exception as exc:
            raise GvInputError(f"{path}: cannot read mesh: {exc}") from exc
        return cls(np.asarray(mesh.vertices), np.asarray(mesh.faces), **kwargs)

    @classmethod
    def from_manifold(cls, manifold, **kwargs) -> TriangleMesh:
        """A manifold3d object (e.g. ``manifold3d.Manifold.cube(...)``)."""
        mesh = manifold.to_mesh()
        return cls(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts), **kwargs)


@dataclass(frozen=True)
class TriangleImage:
    rgba: np.ndarray  # (H, W, 4) float32, premultiplied, alpha 1 where a triangle was hit
    ray_distance: np.ndarray  # (H, W) float32, world distance along the unit ray, +inf on a miss
    eye_depth: np.ndarray  # (H, W) float32, linear eye depth, +inf on a miss
    mesh_index: np.ndarray  # (H, W) int32, which mesh was hit, -1 on a miss


class TriangleScene:
    def __init__(self, meshes: list[TriangleMesh] | None = None) -> None:
        self.meshes: list[TriangleMesh] = list(meshes or [])

    def add(self, mesh: TriangleMesh) -> TriangleScene:
        self.meshes.append(mesh)
        return self

    def render(self, camera: Camera, width: int, height: int) -> TriangleImage:
        import embreex.rtcore_scene as rtcs  # imported here: only triangle scenes need Embree
        from embreex.mesh_construction import TriangleMesh as EmbreeMesh

        origins, dirs = camera.rays(width, height)
        _, forward, _, _ = camera.basis(width, height)
        n = width * height
        if not self.meshes:
            inf = np.full((height, width), np.inf, dtype=np.float32)
            return TriangleImage(
                np.zeros((height, width, 4), np.float32), inf, inf.copy(), np.full((height, width), -1, np.int32)
            )
        scene = rtcs.EmbreeScene()
        for mesh in self.meshes:
            EmbreeMesh(scene, mesh.world_vertices().astype(np.float32), np.asarray(mesh.faces, dtype=np.int32))
        hit = scene.run(
            np.ascontiguousarray(origins.reshape(n, 3), dtype=np.float32),
            np.ascontiguousarray(dirs.reshape(n, 3), dtype=np.float32),
            output=1,
        )
        geom = hit["geomID"].astype(np.int32)
        found = geom >= 0
        t = np.where(found, hit["tfar"], np.inf).astype(np.float32)
        normal = hit["Ng"].astype(np.float64)
        normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-30)
        lambert = np.abs(np.einsum("ij,ij->i", normal, dirs.reshape(n, 3)))  # headlight, two-sided
        colours = np.array([m.color for m in self.meshes], dtype=np.float64)
        shade = np.zeros((n, 4), dtype=np.float32)
        shade[found, :3] = colours[geom[found]] * (AMBIENT + (1 - AMBIENT) * lambert[found, None])
        shade[found, 3] = 1.0
        eye = (t.astype(np.float64) * (dirs.reshape(n, 3) @ forward)).astype(np.float32)
        return TriangleImage(
            shade.reshape(height, width, 4),
            t.reshape(height, width),
            np.where(found, eye, np.inf).astype(np.float32).reshape(height, width),
            geom.reshape(height, width),
        )
