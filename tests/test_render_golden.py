"""Golden images: renders compared with references in tests/golden/ by OpenImageIO's compare.

Thresholds, as OpenImageIO's own test suite states them: a pixel fails if a channel differs
by more than 0.004; the test fails if more than 2% of the pixels fail or any channel differs
by more than 0.012 (hard fail). References are 8-bit sRGB PNGs (straight alpha, as
gv.runtime.image_io writes them), compared premultiplied: the colour of a pixel whose alpha
rounds to 0 is not seen, and a density of 1e-7 more or less at a silhouette flips it between
black and the full colour. Regenerate them with ``GV_REGEN_GOLDEN=1 pytest
tests/test_render_golden.py``; a failure writes image / reference / difference PNGs under
``test-output/golden/<name>/``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from test_render_scenes import build_full_tree

from gv.runtime.camera import Camera, orbit
from gv.runtime.image_io import read_image, to_png_pixels, write_image
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.tools.sample import bake_sphere

GOLDEN = Path(__file__).parent / "golden"
OUTPUT = Path(__file__).parent.parent / "test-output" / "golden"
FAIL, FAIL_PERCENT, HARD_FAIL = 0.004, 2.0, 0.012
REGEN = os.environ.get("GV_REGEN_GOLDEN") == "1"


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


def compare(image: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """(percent of failing pixels, max channel error) of premultiplied RGBA, in units of 1/255."""

    def premultiplied(pixels: np.ndarray) -> np.ndarray:
        p = pixels.astype(np.float64) / 255.0
        return np.concatenate([p[..., :3] * p[..., 3:], p[..., 3:]], axis=-1)

    err = np.abs(premultiplied(image) - premultiplied(reference))
    per_pixel = err.max(axis=-1)
    return 100.0 * float(np.mean(per_pixel > FAIL)), float(err.max())


@pytest.mark.parametrize("name,filter", CASES)
def test_golden_image(ctx, tmp_path, name, filter) -> None:
    path, cam, settings = scene(name, tmp_path)
    with Renderer(ctx, path, filter=filter) as r:
        res = r.render_until_converged(cam, 64, 64, settings)
    assert res.stats.converged
    image = to_png_pixels(res.rgba)
    golden = GOLDEN / f"{name}.png"
    if REGEN:
        GOLDEN.mkdir(exist_ok=True)
        write_image(golden, res.rgba)
    assert golden.is_file(), f"missing {golden}: run with GV_REGEN_GOLDEN=1"
    ref_pixels, names = read_image(golden)
    reference = np.rint(ref_pixels * 255).astype(np.uint8)
    assert names == ["R", "G", "B", "A"] and reference.shape == image.shape
    percent, max_err = compare(image, reference)
    if percent > FAIL_PERCENT or max_err > HARD_FAIL:
        out = OUTPUT / name
        out.mkdir(parents=True, exist_ok=True)
        write_image(out / "image.png", res.rgba)
        (out / "reference.png").write_bytes(golden.read_bytes())
        diff = np.abs(image.astype(np.float32) - reference.astype(np.float32)) / 255.0
        amplified = np.clip(diff * 20.0, 0.0, 1.0)
        amplified[..., 3] = 1.0
        write_image(out / "difference.png", amplified)
        pytest.fail(f"{name}: {percent:.2f}% pixels over {FAIL}, max error {max_err:.4f} (see {out})")


def test_compare_detects_a_change() -> None:
    """The comparison itself: a one-level change passes, a visible one fails."""
    base = np.full((10, 10, 4), 100, dtype=np.uint8)
    base[..., 3] = 255
    bumped = base.copy()
    bumped[..., :3] += 1
    assert compare(bumped, base) == (0.0, pytest.approx(1 / 255))
    changed = base.copy()
    changed[:2, :2, :3] += 5  # 4% of the pixels off by 5/255
    percent, max_err = compare(changed, base)
    assert percent == pytest.approx(4.0) and max_err > FAIL
    unseen = base.copy()
    unseen[0, 0] = (255, 0, 0, 0)  # a colour under alpha 0
    clear = base.copy()
    clear[0, 0] = 0
    assert compare(unseen, clear) == (0.0, 0.0)
