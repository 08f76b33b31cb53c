"""Known answer for the blend between two levels (quadrilinear sampling, seed §1.2).

A pyramid written by hand: every node of level L is a brick holding the constant c_L, so
trilinear filtering inside a brick returns c_L exactly and the only thing a sample can
show is how two levels are mixed. At a continuous level of detail lf (the cone's, which
the --pixel trace records per sample) the renderer blends the bricks of levels
la = floor(lf) and la + 1 with weight frac = lf - la on the finer one: the sample must be
c_la + frac (c_la+1 - c_la). The constants go up and down from level to level, so taking
the weight on the wrong level, or one level off, gives another value at every fractional
lf. A linear field could not show this: it is exact at every level.
"""

from __future__ import annotations

import numpy as np
import pytest

from gv.format.builder import OctreeBuilder
from gv.format.channels import BrickLayout, Channel
from gv.runtime.camera import Camera
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.runtime.structs import EV_SAMPLE

LEVEL_VALUE = (0.2, 1.0, 0.4, 1.4)  # c_L of levels 0..3
RES = 4
DENSITY32 = Channel("density", "f32", 1)


@pytest.fixture(scope="module")
def pyramid(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("blend") / "pyramid.gvo"
    layout = BrickLayout(RES, 1, (DENSITY32,))
    side = RES + 2
    with OctreeBuilder(path, layout, origin=(0.0, 0.0, 0.0), size=1.0, codec="none") as b:
        nodes = np.array([b.root])
        for level, value in enumerate(LEVEL_VALUE):
            b.set_bricks(nodes, {"density": np.full((len(nodes), side, side, side), value, np.float32)})
            if level + 1 < len(LEVEL_VALUE):
                nodes = b.subdivide_many(nodes).reshape(-1)
        return str(b.finish({"tool": "test"}))


def expected_sample(lf: np.ndarray) -> np.ndarray:
    c = np.asarray(LEVEL_VALUE)
    la = np.minimum(np.floor(lf).astype(int), len(c) - 1)
    lb = np.minimum(la + 1, len(c) - 1)
    return c[la] + (lf - la) * (c[lb] - c[la])


@pytest.mark.parametrize("brick_filter", ["sw", "hw"])
@pytest.mark.parametrize("lod_bias", [1.0, 2.0])
def test_samples_blend_the_two_levels_of_the_cone(ctx, pyramid, lod_bias, brick_filter) -> None:
    # a grazing view through the cube: along each ray the cone widens, lf falls through
    # several fractional values of two or three level pairs
    cam = Camera((0.5, 0.45, -0.6), (0.5, 0.55, 1.0), fov=40)
    s = RenderSettings(density_scale=0.5, opacity_cutoff=1.0, lod_bias=lod_bias)
    samples = []
    with Renderer(ctx, pyramid, cache_bricks=1024, filter=brick_filter) as r:
        r.render_until_converged(cam, 16, 16, s)
        for pixel in [(8, 8), (3, 12), (12, 3), (1, 1)]:
            trace = r.render(cam, 16, 16, s, pixel=pixel).trace
            samples.append(trace[trace["event"] == EV_SAMPLE])
    got = np.concatenate(samples)
    frac = got["lod"] - np.floor(got["lod"])
    blended = (frac > 0.05) & (frac < 0.95) & (got["lod"] < len(LEVEL_VALUE) - 1)
    # the view must exercise the blend, over more than one pair of levels
    assert blended.sum() >= 20
    assert len(np.unique(np.floor(got["lod"][blended]))) >= 2
    np.testing.assert_allclose(got["density"], expected_sample(got["lod"]), rtol=0, atol=2e-5)


def test_nearest_level_takes_one_level(ctx, pyramid) -> None:
    cam = Camera((0.5, 0.45, -0.6), (0.5, 0.55, 1.0), fov=40)
    s = RenderSettings(density_scale=0.5, opacity_cutoff=1.0, lod_bias=3.0, level_filter="nearest")
    with Renderer(ctx, pyramid, cache_bricks=1024) as r:
        r.render_until_converged(cam, 16, 16, s)
        trace = r.render(cam, 16, 16, s, pixel=(8, 8)).trace
    got = trace[trace["event"] == EV_SAMPLE]
    assert len(got) >= 5
    assert np.array_equal(got["lod"], np.round(got["lod"]))
    np.testing.assert_array_equal(got["density"], np.asarray(LEVEL_VALUE, np.float32)[got["lod"].astype(int)])
