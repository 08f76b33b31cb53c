"""No run overwrites its own input, files from someone else write only under their own folder,
and the temporary files a killed write left are removed by the next write of that target.

Each refusal is exit 2 with one line, before any device work (NO_DEVICE: a command that got
that far would exit 1), and leaves every file as it was.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from helpers.cli import NO_DEVICE, files, one_line_exit_2, run_cli
from helpers.meshes import CUBE_OBJ

from gv.atomic import STALE_TEMP_SECONDS, remove_stale_temps, write_text
from gv.errors import GvInputError
from gv.pipelines.scene import load_scene
from gv.pipelines.scene_render import output_images
from gv.tools.batch import check_summary, load_manifest
from gv.tools.sample import bake_sphere


@pytest.fixture(scope="module")
def sphere(tmp_path_factory) -> Path:
    return bake_sphere(tmp_path_factory.mktemp("inputs") / "e.gvo", depth=1, brick_res=4)


def bake_args(tmp_path: Path, sphere: Path, case: str) -> list[str]:
    """A gv-bake command line whose output is its own input, in ``tmp_path``."""
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    (tmp_path / "e.gvo").write_bytes(sphere.read_bytes())
    (tmp_path / "r.toml").write_text('result = "a"\n[solids.a]\nop = "mesh"\npath = "cube.obj"\n')
    (tmp_path / "h.toml").write_text("")
    return {
        "mesh": ["mesh", "cube.obj", "-o", "cube.obj"],
        "mesh-hypertexture": ["mesh", "cube.obj", "--hypertexture", "h.toml", "-o", "h.toml"],
        "csg-recipe": ["csg", "r.toml", "-o", "r.toml"],
        "csg-mesh": ["csg", "r.toml", "-o", "./sub/../cube.obj"],
        "vdb": ["vdb", "e.gvo", "-o", "e.gvo"],
        "export-vdb": ["export-vdb", "e.gvo", "--level", "0", "-o", "e.gvo"],
        "hypertexture-config": ["hypertexture", "--config", "h.toml", "-o", "h.toml"],
        "hypertexture-json": ["hypertexture", "-o", "x.gvo", "--json", "x.gvo"],
    }[case]


@pytest.mark.parametrize(
    "case",
    [
        "mesh",
        "mesh-hypertexture",
        "csg-recipe",
        "csg-mesh",
        "vdb",
        "export-vdb",
        "hypertexture-config",
        "hypertexture-json",
    ],
)
def test_bake_refuses_an_output_that_is_its_input(sphere: Path, tmp_path: Path, case: str) -> None:
    args = bake_args(tmp_path, sphere, case)
    (tmp_path / "sub").mkdir()
    before = files(tmp_path)
    res = run_cli("gv.pipelines.cli_bake", *args, *NO_DEVICE, cwd=tmp_path)
    words = "x.gvo is also -o" if case == "hypertexture-json" else "is an input of this run"
    one_line_exit_2(res, words)
    assert files(tmp_path) == before


@pytest.mark.parametrize("link", ["same", "hard", "symlink"])
def test_render_refuses_to_write_over_its_input(sphere: Path, tmp_path: Path, link: str) -> None:
    volume = tmp_path / "e.exr"  # a .gvo by content: gv-render reads any name
    volume.write_bytes(sphere.read_bytes())
    output = volume
    if link == "hard":
        output = tmp_path / "h.exr"
        os.link(volume, output)
    elif link == "symlink":
        output = tmp_path / "s.exr"
        output.symlink_to(volume)
    before = files(tmp_path)
    res = run_cli("gv.pipelines.cli_render", str(volume), "-o", str(output), *NO_DEVICE)
    one_line_exit_2(res, "is an input of this run")
    assert files(tmp_path) == before


def manifest(tmp_path: Path, output: str) -> Path:
    (tmp_path / "m").mkdir(exist_ok=True)
    path = tmp_path / "m" / "m.toml"
    path.write_text(f'[batch]\noutput = "{output}"\n[[asset]]\nname = "s"\nkind = "sample"\n')
    return path


def test_batch_summary_may_not_replace_the_manifest(tmp_path: Path) -> None:
    path = manifest(tmp_path, "baked")
    before = files(tmp_path)
    res = run_cli("gv.pipelines.cli_bake", "batch", str(path), "--summary", str(path), *NO_DEVICE)
    one_line_exit_2(res, "--summary", "is an input of this run")
    assert files(tmp_path) == before
    check_summary(tmp_path / "m" / "summary.json", load_manifest(path))  # any other file is fine


@pytest.mark.parametrize("output", ["../elsewhere", "/tmp/gv-hardening-elsewhere", "baked/../../x"])
def test_batch_outputs_stay_under_the_manifest_folder(tmp_path: Path, output: str) -> None:
    path = manifest(tmp_path, output)
    with pytest.raises(GvInputError, match=r"batch\.output.*is outside.*--output-root"):
        load_manifest(path)
    res = run_cli("gv.pipelines.cli_bake", "batch", str(path), *NO_DEVICE)
    one_line_exit_2(res, "batch.output")
    assert not (tmp_path / "elsewhere").exists() and not Path("/tmp/gv-hardening-elsewhere").exists()
    if not output.startswith("/"):
        root = load_manifest(path, output_root=tmp_path).output  # the command line may allow more
        assert root.resolve().is_relative_to(tmp_path.resolve())


SCENE = """\
[[volume]]
file = "v.gvo"

[output]
image = "out/s.exr"
"""


@pytest.mark.parametrize(
    "override, words",
    [
        ("output.image=../x.exr", "is outside"),
        ("output.image=/tmp/gv-hardening-x.exr", "is outside"),
        ("output.png=out/s.exr", "is also 'output.image'"),
        ("output.image=v.png", "is an input of this run"),
        ("output.image=scene.exr", "is an input of this run"),
    ],
)
def test_scene_outputs_stay_in_the_scene_folder_and_off_its_inputs(
    sphere: Path, tmp_path: Path, override: str, words: str
) -> None:
    folder = tmp_path / "scene"
    folder.mkdir()
    text = SCENE.replace("v.gvo", "v.png") if "v.png" in override else SCENE
    (folder / ("v.png" if "v.png" in override else "v.gvo")).write_bytes(sphere.read_bytes())
    scene_file = folder / ("scene.exr" if "scene.exr" in override else "scene.toml")
    scene_file.write_text(text)
    before = files(tmp_path)
    res = run_cli("gv.pipelines.cli_render", "scene", str(scene_file), "-D", override, *NO_DEVICE)
    one_line_exit_2(res, words)
    assert files(tmp_path) == before


def test_scene_output_root_allows_another_folder(sphere: Path, tmp_path: Path) -> None:
    folder = tmp_path / "scene"
    folder.mkdir()
    (folder / "scene.toml").write_text(SCENE)
    scene, base = load_scene(folder / "scene.toml", ["output.image=../renders/x.exr"])
    with pytest.raises(GvInputError, match="outside"):
        output_images(scene, base)
    [(path, with_depth)] = output_images(scene, base, root=tmp_path)
    assert path == folder / "../renders/x.exr" and with_depth


def temp(path: Path, seconds_old: float) -> Path:
    """A file at ``path`` last written ``seconds_old`` seconds ago."""
    path.write_bytes(b"partial")
    then = time.time() - seconds_old
    os.utime(path, (then, then))
    return path


def test_a_bake_removes_stale_temporaries_of_its_target_only(tmp_path: Path) -> None:
    old = STALE_TEMP_SECONDS + 60
    stale = temp(tmp_path / ".x.gvo.k3j_9a2b.tmp", old)
    live = temp(tmp_path / ".x.gvo.q8w2e4r6.tmp", 10)  # maybe another bake, still writing
    other_target = temp(tmp_path / ".y.gvo.k3j_9a2b.tmp", old)
    not_ours = temp(tmp_path / ".x.gvo.backup.tmp", old)
    bake_sphere(tmp_path / "x.gvo", depth=1, brick_res=4)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["x.gvo", live.name, other_target.name, not_ours.name])
    assert not stale.exists()


def test_an_atomic_write_removes_stale_temporaries_of_its_target(tmp_path: Path) -> None:
    stale = temp(tmp_path / ".s.json.abcdefgh.json", STALE_TEMP_SECONDS + 1)
    folder_named_so = tmp_path / ".s.json.zzzzzzzz.json"
    folder_named_so.mkdir()
    then = time.time() - STALE_TEMP_SECONDS - 1
    os.utime(folder_named_so, (then, then))
    write_text(tmp_path / "s.json", "{}")
    assert not stale.exists() and folder_named_so.is_dir()  # only regular files are removed
    assert remove_stale_temps(tmp_path / "s.json") == []
