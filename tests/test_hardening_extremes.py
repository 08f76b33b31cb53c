"""Inputs at the extremes: each is exit 2 with one line naming what is wrong, or a correct
result; never exit 1, a traceback, Inf in an image or a silently empty bake."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from helpers.cli import NO_DEVICE, one_line_exit_2, run_cli
from helpers.meshes import CUBE_OBJ

from gv.errors import GvoFormatError
from gv.format.reader import GvoFile
from gv.format.verify import MAX_DRAWN_EXTENT, open_checked
from gv.pipelines.scene import load_scene
from gv.pipelines.scene_render import output_depth, scene_camera
from gv.tools.mesh_io import load_mesh
from gv.tools.sample import bake_sphere


def scaled_cube(folder: Path, scale: float) -> Path:
    lines = [
        "v " + " ".join(repr(float(x) * scale) for x in line.split()[1:]) if line.startswith("v ") else line
        for line in CUBE_OBJ.splitlines()
    ]
    path = folder / f"cube_{scale:g}.obj"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_latin1_comment_loads_without_charset_guessing(tmp_path: Path) -> None:
    path = tmp_path / "latin1.obj"
    path.write_bytes(b"# caf\xe9 cr\xe8me\n" + CUBE_OBJ.encode())
    mesh = load_mesh(path)
    assert mesh.faces.shape == (12, 3) and mesh.vertices.shape == (8, 3)


def test_ply_face_colours_load_without_scipy(tmp_path: Path) -> None:
    vertices = [line.split()[1:] for line in CUBE_OBJ.splitlines() if line.startswith("v ")]
    faces = [[int(i) - 1 for i in line.split()[1:]] for line in CUBE_OBJ.splitlines() if line.startswith("f ")]
    header = [
        "ply",
        "format ascii 1.0",
        f"element vertex {len(vertices)}",
        *(f"property float {a}" for a in "xyz"),
        f"element face {len(faces)}",
        "property list uchar int vertex_indices",
        *(f"property uchar {c}" for c in ("red", "green", "blue")),
        "end_header",
    ]
    body = [" ".join(v) for v in vertices] + [f"3 {a} {b} {c} 255 0 0" for a, b, c in faces]
    path = tmp_path / "faces.ply"
    path.write_text("\n".join(header + body) + "\n")
    mesh = load_mesh(path)
    assert mesh.colour_kind == "face"
    assert mesh.face_rgba is not None and mesh.face_rgba[0, 0] == pytest.approx(1.0) and mesh.face_rgba[0, 1] == 0


@pytest.mark.parametrize(
    "mesh, words",
    [
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "3 open boundary edges"),
        ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n", "an open or flat surface has no inside"),
    ],
    ids=["one-triangle", "flat-quad"],
)
def test_open_surfaces_are_refused(tmp_path: Path, mesh: str, words: str) -> None:
    (tmp_path / "open.obj").write_text(mesh)
    out = run_cli("gv.pipelines.cli_bake", "mesh", "open.obj", "-o", "open.gvo", "--depth", "2", cwd=tmp_path)
    one_line_exit_2(out, words)
    assert "larger than 100 edges)" not in out.stderr  # the triangle's one hole has 3 edges
    assert not (tmp_path / "open.gvo").exists()


@pytest.mark.parametrize("scale, words", [(1e-30, "below OpenVDB's smallest"), (1e30, "too far to draw")])
def test_meshes_too_small_or_too_large_are_refused(tmp_path: Path, scale: float, words: str) -> None:
    path = scaled_cube(tmp_path, scale)
    out = run_cli("gv.pipelines.cli_bake", "mesh", path.name, "-o", "c.gvo", "--depth", "2", *NO_DEVICE, cwd=tmp_path)
    one_line_exit_2(out, words)
    assert not (tmp_path / "c.gvo").exists()


def test_a_file_too_large_to_draw_is_refused_for_drawing(tmp_path: Path) -> None:
    path = bake_sphere(tmp_path / "huge.gvo", depth=1, brick_res=4, scale=1e21)
    GvoFile(path).close()  # a valid file
    with pytest.raises(GvoFormatError, match="too far to draw"):
        open_checked(path)
    drawn = bake_sphere(tmp_path / "large.gvo", depth=1, brick_res=4, scale=MAX_DRAWN_EXTENT / 4)
    open_checked(drawn).close()


def test_cache_bricks_zero_names_the_value_given(tmp_path: Path) -> None:
    path = bake_sphere(tmp_path / "s.gvo", depth=1, brick_res=4)
    out = run_cli("gv.pipelines.cli_render", str(path), "--cache-bricks", "0", "--width", "8", "--height", "8")
    one_line_exit_2(out, "--cache-bricks 0 holds 0 bricks")


@pytest.mark.parametrize("near, warned", [(1e-8, True), (0.01, False)])
def test_gl_depth_warns_when_float32_cannot_hold_it(caplog, near: float, warned: bool) -> None:
    scene, _ = load_scene({"render": {"width": 4, "height": 4, "near": near, "far": 10.0}, "output": {"depth": "gl"}})
    ray = np.full((4, 4), 4.0, dtype=np.float32)
    ray[0, 0] = np.inf  # nothing there: no warning for it
    with caplog.at_level(logging.WARNING, logger="gv.pipelines"):
        depth = output_depth(scene, scene_camera(scene), ray)
    assert (depth[1, 1] == 1.0) == warned  # every surface read as the far plane
    messages = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert messages == [] if not warned else len(messages) == 1 and "cannot hold 15 pixels' depths" in messages[0]
