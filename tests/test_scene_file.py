"""Scene files: schema, errors with file/key/line, -D overrides, transforms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gv.errors import GvInputError
from gv.pipelines.scene import Transform, load_scene

SCENE = """\
[camera]
position = [0.0, 1.0, 4.0]
fov = 35.0

[render]
width = 64
height = 48

[settings]
density_scale = 30.0

[[mesh]]
primitive = "cube"
size = [4.0, 0.1, 4.0]

[[volume]]
file = "torus.gvo"
[[volume.instance]]
transform = { translate = [-1.0, 0.0, 0.0], scale = 0.5 }
[[volume.instance]]
color = [1.0, 0.5, 0.2]
shading = "lit"
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scene.toml"
    p.write_text(text)
    return p


def test_file_and_dict_give_the_same_scene(tmp_path: Path) -> None:
    import tomllib

    from_file, base = load_scene(write(tmp_path, SCENE))
    from_dict, _ = load_scene(tomllib.loads(SCENE))
    assert from_file == from_dict
    assert base == tmp_path
    assert from_file.render.width == 64 and from_file.settings.density_scale == 30.0
    assert len(from_file.volume[0].instance) == 2 and from_file.volume[0].instance[1].shading == "lit"


@pytest.mark.parametrize(
    "edit, message",
    [
        (("width = 64", "widht = 64"), r"scene\.toml:6: unknown key 'render\.widht'"),
        (("fov = 35.0", 'fov = "wide"'), r"scene\.toml:3: 'camera\.fov' must be a number"),
        (("density_scale = 30.0", "density_scale = -1.0"), r"density-scale"),
        (('shading = "lit"', 'shading = "toon"'), r"shading 'toon'"),
        (('primitive = "cube"', 'primitive = "teapot"'), r"primitive 'teapot'"),
        (("scale = 0.5", "scale = [1.0, 2.0, 1.0]"), r"non-uniform scale"),
    ],
)
def test_errors_name_file_key_and_line(tmp_path: Path, edit: tuple[str, str], message: str) -> None:
    with pytest.raises(GvInputError, match=message):
        load_scene(write(tmp_path, SCENE.replace(*edit)))


def test_overrides(tmp_path: Path) -> None:
    p = write(tmp_path, SCENE)
    scene, _ = load_scene(p, ["render.width=32", "output.png=out/x.png", "volume.0.instance.1.opacity=0.5"])
    assert scene.render.width == 32 and scene.output.png == "out/x.png"
    assert scene.volume[0].instance[1].opacity == 0.5
    with pytest.raises(GvInputError, match="unknown key 'render.colour'"):
        load_scene(p, ["render.colour=3"])
    with pytest.raises(GvInputError, match="expected key=value"):
        load_scene(p, ["render.width"])
    with pytest.raises(GvInputError, match="no element 5"):
        load_scene(p, ["volume.5.file=x"])
    for key in ("frames", "max_frames"):  # refused when read, not after the triangles are drawn
        with pytest.raises(GvInputError, match=f"{key} must be >= 1, not 0"):
            load_scene(p, [f"render.{key}=0"])


def test_uniform_scale_as_three_equal_numbers() -> None:
    t = Transform(scale=(2.0, 2.0, 2.0), rotate=(0.0, 90.0, 0.0), translate=(1.0, 2.0, 3.0))
    m = t.matrix()
    np.testing.assert_allclose(m @ [1.0, 0.0, 0.0, 1.0], [1.0, 2.0, 1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m[:3, :3]), 8.0)


def test_missing_scene_file() -> None:
    with pytest.raises(GvInputError, match="no such scene file"):
        load_scene("/nonexistent/scene.toml")


COMPOSITE = Path(__file__).resolve().parents[1] / "samples" / "composite_scene.toml"
SECOND_VOLUME = '[[volume]]\nfile = "b.gvo"\n[[volume.instance]]\nshading = "toon"\n'


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("color = [0.2, 0.4, 0.9]", 'color = [0.2, "blue", 0.9]', r"'mesh\[1\]\.color\[1\]' must be a number"),
        ('primitive = "sphere"', 'primitive = "blob"', r"mesh\[1\]: primitive 'blob'"),
        ("color = [0.3, 1.0, 0.4]", "color = [0.3, 1.0, 0.4]\nshading = 3", r"'volume\[0\]\.instance\[1\]\.shading'"),
        ("color = [0.3, 1.0, 0.4]", 'color = [0.3, 1.0, 0.4]\nshading = "toon"', "shading 'toon'"),
        ("rotate = [0.0, 45.0, 0.0]", 'rotate = [0.0, "x", 0.0]', r"instance\[1\]\.transform\.rotate\[1\]"),
        ("scale = 0.6, rotate", "scale = [0.6, 1.0, 1.0], rotate", "non-uniform scale"),
        ("[output]", SECOND_VOLUME + "[output]", r"volume\[1\]\.instance\[0\]: shading 'toon'"),
    ],
)
def test_errors_name_the_line_of_the_element(tmp_path: Path, old: str, new: str, message: str) -> None:
    # the sample sets each of these keys more than once: the line named must be the element's own,
    # the one line that the edit wrote
    text = COMPOSITE.read_text()
    assert text.count(old) == 1
    path = tmp_path / "composite_scene.toml"
    path.write_text(text.replace(old, new))
    with pytest.raises(GvInputError, match=message) as err:
        load_scene(path)
    where = str(err.value).removeprefix(f"{path}:").split(":")[0]
    assert where.isdigit(), str(err.value)
    lines = path.read_text().splitlines()
    assert lines[int(where) - 1] == [line for line in lines if line not in text.splitlines()][-1]


def test_mesh_colour_error_line_in_the_sample(tmp_path: Path) -> None:
    path = tmp_path / "composite_scene.toml"
    path.write_text(COMPOSITE.read_text().replace("color = [0.2, 0.4, 0.9]", "color = 3"))
    with pytest.raises(GvInputError, match=rf"^{path}:23: 'mesh\[1\]\.color' must be an array"):
        load_scene(path)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["render.width=abc"], r"^-D render\.width: 'render\.width' must be an integer, got 'abc'$"),
        (["render.width=64", "mesh.1.color=abc"], r"^-D mesh\.1\.color: 'mesh\[1\]\.color' must be an array"),
        (["mesh.1.primitive=blob"], r"^-D mesh\.1\.primitive: mesh\[1\]: primitive 'blob'"),
        (["volume.0.instance.1.shading=toon"], r"^-D volume\.0\.instance\.1\.shading: "),
        (["foo.bar=1"], r"^-D foo\.bar: unknown key 'foo'"),
        (["render.far=0.001"], r"^-D render\.far: 'render\.far': far plane"),
    ],
)
def test_command_line_values_are_not_blamed_on_the_file(overrides: list[str], message: str) -> None:
    with pytest.raises(GvInputError, match=message) as err:
        load_scene(COMPOSITE, overrides)
    assert "composite_scene.toml" not in str(err.value)


def test_file_errors_keep_their_line_beside_other_overrides(tmp_path: Path) -> None:
    path = tmp_path / "composite_scene.toml"
    path.write_text(COMPOSITE.read_text().replace("color = [0.2, 0.4, 0.9]", "color = 3"))
    with pytest.raises(GvInputError, match=rf"^{path}:23: 'mesh\[1\]\.color'"):
        load_scene(path, ["render.width=64", "mesh.0.color=[1.0, 1.0, 1.0]"])
