"""Renders across brick and level boundaries against the dense reference march.

A smooth field is baked over three levels of 4³ bricks (every level point-sampled from the
same field). The reference marches the finest lattice densely in NumPy. Tolerances, stated:
- finest level forced (lod_bias tiny): 2e-3 in opacity, the quadrature error of the step;
- free level of detail: 0.03, the difference between a coarse lattice and the finest.
Seams at brick faces, the border bugs peers have shipped, are tests/test_brick_seams.py's.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.trees import build_full_tree, dense_lattice, reference_march

from gv.runtime.camera import Camera
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings

DEPTH, RES = 2, 4  # 16 voxels per side at the finest level, bricks of 4


def blob(p: np.ndarray) -> np.ndarray:
    r2 = np.sum((p - np.array([0.45, 0.55, 0.5])) ** 2, axis=-1)
    return np.exp(-r2 / 0.06) * (0.75 + 0.25 * np.sin(9.0 * p[..., 0]) * np.cos(7.0 * p[..., 1]))


@pytest.fixture(scope="module")
def blob_file(tmp_path_factory):
    return build_full_tree(tmp_path_factory.mktemp("ref") / "blob.gvo", blob, depth=DEPTH, res=RES)


@pytest.fixture(scope="module")
def fine_grid():
    return dense_lattice(blob, DEPTH, RES)


SIGMA = 4.0
CAMERAS = {
    # rays along brick faces: pixel centres at x = k/16 fall exactly on voxel and brick planes
    "face_on": (Camera((0.5, 0.5, 3.0), (0.5, 0.5, 0.0), ortho_height=1.0), 32),
    "oblique": (Camera((1.6, 1.1, 1.9), (0.5, 0.5, 0.5), fov=45), 40),
}


@pytest.mark.parametrize("filter", ["hw", "sw"])
@pytest.mark.parametrize("view", sorted(CAMERAS))
def test_finest_level_matches_dense_reference(ctx, blob_file, fine_grid, filter, view) -> None:
    cam, n = CAMERAS[view]
    s = RenderSettings(density_scale=SIGMA, opacity_cutoff=1.0, lod_bias=1e-3, step_factor=0.25)
    with Renderer(ctx, blob_file, filter=filter) as r:
        res = r.render_until_converged(cam, n, n, s)
    assert res.stats.converged
    ref = reference_march(cam, n, n, fine_grid, SIGMA, dt=1.0 / 16 / 16)
    err = np.abs(res.rgba[..., 3] - ref)
    assert ref.max() > 0.5, "the scene must be substantially opaque somewhere"
    assert err.max() < 2e-3


def test_free_lod_stays_close_to_reference(ctx, blob_file, fine_grid) -> None:
    cam, n = CAMERAS["oblique"]
    s = RenderSettings(density_scale=SIGMA, opacity_cutoff=1.0, lod_bias=2.0)
    with Renderer(ctx, blob_file) as r:
        res = r.render_until_converged(cam, n, n, s)
        trace = r.render(cam, n, n, s, pixel=(n // 2, n // 2)).trace
    assert trace is not None and trace["lod"].min() < DEPTH - 0.5, "the view must use coarser levels"
    ref = reference_march(cam, n, n, fine_grid, SIGMA, dt=1.0 / 16 / 16)
    assert np.abs(res.rgba[..., 3] - ref).max() < 0.03


def test_lod_changes_smoothly_with_distance(ctx, blob_file) -> None:
    """Quadrilinear blending: moving the camera a little changes the image a little (no popping)."""
    s = RenderSettings(density_scale=SIGMA, opacity_cutoff=1.0, lod_bias=3.0)
    images = []
    with Renderer(ctx, blob_file) as r:
        for z in np.linspace(2.0, 2.6, 7):
            cam = Camera((0.5, 0.5, float(z)), (0.5, 0.5, 0.0), fov=30)
            images.append(r.render_until_converged(cam, 24, 24, s).rgba[..., 3])
    steps = [np.abs(a - b).max() for a, b in zip(images, images[1:], strict=False)]
    # a level switch without blending jumps by the coarse-vs-fine difference at once
    assert max(steps) < 2.5 * np.median(steps) + 1e-3
