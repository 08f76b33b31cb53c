"""gv-bake batch: content-hash caching, failures that do not stop the others, resumption."""

from __future__ import annotations

import importlib.resources
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gv.errors import GvInputError
from gv.tools.batch import load_manifest

MANIFEST = """
[batch]
output = "out"
jobs = 2

[[asset]]
name = "small"
kind = "sample"
options = { depth = 1 }

[[asset]]
name = "soft"
kind = "sample"
options = { depth = 2, shell = 0.3, brick-res = 8 }

[[asset]]
name = "broken"
kind = "sample"
options = { depth = 99 }
"""


def gv_bake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_bake", *args], capture_output=True, text=True)


def summary(folder: Path) -> dict:
    return json.loads((folder / "out" / "batch-summary.json").read_text())


def test_batch_bakes_caches_and_reports(tmp_path: Path) -> None:
    manifest = tmp_path / "m.toml"
    manifest.write_text(MANIFEST)
    first = gv_bake("batch", str(manifest))
    assert first.returncode == 1, first.stderr  # one asset fails, the others still finish
    s = summary(tmp_path)
    status = {a["name"]: a["status"] for a in s["assets"]}
    assert status == {"small": "baked", "soft": "baked", "broken": "failed"}
    broken = next(a for a in s["assets"] if a["name"] == "broken")
    assert "depth 99" in broken["error"]
    outputs = sorted(p.name for p in (tmp_path / "out").glob("*.gvo"))
    assert len(outputs) == 2 and all(n.startswith(("small-", "soft-")) for n in outputs)
    for a in s["assets"]:
        if a["status"] == "baked":
            assert gv_bake("verify", a["output"]).returncode == 0
            assert a["bytes"] == Path(a["output"]).stat().st_size

    second = gv_bake("batch", str(manifest), "--jobs", "1")
    assert second.returncode == 1
    assert {a["name"]: a["status"] for a in summary(tmp_path)["assets"]} == {
        "small": "cached",
        "soft": "cached",
        "broken": "failed",
    }

    # an edited asset gets a new hash and is baked again; the unchanged one is not
    manifest.write_text(MANIFEST.replace("depth = 99", "depth = 1, radius = 0.5"))
    third = gv_bake("batch", str(manifest))
    assert third.returncode == 0, third.stderr
    assert {a["name"]: a["status"] for a in summary(tmp_path)["assets"]} == {
        "small": "cached",
        "soft": "cached",
        "broken": "baked",
    }


def test_interrupted_batch_redoes_only_what_is_missing(tmp_path: Path) -> None:
    manifest = tmp_path / "m.toml"
    manifest.write_text(MANIFEST.replace("depth = 99", "depth = 1"))
    assert gv_bake("batch", str(manifest)).returncode == 0
    outputs = {a["name"]: Path(a["output"]) for a in summary(tmp_path)["assets"]}
    # as if the batch had died before finishing "soft": its output is missing, and a
    # half-written temporary of it is lying around
    outputs["soft"].unlink()
    (tmp_path / "out" / f".{outputs['soft'].name}.abc.tmp").write_bytes(b"partial")
    before = outputs["small"].stat().st_mtime_ns
    assert gv_bake("batch", str(manifest)).returncode == 0
    status = {a["name"]: a["status"] for a in summary(tmp_path)["assets"]}
    assert status == {"small": "cached", "soft": "baked", "broken": "cached"}
    assert outputs["small"].stat().st_mtime_ns == before


def test_same_bytes_whatever_the_job_count(tmp_path: Path) -> None:
    for jobs in ("1", "2"):
        folder = tmp_path / jobs
        folder.mkdir()
        (folder / "m.toml").write_text(MANIFEST.replace("depth = 99", "depth = 1"))
        assert gv_bake("batch", str(folder / "m.toml"), "--jobs", jobs).returncode == 0
    a = sorted((tmp_path / "1" / "out").glob("*.gvo"))
    b = sorted((tmp_path / "2" / "out").glob("*.gvo"))
    assert [p.name for p in a] == [p.name for p in b]
    assert all(x.read_bytes() == y.read_bytes() for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize(
    "text, message",
    [
        ("[batch]\nouput = 'x'\n[[asset]]\nname='a'\nkind='sample'\n", "batch.ouput: unknown key"),
        ("[[asset]]\nname='a'\nkind='sample'\ncolour = 1\n", r"asset\[0\]\.colour: unknown key"),
        ("[[asset]]\nname='a'\nkind='sample'\n[[asset]]\nname='a'\nkind='sample'\n", "used twice"),
        ("[batch]\njobs = 0\n[[asset]]\nname='a'\nkind='sample'\n", "batch.jobs"),
        ("[batch]\n", "no \\[\\[asset\\]\\]"),
        ("[[asset]\n", "not valid TOML"),
    ],
)
def test_bad_manifests(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(GvInputError, match=message) as err:
        load_manifest(path)
    assert str(path) in str(err.value)
    out = gv_bake("batch", str(path))
    assert out.returncode == 2 and out.stderr.count("\n") == 1


def test_unknown_key_error_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[batch]\noutput = 'x'\n\n[[asset]]\nname = 'a'\nkind = 'sample'\nflavour = 'x'\n")
    with pytest.raises(GvInputError, match=r"bad\.toml:7: asset\[0\]\.flavour"):
        load_manifest(path)


@pytest.mark.parametrize(
    "text, message",
    [
        # the second asset's keys are written after the first's: the first match was the wrong line
        ("[[asset]]\nname = 'a'\nkind = 'sample'\n\n[[asset]]\nname = 'a'\nkind = 'sample'\n", r":6: asset\[1\]\.name"),
        ("[[asset]]\nname = 'a'\nkind = 'sample'\n[[asset]]\nname = 'b'\nkind = 3\n", r":6: asset\[1\]\.kind"),
        (
            "[[asset]]\nname = 'a'\nkind = 'sample'\noptions = { depth = 1 }\n"
            "[[asset]]\nname = 'b'\nkind = 'sample'\noptions = { depth = 1, o = 'x' }\n",
            r":8: asset\[1\]\.options\.o",
        ),
    ],
)
def test_errors_name_the_line_of_the_asset(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(GvInputError, match=message):
        load_manifest(path)


def cube_obj(half: float) -> str:
    """A closed cube of edge 2 * half, as OBJ text."""
    corners = [(x, y, z) for x in (-half, half) for y in (-half, half) for z in (-half, half)]
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1)]
    faces += [(2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return "".join(f"v {x} {y} {z}\n" for x, y, z in corners) + "".join(
        f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces
    )


CSG_MANIFEST = """
[batch]
output = "out"

[[asset]]
name = "part"
kind = "csg"
input = "recipes/part.toml"
options = { depth = 2 }

[[asset]]
name = "small"
kind = "sample"
options = { depth = 1 }
"""


@pytest.mark.slow
def test_csg_meshes_are_part_of_the_hash(tmp_path: Path) -> None:
    (tmp_path / "recipes" / "parts").mkdir(parents=True)
    recipe = 'result = "part"\n[solids.part]\nop = "difference"\nof = ["box", "hole"]\n'
    recipe += '[solids.box]\nop = "mesh"\npath = "parts/box.obj"\n[solids.hole]\nop = "sphere"\nradius = 0.3\n'
    recipe += '[solids.spare]\nop = "mesh"\npath = "parts/spare.obj"\n'  # not part of the result: not read
    (tmp_path / "recipes" / "part.toml").write_text(recipe)
    mesh = tmp_path / "recipes" / "parts" / "box.obj"  # relative to the recipe, as the loader reads it
    mesh.write_text(cube_obj(0.5))
    spare = mesh.with_name("spare.obj")
    spare.write_text(cube_obj(0.5))
    decoy = tmp_path / "parts" / "box.obj"  # the same path relative to the manifest: not what is baked
    decoy.parent.mkdir()
    decoy.write_text(cube_obj(0.5))
    manifest = tmp_path / "m.toml"
    manifest.write_text(CSG_MANIFEST)

    def batch() -> dict[str, tuple[str, str]]:
        out = gv_bake("batch", str(manifest))
        assert out.returncode == 0, out.stderr
        return {a["name"]: (a["status"], a["output"]) for a in summary(tmp_path)["assets"]}

    first = batch()
    assert {name: status for name, (status, _) in first.items()} == {"part": "baked", "small": "baked"}
    decoy.write_text(cube_obj(0.3))
    spare.write_text(cube_obj(0.3))
    assert {name: status for name, (status, _) in batch().items()} == {"part": "cached", "small": "cached"}
    mesh.write_text(cube_obj(0.4))
    third = batch()
    assert third["part"][0] == "baked" and third["small"][0] == "cached"
    assert third["part"][1] != first["part"][1] and Path(first["part"][1]).exists()  # each hash its own file
    assert Path(third["part"][1]).read_bytes() != Path(first["part"][1]).read_bytes()
    assert batch()["part"][0] == "cached"


def test_mesh_materials_and_textures_are_part_of_the_hash(tmp_path: Path) -> None:
    from PIL import Image

    from gv.tools.batch import asset_hash

    samples = Path(str(importlib.resources.files("pymeshlab") / "tests" / "sample_meshes"))
    for name in ("bunny10k_textured.obj", "bunny10k_textured.mtl", "TextureDouble_A.png"):
        shutil.copy(samples / name, tmp_path / name)
    (tmp_path / "part.toml").write_text('result = "b"\n[solids.b]\nop = "mesh"\npath = "bunny10k_textured.obj"\n')
    manifest = tmp_path / "m.toml"
    manifest.write_text(
        '[batch]\noutput = "out"\n'
        '[[asset]]\nname = "bunny"\nkind = "mesh"\ninput = "bunny10k_textured.obj"\noptions = { depth = 2 }\n'
        '[[asset]]\nname = "shell"\nkind = "mesh"\ninput = "bunny10k_textured.obj"\n'
        'options = { depth = 2, hypertexture = "params.toml" }\n'
        '[[asset]]\nname = "csg"\nkind = "csg"\ninput = "part.toml"\n'
    )
    (tmp_path / "params.toml").write_text("")
    assets = load_manifest(manifest).assets

    def hashes() -> list[str]:
        return [asset_hash(a, tmp_path) for a in assets]

    before = hashes()
    Image.new("RGB", (8, 8), (255, 0, 0)).save(tmp_path / "TextureDouble_A.png")
    after = hashes()
    # the texture colours the plain mesh bake; the hypertexture and csg bakes use the geometry only
    assert [b != a for b, a in zip(before, after, strict=True)] == [True, False, False]
    mtl = tmp_path / "bunny10k_textured.mtl"
    mtl.write_text(mtl.read_text().replace("TextureDouble_A.png", "other.png"))
    assert [a != m for a, m in zip(after, hashes(), strict=True)] == [True, False, False]


def test_texture_edits_rebake(tmp_path: Path) -> None:
    from PIL import Image

    samples = Path(str(importlib.resources.files("pymeshlab") / "tests" / "sample_meshes"))
    for name in ("bunny10k_textured.obj", "bunny10k_textured.mtl", "TextureDouble_A.png"):
        shutil.copy(samples / name, tmp_path / name)
    manifest = tmp_path / "m.toml"
    manifest.write_text(
        '[batch]\noutput = "out"\n'
        '[[asset]]\nname = "bunny"\nkind = "mesh"\ninput = "bunny10k_textured.obj"\noptions = { depth = 2 }\n'
    )
    assert gv_bake("batch", str(manifest)).returncode == 0
    first = summary(tmp_path)["assets"][0]
    Image.new("RGB", (8, 8), (255, 0, 0)).save(tmp_path / "TextureDouble_A.png")
    assert gv_bake("batch", str(manifest)).returncode == 0
    second = summary(tmp_path)["assets"][0]
    assert second["status"] == "baked"
    assert Path(second["output"]).read_bytes() != Path(first["output"]).read_bytes()  # the colour changed


def test_summary_folder_is_checked(tmp_path: Path) -> None:
    manifest = tmp_path / "m.toml"
    manifest.write_text("[batch]\noutput = 'out'\n[[asset]]\nname = 'a'\nkind = 'sample'\noptions = { depth = 1 }\n")
    out = gv_bake("batch", str(manifest), "--summary", str(tmp_path / "nodir" / "s.json"), "-q")
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("\n") == 1 and "--summary: output folder" in out.stderr and "nodir" in out.stderr
    assert not (tmp_path / "nodir").exists()


def test_summary_is_replaced_whole(tmp_path: Path) -> None:
    from gv.tools.batch import AssetResult, write_summary

    path = tmp_path / "s.json"
    path.write_text("old")
    result = AssetResult("a", "sample", "baked", "a.gvo", 1.0, 10)
    write_summary([result], path)
    assert json.loads(path.read_text())["counts"] == {"baked": 1, "cached": 0, "failed": 0}
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]  # no temporary left beside it
    with pytest.raises(GvInputError, match="is a folder"):
        write_summary([result], tmp_path)
