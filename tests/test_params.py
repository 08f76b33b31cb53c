"""Where a TOML key is set: line_of for full key paths, error_keys for from_dict messages."""

from __future__ import annotations

import tomllib

import pytest

from gv.params import error_keys, line_of

TEXT = '''\
title = """a string that looks like TOML:
[[part]]
size = 9"""
[defaults]
size = 1  # not the size of any part

[[part]]
name = "a"
size = 2
shape = { kind = "box", edges = [1.0, 2.0] }

[[part]]
name = "b"  # size = 7 in a comment
look.color = [0.1, 0.2, 0.3]
points = [
  { x = 1 },
  { x = 2, "y" = 3 },
]
[[part.child]]
size = 4
[[part.child]]
size = 5
[part.child.extra]
size = 6

[[other]]
[[other.child]]
size = 8
'''


@pytest.mark.parametrize(
    "key, line",
    [
        ("title", 1),
        ("defaults.size", 5),
        ("part", 7),
        ("part[0]", 7),
        ("part[0].size", 9),
        ("part[0].shape", 10),
        ("part[0].shape.edges[1]", 10),
        ("part[1].name", 13),
        ("part[1].look", 14),  # dotted keys open their tables
        ("part[1].look.color[2]", 14),
        ("part[1].points[0].x", 16),
        ("part[1].points[1].y", 17),
        ("part[1].child[0].size", 20),
        ("part[1].child[1].size", 22),
        ("part[1].child[1].extra.size", 24),
        ("other[0].child[0].size", 28),  # the counters of [[x.child]] are per element of x
    ],
)
def test_line_of_full_key_paths(key: str, line: int) -> None:
    assert tomllib.loads(TEXT)  # the text is valid TOML
    assert line_of(TEXT, key) == line


@pytest.mark.parametrize(
    "key",
    ["part[0].color", "part[2]", "part[0].child", "size", "part[1].points[2]", "other[0].child[1].size", "nothing"],
)
def test_keys_the_text_does_not_set_have_no_line(key: str) -> None:
    # the first-match rule found "size" or "child" somewhere else: a wrong line is worse than none
    assert line_of(TEXT, key) is None


@pytest.mark.parametrize(
    "message, keys",
    [
        ("f.toml: 'camera.fov' must be a number, got 'wide'", ["camera.fov"]),
        ("f.toml: unknown key 'mesh[1].colour' (known: color, file)", ["mesh[1].colour"]),
        ("f.toml: 'render.far': far plane must be > near", ["render.far"]),
        ("f.toml: mesh[1]: primitive 'blob' is not one of cube", ["mesh[1].primitive", "mesh[1]"]),
        ("f.toml: settings: density-scale -1.0: must be >= 0", ["settings.density_scale", "settings"]),
        ("f.toml: mesh[0].transform: [1, 2] is bad", ["mesh[0].transform"]),
        ("f.toml: amplitude must be finite, got inf", ["amplitude"]),
        ("f.toml: max-depth must be in 0..16", ["max_depth"]),
        ("f.toml: something else", []),
    ],
)
def test_error_keys(message: str, keys: list[str]) -> None:
    assert error_keys(message, "f.toml") == keys
