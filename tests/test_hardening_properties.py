"""Scene and parameter files: any TOML value at any key gives a clean GvInputError (exit code
2 on the command line) or a valid result, never another exception.

Every key is found by walking the dataclasses the files are read into, so a key added later
is tried too; a value is anything TOML can write (numbers at their extremes, NaN and
infinities, strings, booleans, dates, arrays, tables).
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import typing
from pathlib import Path

import pytest
from helpers.cli import NO_DEVICE, one_line_exit_2, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gv.errors import GvInputError
from gv.params import from_dict
from gv.pipelines.scene import Scene, load_scene
from gv.pipelines.scene_render import output_images, scene_camera
from gv.runtime.renderer import MAX_SIDE
from gv.tools.hypertexture import HypertextureParams

Key = tuple[str | int, ...]

SCALARS = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.sampled_from([0, -1, 1, 2**31, 2**63 - 1, -(2**63)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-310, 1e308, -1e308, math.inf, -math.inf, math.nan]),
    st.text(max_size=12),
    st.datetimes(min_value=datetime.datetime(1, 1, 2), max_value=datetime.datetime(9999, 12, 30)),
)
TOML_VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)


def keys(cls: type, prefix: Key = ()) -> list[tuple[Key, typing.Any]]:
    """Every key of ``cls``'s schema with its type; arrays of tables by their first element."""
    out: list[tuple[Key, typing.Any]] = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp, key = hints[f.name], (*prefix, f.name)
        out.append((key, tp))
        if dataclasses.is_dataclass(tp):
            out += keys(tp, key)  # type: ignore[arg-type]
        elif typing.get_origin(tp) is tuple:
            args = typing.get_args(tp)
            if len(args) == 2 and args[1] is Ellipsis and dataclasses.is_dataclass(args[0]):
                out += keys(args[0], (*key, 0))
    return out


EXTREMES = [0.0, -1.0, 0.5, 1e-300, 1e300, math.inf, -math.inf, math.nan]
FLOATS = st.sampled_from(EXTREMES) | st.floats(allow_nan=True, allow_infinity=True)
INTS = st.integers(min_value=-(2**63), max_value=2**63 - 1) | st.sampled_from([0, -5, 1, 2**31, 99999999999])


def typed(tp: typing.Any) -> st.SearchStrategy:
    """Values of the key's own type at its extremes (they pass the type check and reach the
    value checks), or any TOML value."""
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if tp is bool:
        return st.booleans()
    if tp is int:
        return INTS
    if tp is float:
        return FLOATS | INTS
    if tp is str:
        return st.text(max_size=12) | st.sampled_from(["", ".", "..", "/", "../x.exr", "/tmp/x.png", "x.exr"])
    if typing.get_origin(tp) is tuple and args and args[0] in (float, int):
        fixed = len(args) if Ellipsis not in args else 1  # Vec3: three numbers, one of them extreme
        return st.lists(FLOATS, min_size=fixed, max_size=fixed) | st.lists(FLOATS | INTS, max_size=4)
    if args and len(args) < len(typing.get_args(tp)):  # X | None
        return st.one_of(*(typed(a) for a in args))
    if len(args) > 1 and typing.get_origin(tp) is not tuple:
        return st.one_of(*(typed(a) for a in args))
    return TOML_VALUES


def key_and_value(schema: list[tuple[Key, typing.Any]]) -> st.SearchStrategy:
    return st.sampled_from(schema).flatmap(lambda kt: st.tuples(st.just(kt[0]), st.one_of(typed(kt[1]), TOML_VALUES)))


def with_value(base: dict, key: Key, value: object) -> dict:
    """A deep copy of ``base`` with ``key`` set to ``value`` (tables made on the way)."""
    data: typing.Any = _copy(base)
    node = data
    for part in key[:-1]:
        if isinstance(part, int):
            node = node[part]
        else:
            nxt = node.get(part)
            if not isinstance(nxt, (dict, list)):
                nxt = node[part] = {}
            node = nxt
    node[key[-1]] = value
    return data


def _copy(value: typing.Any) -> typing.Any:
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


BASE_SCENE = {
    "render": {"width": 8, "height": 8},
    "mesh": [{"primitive": "cube"}],
    "volume": [{"file": "v.gvo", "instance": [{}]}],
}
SCENE_KEYS = keys(Scene)
SCENE_KEY_NAMES = [key for key, _ in SCENE_KEYS]


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("scenes")


def test_the_schema_walk_finds_nested_keys() -> None:
    assert ("render", "width") in SCENE_KEY_NAMES and ("mesh", 0, "color") in SCENE_KEY_NAMES
    assert ("volume", 0, "instance", 0, "transform", "scale") in SCENE_KEY_NAMES
    assert ("settings", "density_scale") in SCENE_KEY_NAMES


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key_value=key_and_value(SCENE_KEYS))
def test_any_value_of_any_scene_key_is_refused_or_valid(folder: Path, key_value: tuple[Key, object]) -> None:
    key, value = key_value
    try:
        scene, _ = load_scene(with_value(BASE_SCENE, key, value))
        camera = scene_camera(scene)
        images = output_images(scene, folder)
    except GvInputError as exc:
        assert str(exc).strip() and "\n" not in str(exc).strip()
        return
    r = scene.render
    assert 1 <= r.width <= MAX_SIDE and 1 <= r.height <= MAX_SIDE and math.isfinite(r.cache_mb)
    assert all(math.isfinite(c) for m in scene.mesh for c in m.color)
    assert all(math.isfinite(v) for v in (*camera.position, camera.fov))
    assert all(p.resolve().is_relative_to(folder.resolve()) for p, _ in images)


HYPERTEXTURE_KEYS = keys(HypertextureParams)


@settings(max_examples=300, deadline=None)
@given(key_value=key_and_value(HYPERTEXTURE_KEYS))
def test_any_value_of_any_hypertexture_key_is_refused_or_valid(key_value: tuple[Key, object]) -> None:
    key, value = key_value
    try:
        params = from_dict(HypertextureParams, with_value({}, key, value))
    except GvInputError as exc:
        assert str(exc).strip()
        return
    assert math.isfinite(params.amplitude) and params.frequency > 0 and params.brick in (8, 16)


@pytest.mark.parametrize(
    "override, words",
    [
        ("render.width=-5", "image size -5x"),
        ("render.width=99999999999", "image size 99999999999x"),
        ("mesh.0.color=[inf, 0.5, 0.5]", "color must be finite"),
    ],
)
def test_scene_extremes_exit_2_in_one_line(folder: Path, override: str, words: str) -> None:
    scene = folder / "extreme.toml"
    scene.write_text('[[mesh]]\nprimitive = "cube"\n[output]\nimage = "out/x.exr"\n')
    one_line_exit_2(run_cli("gv.pipelines.cli_render", str(scene), "-D", override, *NO_DEVICE), words)
