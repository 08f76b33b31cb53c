"""The depth a scene writes, in every convention, against the analytic depth of a known scene.

A uniform cube [0, 1]³ of density 0.5 at density scale σ: along a unit ray entering it at
t_in, the opacity 1 − e^(−0.5 σ (t − t_in)) reaches the depth threshold ½ at
t = t_in + ln 2 / (0.5 σ), wherever the chord is longer than that. The expected values in
each convention are written out here from their definitions (the BRIEF's OpenGL formula
z_e = D / (2Z − 1 + C), C = (f+n)/(n−f), D = 2fn/(n−f)), not through runtime/depth.py, so a
sign or a plane swapped there shows up as a wrong pixel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.trees import build_full_tree, unit_cube_chords

from gv.pipelines.scene import load_scene
from gv.pipelines.scene_render import render_scene, scene_camera
from gv.runtime.depth import CONVENTIONS

SIGMA, NEAR, FAR, W, H = 8.0, 0.5, 50.0, 32, 24
REACH = math.log(2.0) / (0.5 * SIGMA)  # from the entry to the threshold


@pytest.fixture(scope="module")
def cube(tmp_path_factory):
    folder = tmp_path_factory.mktemp("depth_known")
    build_full_tree(folder / "cube.gvo", lambda p: np.full(p.shape[:-1], 0.5), depth=1)
    return folder


def expected(convention: str, t: np.ndarray, cos_axis: np.ndarray) -> np.ndarray:
    d = t * cos_axis  # eye depth of a unit ray's distance t
    if convention == "ray":
        return t
    if convention in ("eye", "exr"):
        return d
    c, dd = (FAR + NEAR) / (NEAR - FAR), 2 * FAR * NEAR / (NEAR - FAR)
    z = (dd / d - c + 1.0) / 2.0  # z_e = D / (2Z - 1 + C), solved for Z
    return z if convention == "gl" else 1.0 - z


CLEARED = {"ray": np.inf, "eye": np.inf, "exr": np.inf, "gl": 1.0, "reversed": 0.0}


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_scene_depth_is_the_analytic_depth(ctx, cube, convention) -> None:
    scene, _ = load_scene(
        {
            "camera": {"position": [0.8, 0.7, 3.0], "target": [0.5, 0.5, 0.5], "fov": 40.0},
            "render": {"width": W, "height": H, "near": NEAR, "far": FAR, "filter": "sw"},
            "settings": {"density_scale": SIGMA, "opacity_cutoff": 1.0},
            "volume": [{"file": "cube.gvo"}],
            "output": {"image": f"{convention}.exr", "depth": convention},
        }
    )
    got = render_scene(scene, cube, device=ctx)["depth"].astype(np.float64)  # paths relative to the cube's folder
    camera = scene_camera(scene)
    o, d = camera.rays(W, H)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    t_in, t_out = unit_cube_chords(o, d)
    axis = np.subtract(scene.camera.target, scene.camera.position)
    cos_axis = d @ (axis / np.linalg.norm(axis))
    reached = t_out - t_in > REACH + 1e-3
    missed = t_out - t_in < REACH - 1e-3
    assert reached.sum() > 100 and missed.sum() > 100, "the view must hold both"
    want = expected(convention, t_in + REACH, cos_axis)
    # 1e-4 in ray distance (the slab's bound in tests/test_render_known.py), carried through
    # the convention's slope; float32 storage adds its rounding
    slope = np.abs(expected(convention, t_in + REACH + 1e-4, cos_axis) - want) / 1e-4
    tol = slope[reached] * 1e-4 + 4e-7 * np.abs(want[reached])
    err = np.abs(got[reached] - want[reached])
    assert np.all(err <= tol), f"worst {err.max():.3e} against {tol[np.argmax(err - tol)]:.3e}"
    np.testing.assert_array_equal(got[missed], CLEARED[convention])
