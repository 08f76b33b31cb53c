"""Model only what a scene needs: what the bake skipped (against a dense bake of the same
depth, counted on the device), and what a view made the runtime read (a distant view of a
deep object reads only coarse levels and a small part of the file)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gv.runtime.camera import orbit
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.runtime.view_report import view_report
from gv.tools.bake_report import bake_report, dense_voxels
from gv.tools.hypertexture import HypertextureBaker, HypertextureParams, bake

DEPTH = 4


@pytest.fixture(scope="module")
def torus(ctx, tmp_path_factory):
    p = HypertextureParams(max_depth=DEPTH)
    path = tmp_path_factory.mktemp("mon") / "torus.gvo"
    return p, path, bake(ctx, p, path)


def test_bake_report_adds_up_and_skips_most_work(torus) -> None:
    p, _, summary = torus
    r = bake_report(summary, p)
    t = r["total"]
    skipped = t["skipped_nodes"] + t["skipped_nyquist"] + t["skipped_early_termination"]
    assert t["evaluated"] + skipped == t["dense_octaves"] == sum(dense_voxels(8, DEPTH)) * p.noise.octaves
    f = t["fractions_of_dense_octaves"]
    assert f["skipped_nodes"] > 0.5  # the torus's void and core are most of the cube
    assert f["skipped_nyquist"] > 0 and f["skipped_early_termination"] > 0
    assert r["levels"][0]["skipped_voxels"] == 0  # the root is always computed


def test_dense_bake_on_the_device_evaluates_what_the_report_assumes(ctx) -> None:
    """A dense bake of depth 2 with every octave and no early termination, run on the device,
    evaluates exactly the dense count of the report; the level's own octaves, what it
    counts as the Nyquist share."""
    noise = dataclasses.replace(HypertextureParams().noise, check_outside=False, check_inside=False)
    p = HypertextureParams(max_depth=2, noise=noise)
    baker = HypertextureBaker(ctx, p)
    for level, dense in enumerate(dense_voxels(p.brick, 2)):
        n = 1 << level
        coords = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
        _, evaluated, _ = baker.shell_coords(level, coords, weights=p.noise.weights())
        assert evaluated == dense * p.noise.octaves
        _, limited, plain = baker.shell_coords(level, coords)
        assert limited == plain == dense * len(baker.weights(level)) < evaluated


def test_distant_view_reads_only_coarse_levels(ctx, torus) -> None:
    p, path, _ = torus
    s = RenderSettings(density_scale=10.0)
    reports = {}
    for name, distance, w in (("near", 2.5, 64), ("far", 12.0, 32)):
        with Renderer(ctx, path) as r:
            cam = orbit(distance, 30, 35)
            res = r.render_until_converged(cam, w, w, s)
            assert res.stats.converged
            reports[name] = view_report(r, res.history)
            size, res_b = r.gvo.size, r.gvo.layout.brick_res
    far, near = reports["far"], reports["near"]
    # the finest level the cone can ask for at the object's nearest point
    diam = (12.0 - size * math.sqrt(3) / 2) * 2 * math.tan(math.radians(20.0)) / 32
    finest = math.ceil(math.log2(size / (res_b * s.lod_bias * diam)))
    assert far["deepest_level_resident"] <= finest < DEPTH
    assert near["deepest_level_resident"] == DEPTH
    assert far["bytes_read"] < 0.02 * far["file_bytes"] and far["bricks_resident"] < 0.02 * far["bricks_in_file"]
    assert far["bytes_read"] < 0.1 * near["bytes_read"]
