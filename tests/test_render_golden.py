"""Golden images: renders compared with references in tests/golden/ through gv's own pytest
plugin (gv.testing's ``gv_image`` fixture, which compares with ``gv-render compare``, built on
OpenImageIO's ImageBufAlgo.compare).

Thresholds, as OpenImageIO's own test suite states them: a pixel fails if a channel differs
by more than 0.004; the test fails if more than 2% of the pixels fail or any channel differs
by more than 0.012 (hard fail). References are 8-bit sRGB PNGs (straight alpha, as
gv.runtime.image_io writes them), compared premultiplied: the colour of a pixel whose alpha
rounds to 0 is not seen, and a density of 1e-7 more or less at a silhouette flips it between
black and the full colour. Regenerate them with ``GV_REGEN_GOLDEN=1 pytest
tests/test_render_golden.py`` (or the plugin's ``--gv-regen``); a failure writes image /
reference / difference PNGs under
``test-output/golden/<name>/``. The suite runs these after the known-answer renders
(tests/conftest.py).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.trees import build_full_tree

from gv.pipelines.compare import FAILURE, PASS, compare_files
from gv.runtime.camera import Camera, orbit
from gv.runtime.image_io import read_image, to_png_pixels, write_image
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.testing import DEFAULT_THRESHOLDS, check_image
from gv.tools.sample import bake_sphere

GOLDEN = Path(__file__).parent / "golden"
OUTPUT = Path(__file__).parent.parent / "test-output" / "golden"
FAIL, FAIL_PERCENT, HARD_FAIL = 0.004, 2.0, 0.012
REGEN_VARIABLE = "GV_REGEN_GOLDEN"
THRESHOLDS = DEFAULT_THRESHOLDS  # the plugin's default is this figure


def regenerating() -> bool:
    """Whether references are written rather than compared: ``GV_REGEN_GOLDEN=1``."""
    return os.environ.get(REGEN_VARIABLE) == "1"


def wavy(p: np.ndarray) -> np.ndarray:
    r = np.linalg.norm(p - 0.5, axis=-1)
    return np.clip((0.42 - r) * 12 + 0.3 * np.sin(14 * p[..., 0]) * np.sin(11 * p[..., 1]), 0, 1)


def scene(name: str, tmp: Path):
    if name.startswith("sphere"):
        path = bake_sphere(tmp / "sphere.gvo", depth=3)
        return path, orbit(3.0, 35.0, 25.0), RenderSettings(density_scale=20.0, light=(0.6, 0.7, 0.4))
    path = build_full_tree(tmp / "wavy.gvo", wavy, depth=2, res=8, color=True)
    cam = Camera((1.3, 0.9, 1.7), (0.5, 0.5, 0.5), fov=45)
    return path, cam, RenderSettings(density_scale=12.0, light=(-0.3, 0.8, 0.5), step_factor=0.5)


CASES = [("sphere_hw", "hw"), ("sphere_sw", "sw"), ("wavy_hw", "hw")]


def check_golden(name: str, rgba: np.ndarray, golden_dir: Path = GOLDEN, output_dir: Path = OUTPUT) -> None:
    """Compare a render (premultiplied linear float RGBA) with ``golden_dir/<name>.png``
    (gv.testing.check_image, what the ``gv_image`` fixture does).

    On failure, writes image.png, reference.png and difference.png under ``output_dir/<name>/``
    and fails the test. With ``GV_REGEN_GOLDEN=1`` the render is written as the reference.
    """
    hint = f"with {REGEN_VARIABLE}=1"
    check_image(
        rgba,
        golden_dir / f"{name}.png",
        output_dir / name,
        name=name,
        thresholds=THRESHOLDS,
        regen=regenerating(),
        regen_hint=hint,
    )


@pytest.mark.parametrize("name,filter", CASES)
def test_golden_image(ctx, tmp_path, name, filter, gv_image) -> None:
    path, cam, settings = scene(name, tmp_path)
    with Renderer(ctx, path, filter=filter) as r:
        res = r.render_until_converged(cam, 64, 64, settings)
    assert res.stats.converged
    gv_image.regen = gv_image.regen or regenerating()
    gv_image.output = OUTPUT
    gv_image.check(res.rgba, name=name, references=GOLDEN, thresholds=THRESHOLDS)


def test_the_thresholds_are_those_stated() -> None:
    assert (THRESHOLDS.fail, THRESHOLDS.fail_percent, THRESHOLDS.hard_fail) == (FAIL, FAIL_PERCENT, HARD_FAIL)


def write_straight(path: Path, pixels: np.ndarray) -> Path:
    """8-bit straight-alpha RGBA as a PNG holds it, written as is."""
    import OpenImageIO as oiio

    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 4, "uint8")
    spec.attribute("oiio:UnassociatedAlpha", 1)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(np.ascontiguousarray(pixels)) and out.close()
    return path


def test_compare_detects_a_change(tmp_path) -> None:
    """The comparison itself: a one-level change passes, a visible one fails, a colour under
    alpha 0 is not seen."""
    base = np.full((10, 10, 4), 100, dtype=np.uint8)
    base[..., 3] = 255
    ref = write_straight(tmp_path / "base.png", base)

    def figures(pixels: np.ndarray, reference: Path = ref) -> tuple[int, float, float]:
        result = compare_files(write_straight(tmp_path / "img.png", pixels), reference, THRESHOLDS)
        colour = result.group("colour").figures
        return result.status, 100.0 * colour.failed / result.pixels, colour.max_error

    bumped = base.copy()
    bumped[..., :3] += 1
    assert figures(bumped) == (PASS, 0.0, pytest.approx(1 / 255))
    changed = base.copy()
    changed[:2, :2, :3] += 5  # 4% of the pixels off by 5/255
    status, percent, max_err = figures(changed)
    assert status == FAILURE and percent == pytest.approx(4.0) and max_err > FAIL
    unseen = base.copy()
    unseen[0, 0] = (255, 0, 0, 0)  # a colour under alpha 0
    clear = base.copy()
    clear[0, 0] = 0
    assert figures(unseen, write_straight(tmp_path / "clear.png", clear)) == (PASS, 0.0, 0.0)


def probe_frame() -> np.ndarray:
    """A 16×12 opaque colour ramp (premultiplied linear RGBA)."""
    y, x = np.mgrid[0:12, 0:16].astype(np.float32)
    rgba = np.ones((12, 16, 4), np.float32)
    rgba[..., 0], rgba[..., 1], rgba[..., 2] = x / 15, y / 11, 0.5
    return rgba


def test_a_failing_render_writes_image_reference_and_difference(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv(REGEN_VARIABLE, raising=False)
    golden_dir, output_dir = tmp_path / "golden", tmp_path / "output"
    golden_dir.mkdir()
    reference = probe_frame()
    write_image(golden_dir / "probe.png", reference)
    check_golden("probe", reference, golden_dir, output_dir)  # the same render passes, writes nothing
    assert not output_dir.exists()

    changed = reference.copy()
    changed[2:6, 3:7, :3] = (1.0, 0.0, 1.0)  # 16 of 192 pixels
    with pytest.raises(pytest.fail.Exception, match=r"probe: 8\.33% pixels"):
        check_golden("probe", changed, golden_dir, output_dir)
    out = output_dir / "probe"
    assert sorted(p.name for p in out.iterdir()) == ["difference.png", "image.png", "reference.png"]
    image, _ = read_image(out / "image.png")
    np.testing.assert_array_equal(np.rint(image * 255).astype(np.uint8), to_png_pixels(changed))
    assert (out / "reference.png").read_bytes() == (golden_dir / "probe.png").read_bytes()
    diff, _ = read_image(out / "difference.png")
    differs = np.zeros((12, 16), bool)
    differs[2:6, 3:7] = True
    assert np.all(diff[differs][:, :3].max(axis=-1) > 0) and np.all(diff[~differs][:, :3] == 0)
    assert np.all(diff[..., 3] == 1)


def test_a_missing_reference_fails_and_names_the_switch(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv(REGEN_VARIABLE, raising=False)
    with pytest.raises(pytest.fail.Exception, match=f"missing .*probe.png: run with {REGEN_VARIABLE}=1"):
        check_golden("probe", probe_frame(), tmp_path / "golden", tmp_path / "output")
    assert not (tmp_path / "output").exists()


def test_the_regenerate_switch_writes_the_reference(tmp_path, monkeypatch) -> None:
    golden_dir, output_dir = tmp_path / "golden", tmp_path / "output"
    golden_dir.mkdir()
    write_image(golden_dir / "probe.png", probe_frame())
    changed = probe_frame()
    changed[..., :3] *= 0.25
    monkeypatch.setenv(REGEN_VARIABLE, "1")
    check_golden("probe", changed, golden_dir, output_dir)
    check_golden("fresh", changed, golden_dir / "new", output_dir)  # makes the folder
    assert not output_dir.exists()
    for path in (golden_dir / "probe.png", golden_dir / "new" / "fresh.png"):
        written, _ = read_image(path)
        np.testing.assert_array_equal(np.rint(written * 255).astype(np.uint8), to_png_pixels(changed))
    monkeypatch.delenv(REGEN_VARIABLE)
    check_golden("probe", changed, golden_dir, output_dir)  # the new reference holds


def collected_files(*args: str, cwd: Path) -> list[str]:
    """The test files of ``pytest --collect-only`` in run order, each once."""
    cmd = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", *args]
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    ids = [line for line in proc.stdout.splitlines() if "::" in line]
    return list(dict.fromkeys(Path(i.split("::")[0]).name for i in ids))


def test_golden_images_run_after_known_answer_renders() -> None:
    root = Path(__file__).resolve().parent.parent
    order = collected_files(cwd=root)
    assert order[0] == "test_device.py"
    assert order.index("test_render_known.py") < order.index("test_render_golden.py")
    first = order[: order.index("test_render_golden.py") + 1]
    assert all(f == "test_device.py" or f.startswith("test_format_") for f in first[:-3])
    assert first[-3:] == ["test_packaging.py", "test_render_known.py", "test_render_golden.py"]
    assert order[-2:] == ["test_mesh_bake.py", "test_samples.py"]  # the slowest files


def test_run_order_puts_unlisted_files_between_and_slow_tests_last(tmp_path) -> None:
    shutil.copy2(Path(__file__).with_name("conftest.py"), tmp_path / "conftest.py")
    shutil.copytree(Path(__file__).with_name("helpers"), tmp_path / "helpers")  # the conftest's fixtures
    (tmp_path / "pytest.ini").write_text("[pytest]\naddopts = --strict-markers\nmarkers = slow: slow\n")
    files = {
        "test_aaa.py": "def test_a(): pass\n",
        "test_device.py": "def test_d(): pass\n",
        "test_format_x.py": "def test_f(): pass\n",
        "test_render_golden.py": "def test_g(): pass\n",
        "test_render_known.py": "def test_k(): pass\n",
        "test_samples.py": "def test_p(): pass\n",
        "test_slow.py": "import pytest\n\n@pytest.mark.slow\ndef test_s(): pass\n",
        "test_zzz.py": "def test_z(): pass\n",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    assert collected_files(cwd=tmp_path) == [
        "test_device.py",
        "test_format_x.py",
        "test_render_known.py",
        "test_render_golden.py",
        "test_aaa.py",
        "test_zzz.py",
        "test_samples.py",
        "test_slow.py",
    ]
