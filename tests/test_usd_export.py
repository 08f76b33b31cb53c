"""gv-bake export-usd (a .gvo) and gv-render export-usd (a scene): the USD files are opened
with pxr and read back (prims, field relationships, fieldName, the .vdb paths they resolve to,
transforms), and validated with OpenUSD's validators (``UsdValidation``: what ``usdchecker``
runs since usd-core dropped ``UsdUtils.ComplianceChecker``), for a .gvo and for a small scene."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyopenvdb as vdb
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdValidation, UsdVol

from gv.format.reader import GvoFile
from gv.pipelines.scene import load_scene
from gv.pipelines.scene_render import load_mesh


def gv_bake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_bake", *args], capture_output=True, text=True)


def gv_render(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_render", *args], capture_output=True, text=True)


def validation_errors(stage: Usd.Stage) -> list[str]:
    context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    return [f"{e.GetName()}: {e.GetMessage()}" for e in context.Validate(stage)]


def fields(volume: UsdVol.Volume, usd_path: Path) -> dict[str, tuple[UsdVol.OpenVDBAsset, Path]]:
    """relationship name → (its OpenVDBAsset, the file its filePath resolves to)."""
    out = {}
    layer = Sdf.Layer.FindOrOpen(str(usd_path))
    for name, target in volume.GetFieldPaths().items():
        asset = UsdVol.OpenVDBAsset(volume.GetPrim().GetStage().GetPrimAtPath(target))
        assert asset, f"field:{name} does not point at an OpenVDBAsset"
        relative = asset.GetFilePathAttr().Get().path
        assert relative.startswith("./"), relative  # the USD and its .vdb move together
        out[name] = (asset, Path(layer.ComputeAbsolutePath(relative)))
    return out


@pytest.fixture(scope="module")
def solid(tmp_path_factory) -> Path:
    """A level-set sphere with a colour grid, baked: a solid with colour."""
    d = tmp_path_factory.mktemp("solid")
    ls = vdb.createLevelSetSphere(radius=0.5, center=(0.2, 0.1, 0.0), voxelSize=0.05)
    ls.name = "surface"
    colour = vdb.Vec3SGrid()
    colour.name, colour.transform = "Cd", ls.transform
    colour.fill((-20, -20, -20), (20, 20, 20), (0.9, 0.3, 0.1), True)
    vdb.write(str(d / "ball.vdb"), [ls, colour])
    res = gv_bake("vdb", str(d / "ball.vdb"), "-o", str(d / "ball.gvo"))
    assert res.returncode == 0, res.stderr
    return d / "ball.gvo"


@pytest.fixture(scope="module")
def fog(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fog")
    res = gv_bake("sample", "-o", str(d / "fog.gvo"), "--depth", "2")
    assert res.returncode == 0, res.stderr
    return d / "fog.gvo"


def test_gvo_becomes_a_volume_with_vdb_fields(solid: Path, tmp_path: Path) -> None:
    usd = tmp_path / "ball.usda"
    res = gv_bake("export-usd", str(solid), "-o", str(usd))
    assert res.returncode == 0, res.stderr
    assert f"wrote {usd}" in res.stdout and f"wrote {tmp_path / 'ball.vdb'}" in res.stdout
    stage = Usd.Stage.Open(str(usd))
    assert validation_errors(stage) == []
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    volumes = [UsdVol.Volume(p) for p in stage.Traverse() if p.IsA(UsdVol.Volume)]
    assert len(volumes) == 1 and stage.GetDefaultPrim().IsValid()
    got = fields(volumes[0], usd)
    assert set(got) == {"density", "Cd", "surface"}  # a solid with colour
    grids = {g.name: g for g in vdb.readAllGridMetadata(str(tmp_path / "ball.vdb"))}
    for name, (asset, file) in got.items():
        assert asset.GetFieldNameAttr().Get() == name  # what Houdini and Blender match on
        assert file == tmp_path / "ball.vdb" and file.is_file()
        assert name in grids
    assert got["surface"][0].GetFieldClassAttr().Get() == "levelSet"
    assert grids["surface"].gridClass == vdb.GridClass.LEVEL_SET
    assert got["density"][0].GetFieldClassAttr().Get() == "fogVolume"
    assert got["Cd"][0].GetFieldDataTypeAttr().Get() == "float3"
    assert got["Cd"][0].GetVectorDataRoleHintAttr().Get() == "Color"
    # The object's placement: the Volume adds no transform, the VDB's puts voxel centres at
    # origin + h·(i + ½), and the extent is the octree's cube.
    xf = UsdGeom.Xformable(volumes[0]).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
    assert np.allclose(np.array(xf), np.eye(4))
    with GvoFile(solid) as f:
        origin, size, h = np.asarray(f.origin), f.size, f.size / (f.layout.brick_res << f.max_depth)
    density = vdb.read(str(tmp_path / "ball.vdb"), "density")
    assert np.allclose(density.transform.indexToWorld((0, 0, 0)), origin + h / 2)
    extent = np.array(volumes[0].GetExtentAttr().Get())
    assert np.allclose(extent, [origin, origin + size])


def test_a_fog_gets_no_level_set(fog: Path, tmp_path: Path) -> None:
    usd = tmp_path / "fog.usdc"
    res = gv_bake("export-usd", str(fog), "-o", str(usd))
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(usd))
    assert validation_errors(stage) == []
    volume = next(UsdVol.Volume(p) for p in stage.Traverse() if p.IsA(UsdVol.Volume))
    assert set(fields(volume, usd)) == {"density", "Cd"}


SCENE = """
[camera]
position = [1.0, 2.0, 5.0]
target = [0.0, 0.5, 0.0]
fov = 35.0

[render]
width = 320
height = 200

[[mesh]]
primitive = "cube"
size = [4.0, 0.1, 4.0]
color = [0.6, 0.5, 0.4]
transform = {{ translate = [0.0, -1.0, 0.0], rotate = [0.0, 20.0, 0.0] }}

[[volume]]
file = "{fog}"
[[volume.instance]]
transform = {{ translate = [-1.0, 0.0, 0.5], rotate = [90.0, 0.0, 30.0], scale = 0.5 }}
[[volume.instance]]
transform = {{ translate = [1.0, 0.5, 0.0] }}
color = [1.0, 0.5, 0.25]

[[volume]]
file = "{solid}"
[[volume.instance]]
transform = {{ translate = [0.0, 2.0, 0.0], rotate = [10.0, 45.0, -20.0], scale = 2.0 }}
"""


def test_scene_becomes_instances_and_meshes(fog: Path, solid: Path, tmp_path: Path) -> None:
    scene_file = tmp_path / "scene.toml"
    scene_file.write_text(SCENE.format(fog=fog, solid=solid))
    usd = tmp_path / "out.usda"
    res = gv_bake("export-usd", str(scene_file), "-o", str(usd))  # scenes are the pipelines layer's
    assert res.returncode == 2 and "gv-render export-usd" in res.stderr and not usd.exists()
    res = gv_render("export-usd", str(scene_file), "-o", str(usd))
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(usd))
    assert validation_errors(stage) == []
    scene, base = load_scene(scene_file)
    instancers = [UsdGeom.PointInstancer(p) for p in stage.Traverse() if p.IsA(UsdGeom.PointInstancer)]
    assert len(instancers) == 1
    inst = instancers[0]
    prototypes = inst.GetPrototypesRel().GetTargets()
    assert len(prototypes) == 2
    kinds = []
    for target in prototypes:
        volume = UsdVol.Volume(stage.GetPrimAtPath(target))
        assert volume
        got = fields(volume, usd)
        assert all(a.GetFieldNameAttr().Get() == n and p.is_file() for n, (a, p) in got.items())
        kinds.append(set(got))
    assert kinds == [{"density", "Cd"}, {"density", "Cd", "surface"}]
    assert list(inst.GetProtoIndicesAttr().Get()) == [0, 0, 1]
    matrices = inst.ComputeInstanceTransformsAtTime(Usd.TimeCode.Default(), Usd.TimeCode.Default())
    expected = [i.transform.matrix() for v in scene.volume for i in v.instance]
    assert len(matrices) == len(expected) == 3
    for m, e in zip(matrices, expected, strict=True):
        assert np.allclose(np.array(m).T, e, atol=1e-5)  # USD matrices act on row vectors
    tint = UsdGeom.PrimvarsAPI(inst).GetPrimvar("displayColor")
    assert tint.GetInterpolation() == UsdGeom.Tokens.vertex  # one per instance
    assert np.allclose(tint.Get(), [(1, 1, 1), (1.0, 0.5, 0.25), (1, 1, 1)])
    meshes = [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 1
    tri = load_mesh(scene.mesh[0], base)
    points = np.array(meshes[0].GetPointsAttr().Get())
    indices = np.array(meshes[0].GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
    assert np.array_equal(indices, tri.faces) and np.allclose(points, tri.vertices)
    xf = np.array(meshes[0].ComputeLocalToWorldTransform(Usd.TimeCode.Default())).T
    assert np.allclose(xf, scene.mesh[0].transform.matrix())
    assert np.allclose(meshes[0].GetDisplayColorAttr().Get()[0], (0.6, 0.5, 0.4))
    cameras = [UsdGeom.Camera(p) for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
    assert len(cameras) == 1
    cam = cameras[0].GetCamera(Usd.TimeCode.Default())
    assert cam.GetFieldOfView(cam.FOVVertical) == pytest.approx(35.0, abs=1e-4)
    assert cam.aspectRatio == pytest.approx(320 / 200)
    world = np.array(cam.transform).T  # camera to world, column vectors
    assert np.allclose(world[:3, 3], (1.0, 2.0, 5.0))
    forward = -world[:3, 2]  # USD cameras look down their -Z
    towards = np.array([0.0, 0.5, 0.0]) - (1.0, 2.0, 5.0)
    assert np.allclose(forward, towards / np.linalg.norm(towards), atol=1e-6)


def test_refusals_exit_2_and_write_nothing(fog: Path, tmp_path: Path) -> None:
    res = gv_bake("export-usd", str(fog), "-o", str(tmp_path / "x.obj"))
    assert res.returncode == 2 and ".usda" in res.stderr
    res = gv_bake("export-usd", str(fog), "-o", str(tmp_path / "nowhere" / "x.usda"))
    assert res.returncode == 2 and "does not exist" in res.stderr
    res = gv_bake("export-usd", str(tmp_path / "missing.gvo"), "-o", str(tmp_path / "x.usda"))
    assert res.returncode == 2 and "no such file" in res.stderr
    (tmp_path / "bad.toml").write_text('[[volume]]\nfile = "absent.gvo"\n')
    res = gv_render("export-usd", str(tmp_path / "bad.toml"), "-o", str(tmp_path / "x.usda"))
    assert res.returncode == 2 and "absent.gvo" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]
