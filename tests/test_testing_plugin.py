"""gv.testing, the pytest plugin: a user's three-line test in a folder of its own, run by pytest
with the plugin as installed (entry point ``pytest11``); references regenerated, a failure's
files and message, the scene path; and the determinism the plugin's docstring promises."""

from __future__ import annotations

import time
from importlib.metadata import entry_points
from pathlib import Path

import embreex.rtcore  # noqa: F401
import manifold3d  # noqa: F401
import numpy as np
import pytest

from gv.pipelines import Pipeline, RenderSettings, orbit
from gv.runtime.image_io import read_image
from gv.testing import DEFAULT_THRESHOLDS, EXACT, check_image
from gv.tools.sample import bake_sphere

pytest_plugins = ["pytester"]
# The extension modules above are imported here, once: pytester's in-process runs drop the
# modules they imported when they end, and these cannot be imported a second time.

USER_TEST = """
from gv.pipelines import RenderSettings, orbit

def test_sphere(gv_image):
    gv_image.check_gvo("assets/sphere.gvo", orbit(3.0, 30, 20), 48, 40, RenderSettings(density_scale=20.0))
"""

SCENE = """
[camera]
position = [0.0, 1.0, 4.0]
target = [0.0, 0.0, 0.0]
[render]
width = 48
height = 36
[settings]
density_scale = 20.0
[[mesh]]
primitive = "cube"
size = [4.0, 0.1, 4.0]
color = [0.6, 0.6, 0.6]
transform = { translate = [0.0, -0.9, 0.0] }
[[volume]]
file = "sphere.gvo"
[[volume.instance]]
color = [1.0, 0.5, 0.2]
shading = "lit"
[output]
image = "never/written.exr"
png = "never/written.png"
"""


@pytest.fixture(scope="module")
def sphere(tmp_path_factory) -> Path:
    return bake_sphere(tmp_path_factory.mktemp("assets") / "sphere.gvo", depth=2)


def user_project(pytester: pytest.Pytester, sphere: Path) -> Path:
    (pytester.path / "assets").mkdir()
    (pytester.path / "assets" / "sphere.gvo").write_bytes(sphere.read_bytes())
    pytester.makepyfile(test_asset=USER_TEST)
    return pytester.path / "references" / "test_sphere.png"


def paint_square(png: Path) -> None:
    """Paint 100 of the 1,920 pixels (5.2 %) opaque white, the rest of the PNG's bytes as they were."""
    import OpenImageIO as oiio

    pixels = np.rint(read_image(png)[0] * 255).astype(np.uint8)
    pixels[10:20, 10:20] = 255
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 4, "uint8")
    spec.attribute("oiio:UnassociatedAlpha", 1)
    out = oiio.ImageOutput.create(str(png))
    assert out.open(str(png), spec) and out.write_image(pixels) and out.close()


def test_the_plugin_is_registered_for_pytest() -> None:
    assert [e.value for e in entry_points(group="pytest11") if e.name == "gv"] == ["gv.testing"]


def test_a_users_test_regenerates_passes_and_fails_with_its_files(pytester, sphere) -> None:
    reference = user_project(pytester, sphere)
    pytester.runpytest_inprocess("-p", "no:cacheprovider").assert_outcomes(failed=1)  # no reference yet
    pytester.runpytest_inprocess("--gv-regen").assert_outcomes(passed=1)
    assert reference.is_file()
    written = reference.read_bytes()
    pytester.runpytest_inprocess("--gv-report", "passed").assert_outcomes(passed=1)
    assert reference.read_bytes() == written  # compared, not rewritten
    page = (pytester.path / "passed" / "index.html").read_text()
    assert page.count('<section class="case"') == 1 and "test_sphere" in page and 'class="PASS"' in page
    assert not (pytester.path / "test-output").exists()

    paint_square(reference)
    result = pytester.runpytest_inprocess("--gv-report", "failed")
    result.assert_outcomes(failed=1)
    assert 'class="FAILURE"' in (pytester.path / "failed" / "index.html").read_text()
    out = pytester.path / "test-output" / "gv" / "test_sphere"
    result.stdout.fnmatch_lines([f"*test_sphere: 5.21% pixels over 0.004*difference in {out}*"])
    assert sorted(p.name for p in out.iterdir()) == ["difference.png", "image.png", "reference.png"]
    assert (out / "reference.png").read_bytes() == reference.read_bytes()
    assert (out / "image.png").read_bytes() == written  # the render is the one of the regenerated reference
    diff, _ = read_image(out / "difference.png")
    assert diff[10:20, 10:20, :3].max() == 1.0 and diff[:10, :, :3].max() == 0.0


def test_a_scene_file(pytester, sphere, monkeypatch) -> None:
    (pytester.path / "sphere.gvo").write_bytes(sphere.read_bytes())
    (pytester.path / "shot.toml").write_text(SCENE)
    pytester.makepyfile(test_shot='def test_shot(gv_image):\n    gv_image.check_scene("shot.toml", ext=".exr")\n')
    pytester.runpytest_inprocess("--gv-regen").assert_outcomes(passed=1)
    pixels, names = read_image(pytester.path / "references" / "test_shot.exr")
    assert names == ["R", "G", "B", "A", "Z"] and pixels.shape == (36, 48, 5)
    assert np.all(np.isfinite(pixels[-1, :, 4])) and np.all(pixels[-1, :, 3] > 0)  # the floor, in the bottom row
    assert not (pytester.path / "never").exists()  # the scene's own outputs are not written
    pytester.runpytest_inprocess().assert_outcomes(passed=1)
    pytester.makepyfile(
        test_shot='def test_shot(gv_image):\n    gv_image.check_scene("shot.toml", ["render.width=40"], ext=".exr")\n'
    )
    result = pytester.runpytest_inprocess("--gv-output", "failures")
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["*test_shot: different sizes: the render is 40x36*is 48x36*"])
    assert sorted(p.name for p in (pytester.path / "failures" / "test_shot").iterdir()) == [
        "image.exr",
        "reference.exr",
    ]


def test_the_sample_tests_folder_passes_on_its_references(pytester) -> None:
    folder = Path(__file__).resolve().parent.parent / "samples" / "regression_tests"
    assert (folder / "references" / "test_torus.png").is_file()
    result = pytester.runpytest_inprocess(str(folder), "-p", "no:cacheprovider", "--gv-output", str(pytester.path))
    result.assert_outcomes(passed=1)


def probe() -> np.ndarray:
    y, x = np.mgrid[0:12, 0:16].astype(np.float32)
    rgba = np.ones((12, 16, 4), np.float32)
    rgba[..., 0], rgba[..., 1], rgba[..., 2] = x / 15, y / 11, 0.5
    return rgba


def test_check_image_names_the_switch_and_keeps_nothing_on_a_pass(tmp_path) -> None:
    ref, out = tmp_path / "refs" / "probe.png", tmp_path / "out" / "probe"
    with pytest.raises(pytest.fail.Exception, match=r"probe: missing reference .*probe.png: run pytest --gv-regen"):
        check_image(probe(), ref, out, name="probe")
    check_image(probe(), ref, out, name="probe", regen=True)
    assert check_image(probe(), ref, out, name="probe").status == 0
    nudged = probe()
    nudged[0, 7:10, 0] += 0.01  # 3 pixels of 192 (1.6 %) 2 levels of 255 off, under the hard limit
    assert check_image(nudged, ref, out, name="probe").status == 0
    nudged[0, 10, 0] += 0.05  # a fourth: 2.08 %
    with pytest.raises(pytest.fail.Exception, match=r"probe: 2\.08% pixels over 0\.004"):
        check_image(nudged, ref, out, name="probe")
    assert sorted(p.name for p in out.iterdir()) == ["difference.png", "image.png", "reference.png"]
    assert DEFAULT_THRESHOLDS.hard_fail == 0.012


def test_the_same_file_settings_and_device_give_the_same_bytes(tmp_path, sphere, ctx) -> None:
    images = []
    for _ in range(2):
        with Pipeline(sphere, device=ctx) as gv:  # a fresh cache and renderer each time
            images.append(gv.render(orbit(3.0, 30, 20), 40, 32, settings=RenderSettings(density_scale=20.0)))
    first, second = images
    assert first.rgba.tobytes() == second.rgba.tobytes() and first.depth.tobytes() == second.depth.tobytes()
    assert first.save(tmp_path / "a.png").read_bytes() == second.save(tmp_path / "b.png").read_bytes()
    # an EXR's header carries no time of writing: the files too are the same bytes
    a = first.save(tmp_path / "a.exr").read_bytes()
    time.sleep(1.1)  # a header stamped with the time of writing would differ now
    assert second.save(tmp_path / "b.exr").read_bytes() == a
    ref, out = tmp_path / "ref.exr", tmp_path / "out"
    check_image(first.rgba, ref, out, name="run", depth=first.depth, regen=True)
    assert check_image(second.rgba, ref, out, name="run", depth=second.depth, thresholds=EXACT).status == 0
    nudged = second.rgba.copy()
    nudged[16, 20, 1] += 1e-6
    with pytest.raises(pytest.fail.Exception, match="run: 0.08% pixels over 0"):
        check_image(nudged, ref, out, name="run", depth=second.depth, thresholds=EXACT)
