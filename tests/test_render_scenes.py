"""Scenes and the NumPy reference ray march shared by the render tests (and its own checks).

Every scene lives in the unit cube [0, 1]³ (origin 0, size 1) unless said otherwise, so
model units and the cube's u coordinates coincide. The reference is a brute-force march
of the densest lattice: density sampled at the voxel centres of level ``level`` (border
included), trilinear between them, fine midpoint steps, exact exponential per step.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.trees import dense_lattice, reference_march, trilinear

from gv.runtime.camera import Camera

# -- checks of the reference itself -------------------------------------------------------------


def test_trilinear_reproduces_a_linear_field() -> None:
    lin = lambda p: 0.2 + 0.3 * p[..., 0] - 0.1 * p[..., 1] + 0.4 * p[..., 2]  # noqa: E731
    grid = dense_lattice(lin, 1, 4)
    pts = np.random.default_rng(1).random((1000, 3))
    assert np.abs(trilinear(grid, pts) - lin(pts)).max() < 1e-12


def test_reference_march_matches_beer_lambert() -> None:
    grid = dense_lattice(lambda p: np.full(p.shape[:-1], 0.5), 0, 4)
    cam = Camera((0.5, 0.5, 3.0), (0.5, 0.5, 0.0), ortho_height=0.5)
    alpha = reference_march(cam, 4, 4, grid, sigma=2.0, dt=0.01)
    assert alpha == pytest.approx(1 - np.exp(-1.0), abs=1e-12)
