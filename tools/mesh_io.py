"""Load a triangle mesh (OBJ, PLY, STL, OFF, glTF/GLB) and its colour, if it has one.

Colour is kept as a function on the surface, independent of vertex numbering, so that
repair (which merges and renumbers vertices) cannot scramble it: ``surface_colour`` gives
the linear RGBA at barycentric positions of the original faces, from vertex colours, face
colours or a texture (OBJ/MTL ``map_Kd``, glTF ``baseColorTexture``) looked up through the
UVs. File colours are sRGB; the octree stores linear colour (docs/FILESPEC.md).
"""

from __future__ import annotations

import io
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# trimesh and PIL log chatter (INFO, and an import-time warning about an optional hash
# library), which gv-bake would show: quiet them before trimesh is imported.
for _name in ("trimesh", "PIL"):
    logging.getLogger(_name).setLevel(logging.ERROR)

import trimesh  # noqa: E402

from gv.errors import GvInputError  # noqa: E402

SUFFIXES = (".obj", ".ply", ".stl", ".off", ".gltf", ".glb")


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, dtype=np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


@dataclass
class Mesh:
    vertices: np.ndarray  # (N, 3) float64
    faces: np.ndarray  # (M, 3) int64
    colour_kind: str  # "vertex", "face", "texture" or "none"
    vertex_rgba: np.ndarray | None = None  # (N, 4) linear, for "vertex"
    face_rgba: np.ndarray | None = None  # (M, 4) linear, for "face"
    uv: np.ndarray | None = None  # (N, 2), for "texture"
    texture: np.ndarray | None = None  # (H, W, 4) linear, row 0 = top (v = 1)

    @property
    def has_colour(self) -> bool:
        return self.colour_kind != "none"

    def surface_colour(self, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Linear RGBA (K, 4) at barycentric coordinates ``bary`` (K, 3) of faces ``face`` (K,)."""
        corners = self.faces[face]
        if self.colour_kind == "vertex":
            assert self.vertex_rgba is not None
            return np.einsum("kc,kcj->kj", bary, self.vertex_rgba[corners]).astype(np.float32)
        if self.colour_kind == "face":
            assert self.face_rgba is not None
            return self.face_rgba[face]
        if self.colour_kind == "texture":
            assert self.uv is not None and self.texture is not None
            uv = np.einsum("kc,kcj->kj", bary, self.uv[corners])
            h, w = self.texture.shape[:2]
            # Repeat wrapping, as OBJ and glTF default to; nearest texel is enough at voxel scale.
            col = np.floor((uv[:, 0] % 1.0) * w).astype(np.int64).clip(0, w - 1)
            row = np.floor((1.0 - uv[:, 1] % 1.0) * h).astype(np.int64).clip(0, h - 1)
            return self.texture[row, col]
        raise ValueError("the mesh has no colour")


def _load_trimesh(path: Path) -> trimesh.Trimesh:
    if not path.is_file():
        raise GvInputError(f"{path}: no such file")
    if path.suffix.lower() not in SUFFIXES:
        raise GvInputError(f"{path}: unknown mesh format {path.suffix!r} (known: {', '.join(SUFFIXES)})")
    try:
        # process=False: keep the file's vertices (and their UVs and colours) as they are.
        # trimesh.load gives a single mesh as it is; load_mesh would copy it through a scene,
        # which needs scipy for face colours.
        loaded = trimesh.load(*_source(path), process=False)
        if isinstance(loaded, trimesh.Scene):  # several objects: one mesh of them all
            loaded = loaded.to_mesh()
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise GvInputError(f"{path}: cannot read the mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise GvInputError(f"{path}: holds no triangles")
    return loaded


def _source(path: Path) -> tuple:
    """trimesh.load's arguments for ``path``. A text format that is not UTF-8 (a Latin-1
    comment) is handed over re-encoded, as trimesh would otherwise guess its encoding with
    charset_normalizer, which gv does not need; its material files are still found beside it."""
    suffix = path.suffix.lower()
    if suffix in (".obj", ".off"):
        raw = path.read_bytes()
        try:
            raw.decode("utf-8")
        except UnicodeDecodeError:
            text = io.BytesIO(raw.decode("latin-1").encode("utf-8"))
            return (text, suffix[1:], trimesh.resolvers.FilePathResolver(str(path)))
    return (str(path),)


def _texture_image(visual: trimesh.visual.TextureVisuals) -> np.ndarray | None:
    mat = visual.material
    image = getattr(mat, "image", None)
    if image is None:
        image = getattr(mat, "baseColorTexture", None)
    if image is None:
        return None
    rgba = np.asarray(image.convert("RGBA"), dtype=np.float32) / 255.0
    rgba[..., :3] = srgb_to_linear(rgba[..., :3])
    return rgba


def load_mesh(path: str | os.PathLike[str]) -> Mesh:
    p = Path(path)
    tm = _load_trimesh(p)
    vertices = np.asarray(tm.vertices, dtype=np.float64)
    faces = np.asarray(tm.faces, dtype=np.int64)
    if not np.all(np.isfinite(vertices)):
        raise GvInputError(f"{p}: vertex coordinates are not all finite")
    mesh = Mesh(vertices, faces, "none")
    visual = tm.visual
    if isinstance(visual, trimesh.visual.TextureVisuals) and visual.uv is not None:
        tex = _texture_image(visual)
        if tex is not None and len(visual.uv) == len(vertices):
            mesh.colour_kind, mesh.uv, mesh.texture = "texture", np.asarray(visual.uv, dtype=np.float64), tex
    elif isinstance(visual, trimesh.visual.ColorVisuals) and visual.kind in ("vertex", "face"):
        if visual.kind == "vertex":
            rgba = np.asarray(visual.vertex_colors, dtype=np.float32) / 255.0
            mesh.colour_kind, mesh.vertex_rgba = "vertex", rgba
        else:
            rgba = np.asarray(visual.face_colors, dtype=np.float32) / 255.0
            mesh.colour_kind, mesh.face_rgba = "face", rgba
        rgba[:, :3] = srgb_to_linear(rgba[:, :3])
    return mesh
