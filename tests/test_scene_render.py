"""gv-render scene.toml: triangles by Embree, volumes composited against their depth."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from gv.errors import GvInputError
from gv.pipelines.scene import OutputSpec, load_scene
from gv.pipelines.scene_render import render_scene
from gv.runtime.image_io import read_image
from gv.tools.sample import bake_sphere

SCENE = """\
[camera]
position = [0.0, 0.0, 5.0]
fov = 30.0

[render]
width = 64
height = 48
near = 0.5
far = 50.0

[settings]
density_scale = 40.0

[[mesh]]
primitive = "cube"
size = [0.6]
color = [0.1, 0.2, 0.9]
transform = { translate = [0.5, 0.0, 1.5] }

[[volume]]
file = "v.gvo"
[[volume.instance]]
transform = { translate = [-0.6, 0.0, 0.0], scale = 0.5 }
color = [1.0, 0.2, 0.1]
[[volume.instance]]
transform = { translate = [0.6, 0.0, 0.0], scale = 0.5 }
color = [0.1, 1.0, 0.1]

[output]
image = "out/s.exr"
png = "out/s.png"
depth = "gl"
"""


def gv_render(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gv.pipelines.cli_render", *args], capture_output=True, text=True)


@pytest.fixture
def scene_dir(tmp_path: Path) -> Path:
    bake_sphere(tmp_path / "v.gvo", depth=2, radius=0.8)
    (tmp_path / "scene.toml").write_text(SCENE)
    return tmp_path


def test_scene_renders_with_occlusion_and_gl_depth(scene_dir: Path) -> None:
    out = gv_render(str(scene_dir / "scene.toml"))
    assert out.returncode == 0, out.stderr
    pixels, names = read_image(scene_dir / "out" / "s.exr")
    assert names == ["R", "G", "B", "A", "Z"]
    z = pixels[..., 4]
    assert np.all((z >= 0) & (z <= 1)) and np.any(z == 1.0) and np.any(z < 1.0)  # GL: 1 is cleared
    r, g, b = pixels[24, 16, 0], pixels[24, 16, 1], pixels[24, 16, 2]  # left instance, red
    assert r > 3 * g and r > 3 * b
    # the blue box, in front of the green instance, hides it
    right = pixels[24, 44]
    assert right[2] > 3 * right[1]
    assert (scene_dir / "out" / "s.png").is_file()


def test_dict_scene_equals_file_scene(scene_dir: Path) -> None:
    a, base = load_scene(scene_dir / "scene.toml")
    b, _ = load_scene(tomllib.loads(SCENE))
    assert a == b
    res = render_scene(a, base)
    assert res["rgba"].shape == (48, 64, 4)


def test_bad_scene_exit_2_with_file_and_line(scene_dir: Path) -> None:
    (scene_dir / "bad.toml").write_text(SCENE.replace("fov = 30.0", "fov = 30.0\nzoom = 2"))
    out = gv_render(str(scene_dir / "bad.toml"))
    assert out.returncode == 2
    assert "bad.toml:4" in out.stderr and "camera.zoom" in out.stderr
    out = gv_render(str(scene_dir / "scene.toml"), "-D", "volume.0.file=missing.gvo")
    assert out.returncode == 2 and "missing.gvo" in out.stderr
    out = gv_render(str(scene_dir / "scene.toml"), "-D", "volume.0.instance.0.transform.scale=[1.0, 2.0, 1.0]")
    assert out.returncode == 2 and "non-uniform scale" in out.stderr


def test_unreadable_brick_fails_the_scene_unless_allowed(scene_dir: Path) -> None:
    from helpers.damage import damage_bricks

    good = scene_dir / "good.gvo"
    (scene_dir / "v.gvo").rename(good)
    # every brick: a view need not read the root (rays that jump zero blocks can leave the
    # box before their level of detail comes down to it)
    damage_bricks(good, scene_dir / "v.gvo", every=True)
    res = gv_render(str(scene_dir / "scene.toml"), "-q")
    assert res.returncode == 2, res.stderr
    assert "checksum mismatch" in res.stderr and "render.allow_bad_bricks" in res.stderr
    assert not (scene_dir / "out" / "s.exr").exists()
    res = gv_render(str(scene_dir / "scene.toml"), "-q", "-D", "render.allow_bad_bricks=true")
    assert res.returncode == 0, res.stderr
    assert (scene_dir / "out" / "s.exr").exists()


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


PLANES = "near = 0.5\nfar = 50.0"
BAD_PLANES = [
    ("near = 2.0\nfar = 2.0", "'render.far'", "far plane must be > near"),
    ("near = 3.0\nfar = 2.0", "'render.far'", "far plane must be > near"),
    ("near = 0.0\nfar = 50.0", "'render.near'", "near plane must be finite and > 0"),
    ("near = -1.0\nfar = 50.0", "'render.near'", "near plane must be finite and > 0"),
    ("near = inf\nfar = 50.0", "'render.near'", "near plane must be finite and > 0"),
    ("near = 0.5\nfar = inf", "'render.far'", "an infinite far plane is only meaningful with reversed-Z"),
]


@pytest.mark.parametrize("planes, key, problem", BAD_PLANES)
def test_bad_planes_for_gl_depth_are_refused_when_the_scene_is_read(
    scene_dir: Path, planes: str, key: str, problem: str
) -> None:
    (scene_dir / "bad.toml").write_text(SCENE.replace(PLANES, planes))
    with pytest.raises(GvInputError) as info:
        load_scene(scene_dir / "bad.toml")
    line = 9 if key == "'render.far'" else 8  # the line that sets the key
    assert str(info.value).startswith(f"{scene_dir / 'bad.toml'}:{line}: {key}: {problem}")
    assert "output.depth = 'gl'" in str(info.value)


@pytest.mark.parametrize("planes, key, problem", BAD_PLANES[1::2])
def test_bad_planes_exit_2_with_one_line_and_write_nothing(
    scene_dir: Path, planes: str, key: str, problem: str
) -> None:
    (scene_dir / "bad.toml").write_text(SCENE.replace(PLANES, planes))
    before = snapshot(scene_dir)
    out = gv_render(str(scene_dir / "bad.toml"))
    assert out.returncode == 2
    lines = out.stderr.splitlines()
    assert len(lines) == 1, out.stderr
    assert "bad.toml:" in lines[0] and key in lines[0] and problem in lines[0]
    assert out.stdout == ""  # not one volume was rendered (each prints a progress line)
    assert snapshot(scene_dir) == before  # not even the output folder


def test_bad_planes_leave_existing_outputs_byte_identical(scene_dir: Path) -> None:
    (scene_dir / "out").mkdir()
    (scene_dir / "out" / "s.exr").write_bytes(b"an earlier render")
    (scene_dir / "out" / "s.png").write_bytes(b"its preview")
    before = snapshot(scene_dir)
    out = gv_render(str(scene_dir / "scene.toml"), "-D", "render.far=0.25")
    assert out.returncode == 2 and len(out.stderr.splitlines()) == 1, out.stderr
    assert "'render.far'" in out.stderr and out.stdout == ""
    assert snapshot(scene_dir) == before


def test_planes_are_checked_only_for_depths_that_use_them(scene_dir: Path) -> None:
    reversed_to_infinity = SCENE.replace(PLANES, "near = 0.5\nfar = inf").replace('"gl"', '"reversed"')
    reversed_scene, _ = load_scene(tomllib.loads(reversed_to_infinity))
    assert reversed_scene.render.far == float("inf")
    for depth in ("ray", "eye", "exr"):
        scene, _ = load_scene(tomllib.loads(SCENE.replace(PLANES, "near = 0.0\nfar = -1.0")), [f"output.depth={depth}"])
        assert scene.output.depth == depth
    with pytest.raises(GvInputError, match="'render.near'"):
        load_scene(tomllib.loads(reversed_to_infinity), ["render.near=0"])
    # scenes built in code are held to the same rule
    with pytest.raises(GvInputError, match="'render.far'"):
        dataclasses.replace(reversed_scene, output=OutputSpec(depth="gl"))
