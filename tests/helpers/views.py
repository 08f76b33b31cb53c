"""Scenes, cameras and frames the renderer's tests share: a smooth blob and a slab built voxel by
voxel (test_subsample's), the sample sphere and grids of instances of it (test_instances')."""

from __future__ import annotations

import numpy as np
import pytest

from gv.runtime.camera import Camera
from gv.runtime.instances import Instance
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.tools.sample import bake_sphere
from helpers.trees import build_full_tree


def blob(p: np.ndarray) -> np.ndarray:
    r2 = np.sum((p - np.array([0.45, 0.55, 0.5])) ** 2, axis=-1)
    return np.where(r2 < 0.12, np.exp(-r2 / 0.06) * (0.8 + 0.2 * np.sin(9.0 * p[..., 0])), 0.0)


@pytest.fixture(scope="module")
def blob_file(tmp_path_factory):
    return build_full_tree(tmp_path_factory.mktemp("sub") / "blob.gvo", blob, depth=2, res=4)


@pytest.fixture(scope="module")
def slab_file(tmp_path_factory):
    return build_full_tree(tmp_path_factory.mktemp("slab") / "slab.gvo", lambda p: np.full(p.shape[:-1], 0.5), depth=1)


CAM = Camera((1.6, 1.1, 1.9), (0.5, 0.5, 0.5), fov=45)


BASE = {"density_scale": 6.0, "step_factor": 0.5}


def frame(r: Renderer, cam: Camera, w: int, h: int, s: RenderSettings, **kw):
    r.render_until_converged(cam, w, h, s, **kw)
    return r.render(cam, w, h, s, **kw)


SETTINGS = RenderSettings(density_scale=6.0, step_factor=0.25, opacity_cutoff=1.0)


def matrix(translate=(0.0, 0.0, 0.0), scale=1.0, angle=0.0) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    m[:3, :3] = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) * scale
    m[:3, 3] = translate
    return m


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    return bake_sphere(tmp_path_factory.mktemp("inst") / "s.gvo", depth=3, radius=0.7, shell=0.3)


def grid(n: int, spacing: float) -> list[Instance]:
    """n³ rotated instances; their boxes overlap (a rotated cube of edge 0.9 reaches 0.64 from
    its centre, beyond half the spacing), and so do the BVH's sibling boxes."""
    offsets = (np.arange(n) - (n - 1) / 2) * spacing
    out = []
    for k, (x, y, z) in enumerate(np.array(np.meshgrid(offsets, offsets, offsets)).reshape(3, -1).T):
        out.append(Instance(matrix((x, y, z), 0.45 * spacing, 0.3 * k), color=(1.0, 0.5 + 0.02 * k, 0.3)))
    return out
