"""Outputs are checked before any work and written atomically: a bad output path is refused
with one line and exit 2 before the device is touched, and a failed write leaves an earlier
file byte-identical with no temporary file beside it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers.cli import NO_DEVICE, files, one_line_exit_2, run_cli

from gv.errors import GvError, GvInputError
from gv.pipelines import Pipeline, orbit
from gv.pipelines.cli_tradeoff import write_outputs
from gv.pipelines.io_slots import Slot
from gv.pipelines.storage import ExrFile
from gv.runtime.image_io import read_image, write_image
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.tools.sample import bake_sphere


@pytest.fixture(scope="module")
def sphere(tmp_path_factory) -> Path:
    return bake_sphere(tmp_path_factory.mktemp("safety") / "s.gvo", depth=2)


# -- image writes -------------------------------------------------------------------------


def test_failed_image_write_leaves_the_earlier_image_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "frame.exr"
    write_image(target, np.full((4, 6, 4), 0.5, np.float32), np.ones((4, 6), np.float32))
    before = files(tmp_path)
    three_channels = np.zeros((4, 6, 3), np.float32)  # OpenImageIO refuses it mid-write: 4 were declared
    with pytest.raises(GvError, match=r"cannot write .*frame\.exr: .*wrong size"):
        write_image(target, three_channels)
    assert files(tmp_path) == before
    pixels, names = read_image(target)
    assert names == ["R", "G", "B", "A", "Z"] and np.all(pixels[..., 3] == 0.5)


def test_image_write_replaces_and_keeps_the_usual_permissions(tmp_path: Path) -> None:
    target = tmp_path / "frame.png"
    target.write_bytes(b"an earlier image")
    write_image(target, np.ones((3, 5, 4), np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frame.png"]
    assert read_image(target)[0].shape == (3, 5, 4)
    assert target.stat().st_mode & 0o077 != 0  # not the temporary file's private 0600


def test_image_into_a_missing_folder_says_so(tmp_path: Path) -> None:
    with pytest.raises(GvInputError, match="output folder .*nodir does not exist"):
        write_image(tmp_path / "nodir" / "x.png", np.zeros((2, 2, 4), np.float32))


# -- gv-render ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "output, message",
    [("nodir/x.png", "output folder nodir does not exist"), ("taken.png", "taken.png is a folder")],
)
def test_render_refuses_an_unwritable_output_before_the_device(sphere, tmp_path, output, message) -> None:
    (tmp_path / "taken.png").mkdir()
    res = run_cli("gv.pipelines.cli_render", str(sphere), "-o", output, *NO_DEVICE, cwd=tmp_path)
    one_line_exit_2(res, f"-o {output}", message)


@pytest.mark.parametrize("count", ["0", "-3"])
def test_render_refuses_max_frames_below_one(sphere, tmp_path, count) -> None:
    out = tmp_path / "x.png"
    res = run_cli("gv.pipelines.cli_render", str(sphere), "-o", str(out), "--max-frames", count, *NO_DEVICE)
    one_line_exit_2(res, f"--max-frames {count}: must be at least 1")
    assert not out.exists()


def test_renderer_refuses_max_frames_below_one_before_a_frame(ctx, sphere) -> None:
    with Renderer(ctx, sphere) as r:
        with pytest.raises(GvInputError, match="max_frames 0: must be at least 1"):
            r.render_until_converged(orbit(3.0), 8, 8, RenderSettings(), max_frames=0)
        assert r.frame == 0


@pytest.mark.parametrize("kwargs", [{"frames": 0}, {"frames": -1}, {"max_frames": 0}])
def test_pipeline_refuses_frame_counts_below_one_before_writing(ctx, sphere, tmp_path, kwargs) -> None:
    out = tmp_path / "o.exr"
    out.write_bytes(b"an earlier render")
    with Pipeline.open(sphere, device=ctx) as gv:
        gv.set_io(Slot.O_COLOR, ExrFile(out))
        with pytest.raises(GvInputError, match="must be at least 1"):
            gv.render(orbit(3.0), 8, 8, **kwargs)
        assert gv.renderer.frame == 0
    assert out.read_bytes() == b"an earlier render"


# -- gv-bake hypertexture -----------------------------------------------------------------


def test_bake_refuses_a_json_report_in_a_missing_folder_before_baking(tmp_path: Path) -> None:
    gvo = tmp_path / "h.gvo"
    res = run_cli(
        "gv.pipelines.cli_bake",
        "hypertexture",
        "-o",
        str(gvo),
        "--max-depth",
        "1",
        "--json",
        "nodir/s.json",
        *NO_DEVICE,
    )
    one_line_exit_2(res, "--json nodir/s.json: output folder nodir does not exist")
    assert not gvo.exists()


def test_bake_replaces_its_json_report(tmp_path: Path) -> None:
    report = tmp_path / "s.json"
    report.write_text("an earlier report")
    res = run_cli(
        "gv.pipelines.cli_bake",
        "hypertexture",
        "-o",
        str(tmp_path / "h.gvo"),
        "--max-depth",
        "1",
        "--json",
        str(report),
        "-q",
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(report.read_text())["bricks"] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.gvo", "s.json"]


# -- gv-render tradeoff -------------------------------------------------------------------


def test_tradeoff_outputs_are_replaced_together_or_not_at_all(tmp_path: Path) -> None:
    names = ("tradeoff.json", "tradeoff.csv", "tradeoff.png")
    for name in names:
        (tmp_path / name).write_bytes(f"earlier {name}".encode())
    before = files(tmp_path)
    # the JSON and CSV can be written, the plot cannot: a grid row without its error
    row = {"scene": "torus", "group": "grid", "step_factor": 1.0, "seconds": 0.1}
    with pytest.raises(KeyError):
        write_outputs({"rows": [row], "presets": {}}, tmp_path)
    assert files(tmp_path) == before


def test_tradeoff_refuses_an_output_folder_in_the_way_before_the_sweep(tmp_path: Path) -> None:
    cfg = tmp_path / "sweep.toml"
    cfg.write_text("[sweep]\nwidth = 8\nheight = 8\n[scenes.torus]\nmax_depth = 2\n")
    (tmp_path / "taken").write_text("a file")
    res = run_cli("gv.pipelines.cli_render", "tradeoff", str(cfg), "--out", str(tmp_path / "taken" / "out"), *NO_DEVICE)
    one_line_exit_2(res, "taken is not a folder")


# -- gv-render scene.toml -----------------------------------------------------------------

SCENE = """\
[render]
width = 16
height = 12

[[volume]]
file = "v.gvo"

[output]
image = "out/s.exr"
png = "out/s.png"
"""


@pytest.mark.parametrize(
    "override, message",
    [
        ("output.image=out/s.tiff", "'output.image' out/s.tiff: the output must end in one of"),
        ("output.png=blocker/s.png", "'output.png' blocker/s.png: "),
    ],
)
def test_scene_refuses_unwritable_outputs_before_rendering(sphere, tmp_path, override, message) -> None:
    (tmp_path / "v.gvo").write_bytes(sphere.read_bytes())
    (tmp_path / "scene.toml").write_text(SCENE)
    (tmp_path / "blocker").write_text("a file where a folder should be")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "s.exr").write_bytes(b"an earlier render")
    before = files(tmp_path)
    res = run_cli("gv.pipelines.cli_render", str(tmp_path / "scene.toml"), "-D", override, *NO_DEVICE)
    one_line_exit_2(res, message)
    assert res.stdout == "" and files(tmp_path) == before
