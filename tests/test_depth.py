"""Depth conventions: host float64 round trips, device float32 error bounds, special values.

Stated bounds (near/far ratios 1e-1 … 1e-7, every convention):
- host (float64) round trip eye → convention → eye: relative error ≤ 1e-15·(1 + d/n);
- device (float32) conversion of a float32 input vs the float64 conversion of the same
  input: relative error ≤ 8 ulp (8·2⁻²⁴);
- end to end through a float32 GL depth buffer: relative error ≤ 2⁻²⁴·d/n + 8·2⁻²⁴, the
  first term being the resolution of the buffer itself: δd/d = δ(1 − Z)·d·(f − n)/(f·n)
  with δ(1 − Z) ≤ 2⁻²⁵ (half an ulp of Z in [½, 1)). At n/f = 1e-7 a float32 GL buffer
  therefore resolves eye depth only to ~0.3 % at d = 10⁵·n: use reversed-Z or linear depth.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl
import pytest
from helpers.stability import RATIOS

from gv.cl.programs import build
from gv.errors import GvInputError
from gv.runtime import depth

CODES = {"gl": 0, "reversed": 1, "eye": 2, "ray": 3, "exr": 4}
ULP = 2.0**-24


def eye_depths(near: float, far: float, n: int = 2000) -> np.ndarray:
    rng = np.random.default_rng(3)
    return np.exp(rng.uniform(np.log(near), np.log(far), n))


def ray_dirs(n: int) -> np.ndarray:
    rng = np.random.default_rng(4)
    v = np.stack([rng.uniform(-0.8, 0.8, n), rng.uniform(-0.8, 0.8, n), -np.ones(n)], axis=-1)
    return v * rng.uniform(0.1, 10.0, (n, 1))  # any length: Embree's t scales with it


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize("convention", depth.CONVENTIONS)
def test_host_round_trip(convention: str, ratio: float) -> None:
    near, far = 0.5, 0.5 / ratio
    d = eye_depths(near, far)
    dirs = ray_dirs(len(d))
    value = depth.from_eye(d, convention, near=near, far=far, dirs_eye=dirs)
    back = depth.to_eye(value, convention, near=near, far=far, dirs_eye=dirs)
    rel = np.abs(back - d) / d
    assert np.all(rel <= 1e-15 * (1 + d / near) + 1e-15)


def device_convert(ctx, kernel: str, values: np.ndarray, convention: str, near: float, far: float, factor):
    prg = build(ctx, "depth.cl")
    mf = cl.mem_flags
    values = np.ascontiguousarray(values, dtype=np.float32)
    factor = np.ascontiguousarray(factor, dtype=np.float32)
    src = cl.Buffer(ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=values)
    fac = cl.Buffer(ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=factor)
    out = np.zeros_like(values)
    dst = cl.Buffer(ctx.context, mf.WRITE_ONLY, out.nbytes)
    k = cl.Kernel(prg, kernel)
    k(ctx.queue, (len(values),), None, src, dst, np.int32(CODES[convention]), np.float32(near), np.float32(far), fac)
    cl.enqueue_copy(ctx.queue, out, dst)
    return out


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize("convention", depth.CONVENTIONS)
def test_device_matches_host_within_8_ulp(ctx, convention: str, ratio: float) -> None:
    near, far = np.float32(0.5), np.float32(0.5 / ratio)
    d = eye_depths(float(near), float(far))
    dirs = ray_dirs(len(d))
    factor = depth.ray_factor(dirs).astype(np.float32)
    # float32 inputs as a depth buffer would hold them; ray distances as world distances
    value32 = depth.from_eye(d, convention, near=float(near), far=float(far), dirs_eye=dirs).astype(np.float32)
    if convention == "ray":
        device_in = (value32.astype(np.float64) * np.linalg.norm(dirs, axis=-1)).astype(np.float32)
        exact = device_in.astype(np.float64) / factor.astype(np.float64)
    else:
        device_in = value32
        exact = depth.to_eye(value32.astype(np.float64), convention, near=float(near), far=float(far), dirs_eye=dirs)
    got = device_convert(ctx, "eye_from_convention", device_in, convention, near, far, factor).astype(np.float64)
    finite = np.isfinite(exact)
    assert np.array_equal(np.isfinite(got), finite)
    rel = np.abs(got[finite] - exact[finite]) / exact[finite]
    assert rel.max() <= 8 * ULP, f"{convention} at n/f={ratio}: {rel.max() / ULP:.1f} ulp"


@pytest.mark.parametrize("ratio", RATIOS)
def test_end_to_end_through_float32_gl_buffer(ctx, ratio: float) -> None:
    near, far = 0.5, 0.5 / ratio
    d = eye_depths(near, far)
    z32 = depth.gl_from_eye(d, near, far).astype(np.float32)
    ones = np.ones_like(z32)
    got = device_convert(ctx, "eye_from_convention", z32, "gl", near, far, ones).astype(np.float64)
    ok = z32 < 1.0  # near the far plane Z rounds to exactly 1.0, the cleared value
    rel = np.abs(got[ok] - d[ok]) / d[ok]
    assert np.all(rel <= ULP * d[ok] / near + 8 * ULP)


LINEAR = ("eye", "ray", "exr")


@pytest.mark.parametrize("convention", depth.CONVENTIONS)
def test_nan_inf_and_cleared_mean_no_occluder(ctx, convention: str) -> None:
    near, far = 0.1, 100.0
    cleared = {"gl": 1.0, "reversed": 0.0}.get(convention, np.inf)
    special = np.array([np.nan, np.inf, -np.inf, cleared], dtype=np.float32)
    host = depth.to_eye(special, convention, near=near, far=far, dirs_eye=ray_dirs(4))
    assert np.all(np.isposinf(host))
    dev = device_convert(ctx, "eye_from_convention", special, convention, near, far, np.ones(4))
    assert np.all(np.isposinf(dev))
    # and "nothing there" converts back to the cleared value
    back = depth.from_eye(np.array([np.inf]), convention, near=near, far=far, dirs_eye=ray_dirs(1))
    assert back[0] == cleared


@pytest.mark.parametrize("convention", LINEAR)
def test_linear_depth_at_or_behind_the_camera_means_no_occluder(ctx, convention: str) -> None:
    """A linear buffer cleared to 0 (or holding negatives) has nothing in front of the camera."""
    values = np.array([0.0, -0.0, -1e-30, -1.0, -1e30], dtype=np.float32)
    host = depth.to_eye(values, convention, near=0.1, far=100.0, dirs_eye=ray_dirs(len(values)))
    assert np.all(np.isposinf(host))
    dev = device_convert(ctx, "eye_from_convention", values, convention, 0.1, 100.0, np.ones(len(values)))
    assert np.all(np.isposinf(dev))  # tests/test_compositing.py renders these buffers end to end


NEAR_PLANE = [("gl", 0.0, 100.0), ("reversed", 1.0, 100.0), ("reversed", 1.0, np.inf)]


@pytest.mark.parametrize("convention, value, far", NEAR_PLANE)
def test_window_depth_at_the_near_plane_is_an_occluder(ctx, convention: str, value: float, far: float) -> None:
    """gl Z = 0 and reversed-Z 1 are a surface at the near plane (d = n), not "no occluder"."""
    near = 0.25  # exact in float32
    host = depth.to_eye(np.array([value]), convention, near=near, far=far)
    assert host[0] == near
    dev = device_convert(ctx, "eye_from_convention", np.array([value]), convention, near, far, np.ones(1))
    assert abs(float(dev[0]) - near) <= 8 * ULP * near
    assert depth.from_eye(np.array([near]), convention, near=near, far=far)[0] == value


def test_reversed_z_with_infinite_far() -> None:
    near = 0.01
    d = np.array([0.01, 1.0, 1e6, 1e30])
    z = depth.from_eye(d, "reversed", near=near, far=np.inf)
    np.testing.assert_allclose(depth.to_eye(z, "reversed", near=near, far=np.inf), d, rtol=1e-15)
    with pytest.raises(GvInputError, match="infinite far"):
        depth.to_eye(z, "gl", near=near, far=np.inf)


@pytest.mark.parametrize("near, far", [(0.0, 1.0), (-1.0, 1.0), (1.0, 1.0), (2.0, 1.0), (np.nan, 1.0), (1.0, np.nan)])
def test_bad_near_far(near: float, far: float) -> None:
    with pytest.raises(GvInputError):
        depth.to_eye(np.zeros(1), "gl", near=near, far=far)


def test_unknown_convention_and_missing_parameters() -> None:
    with pytest.raises(GvInputError, match="unknown depth convention"):
        depth.to_eye(np.zeros(1), "zbuffer")
    with pytest.raises(GvInputError, match="needs near and far"):
        depth.to_eye(np.zeros(1), "gl")
    with pytest.raises(GvInputError, match="ray directions"):
        depth.to_eye(np.zeros(1), "ray")


def test_model_ray_limit_with_scaled_instance() -> None:
    """t_m = d·‖v_m‖/|v_e3| is the model-space distance to the occluder (seed §2.2–2.3)."""
    rng = np.random.default_rng(5)
    s = 3.7
    angle = 0.6
    rot = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    model = np.eye(4)
    model[:3, :3] = s * rot
    model[:3, 3] = (1.0, -2.0, -5.0)
    view = np.eye(4)  # eye = world: camera at the origin looking down −z
    inv_mv = np.linalg.inv(view @ model)
    dirs_eye = ray_dirs(50)
    d = rng.uniform(1.0, 20.0, 50)
    points_eye = dirs_eye / np.abs(dirs_eye[:, 2:3]) * d[:, None]  # eye depth d along each ray
    cam_m = (inv_mv @ np.array([0, 0, 0, 1.0]))[:3]
    pts_m = (inv_mv @ np.c_[points_eye, np.ones(50)].T).T[:, :3]
    dirs_m = (inv_mv[:3, :3] @ dirs_eye.T).T
    expect = np.linalg.norm(pts_m - cam_m, axis=-1)
    np.testing.assert_allclose(depth.model_ray_limit(d, dirs_m, dirs_eye), expect, rtol=1e-12)
