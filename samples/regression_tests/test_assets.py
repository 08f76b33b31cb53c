"""Regression image tests of your assets with gv's pytest plugin (gv.testing), as a tests folder
to copy into your project. The plugin comes with gv (pytest loads it by itself):

    pytest samples/regression_tests                 compare with references/ (PoCL, or $GV_DEVICE)
    pytest samples/regression_tests --gv-regen      rewrite references/ from the renders
    pytest samples/regression_tests --gv-report rep one HTML page of every case: rep/index.html

A failure leaves image, reference and difference under test-output/gv/<test name>/ and names
that folder. The default tolerance (gv.testing.DEFAULT_THRESHOLDS) is that of gv's own golden
tests: a pixel fails over 0.004 (8-bit sRGB, premultiplied), the test over 2 % of the pixels
or any difference over 0.012.
"""

import pytest

from gv.pipelines import RenderSettings, bake_hypertexture, orbit


@pytest.fixture(scope="module")
def torus(tmp_path_factory):
    # your assets would be .gvo files in your repository; this one is baked here, small
    path = tmp_path_factory.mktemp("assets") / "torus.gvo"
    bake_hypertexture(path, {"shape": {"kind": "torus"}}, depth=3)
    return path


def test_torus(gv_image, torus):
    settings = RenderSettings(density_scale=20.0, light=(0.4, 1.0, 0.3))
    gv_image.check_gvo(torus, orbit(3.2, 20, 35), 96, 64, settings)
