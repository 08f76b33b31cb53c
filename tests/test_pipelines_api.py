"""The Python API: ``gv.pipelines`` exposes a bake function for every source, the exports,
the presets and the scene loader, each documented, and each doing what its command does."""

from __future__ import annotations

import inspect
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import gv.pipelines as api
from gv.errors import GvInputError
from gv.format.reader import GvoFile
from gv.tools.mesh_volume import integrated_density

EXPECTED = {
    "bake_hypertexture",
    "bake_mesh",
    "bake_csg",
    "bake_vdb",
    "bake_sample",
    "export_vdb",
    "export_usd",
    "preset",
    "PRESET_NAMES",
    "load_scene",
    "Pipeline",
    "RenderSettings",
}

CUBE_OBJ = """v -0.5 -0.5 -0.5
v 0.5 -0.5 -0.5
v 0.5 0.5 -0.5
v -0.5 0.5 -0.5
v -0.5 -0.5 0.5
v 0.5 -0.5 0.5
v 0.5 0.5 0.5
v -0.5 0.5 0.5
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 4 7 3
f 4 8 7
f 1 5 8
f 1 8 4
f 2 3 7
f 2 7 6
"""


def test_every_name_is_importable_and_documented() -> None:
    assert EXPECTED <= set(api.__all__)
    for name in api.__all__:
        obj = getattr(api, name)
        if callable(obj):
            doc = inspect.getdoc(obj) or ""
            assert len(doc.split()) >= 8, f"gv.pipelines.{name} is not documented"


def test_importing_the_api_needs_neither_openvdb_nor_usd() -> None:
    code = "import sys, gv.pipelines; print(sorted(m for m in ('pyopenvdb', 'pxr') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_presets_and_scene_loader() -> None:
    from gv.runtime.presets import PRESETS

    assert set(api.PRESET_NAMES) == {"fast", "balanced", "accurate"}
    assert api.preset("fast") is PRESETS["fast"]
    with pytest.raises(GvInputError, match="unknown preset"):
        api.preset("fastest")
    scene, _ = api.load_scene({"camera": {"fov": 30.0}, "volume": [{"file": "a.gvo"}]})
    assert isinstance(scene, api.Scene) and scene.camera.fov == 30.0 and scene.volume[0].file == "a.gvo"


def test_sample_to_vdb_and_usd_and_back(tmp_path: Path) -> None:
    import pyopenvdb as vdb

    gvo = api.bake_sample(tmp_path / "new" / "s.gvo", depth=2)  # the folder is made
    assert gvo.is_file()
    summary = api.export_vdb(gvo, tmp_path / "s.vdb", surface=True, normals=True)
    assert summary["grids"] == ["density", "Cd", "N", "surface"]
    assert sorted(g.name for g in vdb.readAllGridMetadata(str(tmp_path / "s.vdb"))) == sorted(summary["grids"])
    back = api.bake_vdb(tmp_path / "back.gvo", tmp_path / "s.vdb")
    assert integrated_density(back) == pytest.approx(integrated_density(gvo), rel=1e-3)
    with GvoFile(back) as f:
        assert [c.name for c in f.layout.channels] == ["density", "color"]
    usd = api.export_usd(gvo, tmp_path / "s.usda")
    assert Path(usd["output"]).is_file() and usd["grids"] == ["density", "Cd"]


def same_octree(a: Path, b: Path) -> bool:
    with GvoFile(a) as fa, GvoFile(b) as fb:
        if not np.array_equal(fa.nodes, fb.nodes) or fa.origin != fb.origin or fa.size != fb.size:
            return False
        return all(fa.raw_brick(i) == fb.raw_brick(i) for i in range(len(fa.bricks)))


def test_mesh_and_csg_bake_as_their_commands_do(tmp_path: Path) -> None:
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    api.bake_mesh(tmp_path / "api.gvo", tmp_path / "cube.obj", depth=2)
    cli = [sys.executable, "-m", "gv.pipelines.cli_bake"]
    res = subprocess.run([*cli, "mesh", str(tmp_path / "cube.obj"), "--depth", "2", "-o", str(tmp_path / "cli.gvo")])
    assert res.returncode == 0
    assert same_octree(tmp_path / "api.gvo", tmp_path / "cli.gvo")
    assert integrated_density(tmp_path / "api.gvo") == pytest.approx(1.0, rel=0.02)
    recipe = tmp_path / "part.toml"
    recipe.write_text(
        'result = "part"\n[solids.part]\nop = "difference"\nof = ["block", "ball"]\n'
        '[solids.block]\nop = "cube"\nsize = 1.0\n[solids.ball]\nop = "sphere"\nradius = 0.4\ncolor = [1.0, 0.0, 0.0]\n'
    )
    api.bake_csg(tmp_path / "csg.gvo", recipe, depth=2)
    res = subprocess.run([*cli, "csg", str(recipe), "--depth", "2", "-o", str(tmp_path / "csg_cli.gvo")])
    assert res.returncode == 0
    assert same_octree(tmp_path / "csg.gvo", tmp_path / "csg_cli.gvo")
    with GvoFile(tmp_path / "csg.gvo") as f:
        assert f.provenance["tool"] == "gv-bake csg"


def test_bake_mesh_refuses_what_gv_bake_mesh_refuses(tmp_path) -> None:
    """A flat quad has no inside: refused before any bake, as by the command, and nothing written."""
    from gv.errors import GvInputError
    from gv.pipelines import bake_mesh

    quad = tmp_path / "quad.obj"
    quad.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    with pytest.raises(GvInputError, match="no inside"):
        bake_mesh(tmp_path / "quad.gvo", quad, depth=2)
    assert not (tmp_path / "quad.gvo").exists()
