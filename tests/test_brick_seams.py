"""No seams at brick faces, against a baseline of the same rows' own error.

The scene of tests/test_render_reference.py (a smooth blob over three levels of 4³ bricks,
the finest forced), seen face-on so that pixel columns and rows cross brick faces at known
places. The renderer and the dense reference march differ by a smooth error (about 1e-3
here, from where the march's lattice and the renderer's steps fall, the same across a
face), so the error itself says little about a face; its bend does: the difference between
a pixel's error and the mean of its neighbours two pixels away. Across the whole image
(without the cube's own outer faces) that bend was measured at about 1e-6 on PoCL with
both filters; a brick-border bug (a voxel clamp off by one, a border voxel not copied, a
half-voxel offset at a face) makes it 1e-2. The bound, 1e-4, sits between the two; NVIDIA's
hardware filter, with its 8-bit weights, gets 3e-3.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.trees import build_full_tree, dense_lattice, reference_march

from gv.runtime.camera import Camera
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings

DEPTH, RES, N, SIGMA = 2, 4, 64, 4.0
EXACT_BEND = 1e-4  # software filter anywhere, and every filter on CPUs (PoCL filters exactly)
HW_GPU_BEND = 3e-3  # hardware filtering with 8-bit weights


def blob(p: np.ndarray) -> np.ndarray:
    r2 = np.sum((p - np.array([0.45, 0.55, 0.5])) ** 2, axis=-1)
    return np.exp(-r2 / 0.06) * (0.75 + 0.25 * np.sin(9.0 * p[..., 0]) * np.cos(7.0 * p[..., 1]))


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    path = build_full_tree(tmp_path_factory.mktemp("seams") / "blob.gvo", blob, depth=DEPTH, res=RES)
    # pixel centres shifted by half a pixel: columns and rows 16, 32, 48 run in the faces x, y = k/4
    cam = Camera((0.5 + 0.5 / N, 0.5 + 0.5 / N, 3.0), (0.5 + 0.5 / N, 0.5 + 0.5 / N, 0.0), ortho_height=1.0)
    ref = reference_march(cam, N, N, dense_lattice(blob, DEPTH, RES), SIGMA, dt=1.0 / 16 / 16)
    return path, cam, ref


def bend(err: np.ndarray) -> np.ndarray:
    """|e[c] - (e[c-2] + e[c+2]) / 2| along the last axis."""
    return np.abs(err[:, 2:-2] - 0.5 * (err[:, :-4] + err[:, 4:]))


@pytest.mark.parametrize("brick_filter", ["sw", "hw"])
def test_error_does_not_bend_at_brick_faces(ctx, scene, brick_filter) -> None:
    path, cam, ref = scene
    s = RenderSettings(density_scale=SIGMA, opacity_cutoff=1.0, lod_bias=1e-3, step_factor=0.25)
    with Renderer(ctx, path, filter=brick_filter) as r:
        res = r.render_until_converged(cam, N, N, s)
    assert res.stats.converged
    err = (res.rgba[..., 3] - ref)[1:-1, 1:-1]  # row 0 and column 63 run in the cube's own faces
    assert np.abs(err).max() < 2e-2, "the renderer must agree with the reference to begin with"
    bound = HW_GPU_BEND if brick_filter == "hw" and ctx.info.kind == "gpu" else EXACT_BEND
    for axis, e in (("columns", err), ("rows", err.T)):
        b = bend(e)
        worst = np.unravel_index(np.argmax(b), b.shape)
        assert b.max() < bound, f"error bends by {b.max():.2e} across {axis} at {worst}"
