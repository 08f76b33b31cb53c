"""USD export of a baked ``.gvo`` or of a whole scene file, for Houdini/Solaris, Blender and
Omniverse.

A volume is a ``UsdVol.Volume`` whose ``field:<name>`` relationships point at
``UsdVol.OpenVDBAsset`` children whose ``fieldName`` is that same name (what Houdini and
Blender match on): ``density``, ``Cd`` (colour, a vec3 grid) where the file has colour, and
``surface`` (a level set) where the source is solid. The grids come from
``gv.tools.vdb_export.export_level`` and sit in one ``.vdb`` beside the USD file, named
after it, referenced by a relative path so that the pair can be moved together. The VDB's
transform places the voxels in the object's model space (the ``.gvo``'s origin and size),
so the Volume prim itself carries no transform; its ``extent`` is the octree's cube.

For a scene (read from its file by ``gv.pipelines.usd_scene``, which hands it over as a
``SceneForUsd``: this layer knows nothing of scene files) the volume files become the
prototypes of one ``UsdGeom.PointInstancer``, one point per instance (translate, rotation as a
quaternion, uniform scale: the scene's T·R·S; an instance's colour as its ``displayColor``),
each mesh a ``UsdGeom.Mesh`` with its model matrix and colour, and the camera a
``UsdGeom.Camera`` (the same vertical field of view and aspect). The stage is Y-up in metres,
like the scene's camera. pxr (usd-core) is imported only here.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdVol, Vt

from gv.atomic import atomic_output, check_output_path
from gv.errors import GvInputError
from gv.format.reader import GvoFile

USD_SUFFIXES = (".usda", ".usdc", ".usd")
SOLID_TOOLS = ("gv-bake mesh", "gv-bake csg")  # bakers of closed surfaces, whose level set is meaningful
FIELD_TYPES = {"float": "float", "vec3s": "float3"}  # VDB value type → OpenVDBAsset fieldDataType
FIELD_ROLES = {"Cd": "Color", "N": "Normal"}
FIELD_CLASSES = {"level set": "levelSet", "fog volume": "fogVolume"}


def is_solid(gvo: str | os.PathLike[str]) -> bool:
    """Whether the bake holds a solid (a mesh, a CSG, an OpenVDB level set), not a fog."""
    with GvoFile(gvo) as f:
        prov = f.provenance
    tool = prov.get("tool", "")
    return tool in SOLID_TOOLS or (tool == "gv-bake vdb" and prov.get("parameters", {}).get("class") == "level set")


def _bounds(gvo: Path) -> tuple[np.ndarray, np.ndarray]:
    with GvoFile(gvo) as f:
        lo = np.asarray(f.origin, dtype=np.float64)
        return lo, lo + f.size


def _vec3(v) -> Gf.Vec3f:
    return Gf.Vec3f(*(float(c) for c in v))


def define_volume(stage: Usd.Stage, path: str, gvo: Path, vdb_path: Path, usd_folder: Path, level: int | None) -> list:
    """A Volume at ``path`` for ``gvo``, its grids written to ``vdb_path``; returns their names."""
    import pyopenvdb as vdb

    from gv.tools.vdb_export import export_level

    summary = export_level(gvo, vdb_path, level, surface=is_solid(gvo))
    volume = UsdVol.Volume.Define(stage, path)
    lo, hi = _bounds(gvo)
    volume.CreateExtentAttr(Vt.Vec3fArray([_vec3(lo), _vec3(hi)]))
    relative = "./" + os.path.relpath(vdb_path, usd_folder).replace(os.sep, "/")
    for meta in vdb.readAllGridMetadata(str(vdb_path)):
        name = meta.name
        asset = UsdVol.OpenVDBAsset.Define(stage, f"{path}/{Tf.MakeValidIdentifier(name)}")
        asset.CreateFilePathAttr(Sdf.AssetPath(relative))
        asset.CreateFieldNameAttr(name)
        asset.CreateFieldDataTypeAttr(FIELD_TYPES[meta.valueTypeName])
        if meta.gridClass in FIELD_CLASSES:
            asset.CreateFieldClassAttr(FIELD_CLASSES[meta.gridClass])
        if name in FIELD_ROLES:
            asset.CreateVectorDataRoleHintAttr(FIELD_ROLES[name])
        volume.CreateFieldRelationship(name, asset.GetPath())
    return summary["grids"]


def _new_stage(tmp: Path, root: str) -> tuple[Usd.Stage, str]:
    stage = Usd.Stage.CreateNew(str(tmp))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    prim = UsdGeom.Xform.Define(stage, "/" + root).GetPrim()
    stage.SetDefaultPrim(prim)
    return stage, "/" + root


def check_usd_target(path_out: str | os.PathLike[str]) -> Path:
    out = check_output_path(path_out, "USD output")
    if out.suffix.lower() not in USD_SUFFIXES:
        raise GvInputError(f"{out}: a USD file ends in {', '.join(USD_SUFFIXES)}, not {out.suffix or 'nothing'}")
    return out


def export_gvo_usd(gvo: str | os.PathLike[str], path_out: str | os.PathLike[str], *, level: int | None = None) -> dict:
    """``path_out`` (.usda/.usdc) holding one Volume, and ``<stem>.vdb`` beside it."""
    out, gvo = check_usd_target(path_out), Path(gvo)
    if not gvo.is_file():
        raise GvInputError(f"{gvo}: no such file")
    vdb_path = out.with_suffix(".vdb")
    name = Tf.MakeValidIdentifier(gvo.stem)
    with atomic_output(out) as tmp:
        stage, root = _new_stage(tmp, name)
        grids = define_volume(stage, f"{root}/{name}", gvo, vdb_path, out.parent, level)
        stage.GetRootLayer().Save()
    return {"output": str(out), "vdb": [str(vdb_path)], "grids": grids, "instances": 0, "meshes": 0}


def _instance_pose(matrix: np.ndarray) -> tuple[Gf.Vec3f, Gf.Quatf, Gf.Vec3f]:
    """(translation, rotation, scale) of a T·R·S matrix with a uniform scale."""
    scale = float(np.cbrt(np.linalg.det(matrix[:3, :3])))
    rotation = Gf.Matrix4d(1.0)
    rotation.SetRotateOnly(Gf.Matrix3d(*(matrix[:3, :3] / scale).T.flatten().tolist()))  # USD: row vectors
    q = rotation.ExtractRotationQuat()
    return _vec3(matrix[:3, 3]), Gf.Quatf(q.GetReal(), Gf.Vec3f(q.GetImaginary())), Gf.Vec3f(scale, scale, scale)


def _define_mesh(stage: Usd.Stage, path: str, mesh) -> None:
    usd_mesh = UsdGeom.Mesh.Define(stage, path)
    points = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(mesh.vertices, dtype=np.float32))
    usd_mesh.CreatePointsAttr(points)
    usd_mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(mesh.faces)))
    usd_mesh.CreateFaceVertexIndicesAttr(
        Vt.IntArray.FromNumpy(np.ascontiguousarray(mesh.faces, dtype=np.int32).ravel())
    )
    usd_mesh.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(points))
    usd_mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)  # triangles as they are, not a subdivision cage
    colour = usd_mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant)
    colour.Set(Vt.Vec3fArray([_vec3(mesh.color)]))
    usd_mesh.AddTransformOp().Set(Gf.Matrix4d(np.asarray(mesh.model_matrix, dtype=np.float64).T.tolist()))


def _define_camera(stage: Usd.Stage, path: str, camera, width: int, height: int, near: float, far: float) -> None:
    """A camera like gv's (position, target, up, vertical fov or ortho_height): USD cameras
    look down their −Z with +Y up, from their transform."""
    usd_camera = UsdGeom.Camera.Define(stage, path)
    c = camera
    view = Gf.Matrix4d().SetLookAt(Gf.Vec3d(*c.position), Gf.Vec3d(*c.target), Gf.Vec3d(*c.up))
    usd_camera.AddTransformOp().Set(view.GetInverse())
    if c.ortho_height is None:
        usd_camera.CreateProjectionAttr(UsdGeom.Tokens.perspective)
        aperture = 24.0  # only the ratio to the focal length matters: tan(fov/2) = aperture/(2·focal)
        usd_camera.CreateFocalLengthAttr(float(aperture / (2.0 * np.tan(np.radians(c.fov) / 2))))
    else:
        usd_camera.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
        aperture = 10.0 * float(c.ortho_height)  # USD apertures are in tenths of a scene unit
    usd_camera.CreateVerticalApertureAttr(aperture)
    usd_camera.CreateHorizontalApertureAttr(aperture * width / height)
    usd_camera.CreateClippingRangeAttr(Gf.Vec2f(float(near), float(min(far, 1e30))))


@dataclass(frozen=True)
class SceneForUsd:
    """What a scene exports, in plain terms (gv.pipelines.usd_scene fills it from a scene file).

    ``volumes``: (.gvo path, [(4×4 T·R·S model matrix, colour or None) per instance]);
    ``meshes``: objects with ``vertices``, ``faces``, ``color``, ``model_matrix``;
    ``camera``: an object with ``position``, ``target``, ``up``, ``fov``, ``ortho_height``."""

    name: str
    volumes: list[tuple[Path, list[tuple[np.ndarray, tuple | None]]]]
    meshes: list
    camera: object
    width: int
    height: int
    near: float
    far: float


def write_scene_usd(scene: SceneForUsd, path_out: str | os.PathLike[str], *, level: int | None = None) -> dict:
    """``path_out`` holding the meshes, the volume instances and the camera; one ``.vdb`` per volume file."""
    out = check_usd_target(path_out)
    vdb_paths, grids = [], {}
    with atomic_output(out) as tmp:
        stage, root = _new_stage(tmp, Tf.MakeValidIdentifier(scene.name))
        if scene.volumes:
            instancer = UsdGeom.PointInstancer.Define(stage, f"{root}/volumes")
            UsdGeom.Scope.Define(stage, f"{instancer.GetPath()}/prototypes")  # drawn only through the instancer
            targets = []
            for i, (gvo, _) in enumerate(scene.volumes):
                name = Tf.MakeValidIdentifier(f"{Path(gvo).stem}_{i}")
                vdb_path = out.with_name(f"{out.stem}_{name}.vdb")
                target = f"{instancer.GetPath()}/prototypes/{name}"
                grids[str(gvo)] = define_volume(stage, target, Path(gvo), vdb_path, out.parent, level)
                vdb_paths.append(str(vdb_path))
                targets.append(Sdf.Path(target))
            instancer.CreatePrototypesRel().SetTargets(targets)
            instances = [(k, m, c) for k, (_, placed) in enumerate(scene.volumes) for m, c in placed]
            poses = [_instance_pose(m) for _, m, _ in instances]
            instancer.CreateProtoIndicesAttr(Vt.IntArray([k for k, _, _ in instances]))
            instancer.CreatePositionsAttr(Vt.Vec3fArray([p[0] for p in poses]))
            instancer.CreateOrientationsfAttr(Vt.QuatfArray([p[1] for p in poses]))
            instancer.CreateScalesAttr(Vt.Vec3fArray([p[2] for p in poses]))
            if any(c is not None for _, _, c in instances):  # the colour each instance multiplies its volume's by
                tint = UsdGeom.PrimvarsAPI(instancer).CreatePrimvar(
                    "displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.vertex
                )
                tint.Set(Vt.Vec3fArray([_vec3(c if c is not None else (1.0, 1.0, 1.0)) for _, _, c in instances]))
            instancer.CreateExtentAttr(instancer.ComputeExtentAtTime(Usd.TimeCode.Default(), Usd.TimeCode.Default()))
        if scene.meshes:
            UsdGeom.Xform.Define(stage, f"{root}/meshes")
        for i, mesh in enumerate(scene.meshes):
            _define_mesh(stage, f"{root}/meshes/mesh_{i}", mesh)
        _define_camera(stage, f"{root}/camera", scene.camera, scene.width, scene.height, scene.near, scene.far)
        stage.GetRootLayer().Save()
    count = sum(len(placed) for _, placed in scene.volumes)
    return {"output": str(out), "vdb": vdb_paths, "grids": grids, "instances": count, "meshes": len(scene.meshes)}
