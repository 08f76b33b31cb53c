"""The stability matrix's pieces (test_stability, test_segments): near/far ratios, the finest
settings, a blob built voxel by voxel and its frames checked finite."""

from __future__ import annotations

import numpy as np

from gv.format.builder import OctreeBuilder
from gv.format.channels import BrickLayout
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from helpers.trees import DENSITY32

RATIOS = [1e-1, 1e-3, 1e-5, 1e-7]


SIGMA = 4.0


FINEST = RenderSettings(density_scale=SIGMA, opacity_cutoff=1.0, lod_bias=1e-3, step_factor=0.25)


def blob(p: np.ndarray) -> np.ndarray:
    r2 = np.sum((p - np.array([0.45, 0.55, 0.5])) ** 2, axis=-1)
    return np.exp(-r2 / 0.06) * (0.75 + 0.25 * np.sin(9.0 * p[..., 0]) * np.cos(7.0 * p[..., 1]))


def assert_finite(res) -> None:
    assert np.isfinite(res.rgba).all(), "NaN/Inf in the image"
    assert not np.isnan(res.depth).any(), "NaN in the depth"
    assert (res.depth[np.isinf(res.depth)] > 0).all(), "-inf depth"
    assert (res.rgba[..., 3] >= 0).all() and (res.rgba[..., 3] <= 1 + 1e-6).all()


def render(ctx, path, cam, w, h=None, s=FINEST, **kw):
    with Renderer(ctx, path, **kw) as r:
        res = r.render_until_converged(cam, w, h or w, s)
    assert_finite(res)
    return res


def offset_tree(path, origin: np.ndarray):
    with OctreeBuilder(path, BrickLayout(4, 1, (DENSITY32,)), origin=tuple(origin), size=1.0, codec="none") as b:
        frontier = [b.root]
        while frontier:
            nxt = []
            for node in frontier:
                b.set_brick(node, {"density": blob(b.voxel_centers(node) - origin).astype(np.float32)})
                if b.level(node) < 2:
                    nxt.extend(b.subdivide(node))
            frontier = nxt
        return b.finish({"tool": "test"})


def scaled_tree(path, scale: float):
    origin = tuple(scale * np.array([2.0, -3.0, 0.5]))
    with OctreeBuilder(path, BrickLayout(4, 1, (DENSITY32,)), origin=origin, size=scale, codec="none") as b:
        frontier = [b.root]
        while frontier:
            nxt = []
            for node in frontier:
                local = (b.voxel_centers(node) - np.asarray(origin)) / scale
                b.set_brick(node, {"density": blob(local).astype(np.float32)})
                if b.level(node) < 2:
                    nxt.extend(b.subdivide(node))
            frontier = nxt
        return b.finish({"tool": "test"}), np.asarray(origin)
