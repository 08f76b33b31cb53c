"""The reference at a sample of pixels (pipelines/reference_sample.py): the march of chosen
pixels is the whole march's at them, and the estimated errors of a frame are its exact
errors when every covered pixel is sampled, lie within their interval when half are, and
count pixels outside the cube exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gv.pipelines.reference import image_errors, march, reference_hypertexture
from gv.pipelines.reference_sample import ReferenceSample, covered_pixels, hypertexture_sample
from gv.pipelines.sweep_config import default_scenes
from gv.runtime.camera import orbit
from gv.tools.noise import FractalParams

W, H, DT = 24, 16, 0.01


@pytest.fixture(scope="module")
def torus():
    import dataclasses

    # few octaves: the reference's cost, not its detail, is what a test pays for
    return dataclasses.replace(default_scenes()["torus"], noise=FractalParams(seed=0, octaves=4, persistence=0.5))


@pytest.fixture(scope="module")
def whole(torus):
    """The truth of the estimates: the whole frame at the sample's finer step."""
    return reference_hypertexture(torus, orbit(3.0, 30, 35), W, H, density_scale=10.0, dt=DT / 2)


def perturbed(ref_rgba: np.ndarray, seed: int) -> np.ndarray:
    """A frame near the reference with errors of every size: what a renderer returns."""
    rng = np.random.default_rng(seed)
    return ref_rgba + rng.normal(0.0, 0.02, ref_rgba.shape) * (ref_rgba[..., 3:] > 0)


def test_march_of_chosen_pixels_is_the_whole_march_at_them() -> None:
    def ball(p):
        inside = np.linalg.norm(p - 0.5, axis=-1) < 0.4
        return np.where(inside, 2.0, 0.0), np.broadcast_to(np.array([0.3, 0.6, 0.9]), (len(p), 3))

    cam = orbit(2.0, 40, 20)
    full = march(cam, 20, 10, ball, (np.zeros(3), 1.0), density_scale=3.0, dt=0.01)
    chosen = np.array([3, 57, 104, 105, 199])
    part = march(cam, 20, 10, ball, (np.zeros(3), 1.0), density_scale=3.0, dt=0.01, pixels=chosen)
    assert part.rgba.shape == (5, 4) and part.depth.shape == (5,)
    assert np.abs(part.rgba - full.rgba.reshape(-1, 4)[chosen]).max() < 1e-12
    assert np.array_equal(part.depth, full.depth.reshape(-1)[chosen])


def test_every_covered_pixel_sampled_gives_the_exact_errors(torus, whole, tmp_path) -> None:
    cam = orbit(3.0, 30, 35)
    s = hypertexture_sample(torus, cam, W, H, pixels=W * H, density_scale=10.0, dt=DT, cache_dir=tmp_path)
    assert 0 < len(s.covered) < W * H  # the cube leaves some of the frame empty
    assert np.array_equal(s.pixels, s.covered)
    assert np.abs(s.rgba - whole.rgba.reshape(-1, 4)[s.pixels]).max() < 1e-12
    frame = perturbed(whole.rgba, 1)
    est, exact = s.errors(frame), image_errors(frame, whole.rgba)
    assert est["psnr"] == pytest.approx(exact["psnr"], abs=1e-9)
    assert est["psnr_low"] == est["psnr"] == est["psnr_high"]  # nothing left to estimate
    assert est["outside_nonzero"] == 0
    assert s.halving_psnr > 45.0  # the step's own error, far below what it judges


def test_half_samples_estimate_the_exact_mse_without_bias(torus, whole) -> None:
    """Over 400 draws of half the covered pixels: the mean estimate is the exact MSE and the
    95 % interval holds the exact PSNR about 95 % of the time."""
    cam = orbit(3.0, 30, 35)
    s = hypertexture_sample(torus, cam, W, H, pixels=len(covered_pixels(cam, W, H, (np.full(3, -2.0), 4.0))) // 2,
                         density_scale=10.0, dt=DT, seed=3)  # fmt: skip
    assert len(s.pixels) < len(s.covered)
    frame = perturbed(whole.rgba, 1)
    exact = image_errors(frame, whole.rgba)
    truth = whole.rgba.reshape(-1, 4)
    rng = np.random.default_rng(7)
    mses, held = [], 0
    for _ in range(400):
        chosen = np.sort(rng.choice(s.covered, size=len(s.pixels), replace=False))
        draw = ReferenceSample(W, H, chosen, s.covered, truth[chosen], DT, s.halving_psnr)
        est = draw.errors(frame)
        assert est["psnr_low"] < est["psnr"] < est["psnr_high"]
        mses.append(est["rmse"] ** 2)
        held += est["psnr_low"] <= exact["psnr"] <= est["psnr_high"]
    assert np.mean(mses) == pytest.approx(exact["rmse"] ** 2, rel=0.02)
    assert 0.90 <= held / 400 <= 0.99


def test_pixels_outside_the_cube_count_exactly(torus, whole, tmp_path) -> None:
    cam = orbit(3.0, 30, 35)
    s = hypertexture_sample(torus, cam, W, H, pixels=W * H, density_scale=10.0, dt=DT, cache_dir=tmp_path)
    outside = np.setdiff1d(np.arange(W * H), s.covered)[0]
    frame = whole.rgba.copy().reshape(-1, 4)
    frame[outside] = (0.1, 0.0, 0.0, 0.2)
    est = s.errors(frame.reshape(H, W, 4))
    assert est["outside_nonzero"] == 1
    assert est["rmse"] == pytest.approx(math.sqrt((0.01 + 0.04) / 4 / (W * H)), rel=1e-6)
    assert est["max_error"] == pytest.approx(0.2)  # the largest channel error, as image_errors
    with pytest.raises(ValueError, match="frame of 100 pixels"):
        s.errors(np.zeros((10, 10, 4)))
    frame[s.pixels[0], 1] = np.nan  # a NaN anywhere sampled: the worst error, every key still there
    bad = s.errors(frame.reshape(H, W, 4))
    assert bad["psnr"] == bad["psnr_low"] == -math.inf and bad["max_error"] == math.inf
    assert bad.keys() == est.keys()


def test_a_kept_sample_is_read_back_not_marched_again(torus, tmp_path) -> None:
    cam = orbit(3.0, 30, 35)
    kw = {"pixels": 50, "density_scale": 10.0, "dt": DT, "cache_dir": tmp_path}
    first = hypertexture_sample(torus, cam, W, H, **kw)
    (kept,) = tmp_path.glob("reference-*.npz")
    with np.load(kept) as f:
        doctored = {k: f[k] for k in f.files}
    doctored["rgba"] = doctored["rgba"] + 1.0  # a marker: only the file can hold it
    np.savez(kept, **doctored)
    again = hypertexture_sample(torus, cam, W, H, **kw)
    assert np.array_equal(again.rgba, first.rgba + 1.0)
    other = hypertexture_sample(torus, cam, W, H, **(kw | {"seed": 1}))  # another key: marched
    assert len(list(tmp_path.glob("reference-*.npz"))) == 2
    assert not np.array_equal(other.pixels, first.pixels)
