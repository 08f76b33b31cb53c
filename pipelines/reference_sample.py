"""The accuracy of frames too large to march whole: the reference at a sample of their pixels.

    sample = hypertexture_sample(params, camera, 3840, 2160, pixels=8192, density_scale=10.0, dt=0.002)
    errors = sample.errors(frame_rgba)   # psnr with its 95 % interval, rmse, max_error

The analytic reference (pipelines/reference.py) costs about a millisecond of CPU a pixel, and a
3840 x 2160 frame has 8.3 million. A ray that misses the reference's cube sees nothing there
(its reference pixel is exactly 0), so the error of those pixels is the rendered value itself,
summed exactly from the frame. Of the pixels whose rays cross the cube, ``pixels`` are drawn
uniformly without replacement (seeded) and marched at ``dt`` and ``dt / 2``; the finer is the
truth and the coarser's distance from it is reported, as the sweep does. The mean squared
error over the image is then (exact sum outside + covered x sample mean inside) / all pixels,
an unbiased estimate whose 95 % interval comes from the sample's standard error (with the
finite-population correction: a sample of every covered pixel has no interval).

A sample is kept in ``cache_dir`` under a key of everything it depends on, so the references
of a GPU benchmark can be marched beforehand on another machine and carried.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from gv.pipelines.reference import (
    ReferenceImage,
    box_chords,
    hypertexture_box,
    image_errors,
    quarter_voxel,
    reference_gvo,
    reference_hypertexture,
)
from gv.runtime.camera import Camera

Z95 = 1.959964  # two-sided 95 % quantile of the normal distribution


@dataclass(frozen=True)
class ReferenceSample:
    width: int
    height: int
    pixels: np.ndarray  # flat indices (y * width + x) of the sampled pixels, sorted
    covered: np.ndarray  # flat indices of every pixel whose ray crosses the cube
    rgba: np.ndarray  # (n, 4) float64 reference at the sampled pixels (step dt / 2)
    dt: float
    halving_psnr: float  # the dt march's distance from the dt / 2 one over the sample

    @cached_property
    def _outside(self) -> np.ndarray:
        """Whether each pixel's ray misses the cube: its reference is 0 (computed once)."""
        outside = np.ones(self.width * self.height, dtype=bool)
        outside[self.covered] = False
        return outside

    def errors(self, frame: np.ndarray) -> dict[str, float]:
        """Estimated errors of a whole (H, W, 4) frame against the reference, as image_errors
        defines them (peak 1, the four premultiplied channels), with the PSNR's 95 % interval."""
        flat = np.asarray(frame, dtype=np.float64).reshape(-1, 4)
        if flat.shape[0] != self.width * self.height:
            raise ValueError(f"frame of {flat.shape[0]} pixels, the sample is of {self.width}x{self.height}")
        sq_out = flat[self._outside] ** 2
        diff = flat[self.pixels] - self.rgba
        per_pixel = np.mean(diff * diff, axis=1)
        n, m, total = len(self.covered), len(self.pixels), len(flat)
        counts = {"outside_nonzero": int(np.count_nonzero(sq_out.sum(axis=1))), "sampled": m, "covered": n}
        if not (np.all(np.isfinite(per_pixel)) and np.all(np.isfinite(sq_out))):
            worst = {"rmse": math.inf, "psnr": -math.inf, "psnr_low": -math.inf, "psnr_high": -math.inf}
            return worst | {"max_error": math.inf} | counts
        mse = (float(sq_out.sum()) / 4.0 + n * float(per_pixel.mean())) / total
        spread = float(per_pixel.std(ddof=1)) if m > 1 else 0.0
        half = Z95 * n / total * spread / math.sqrt(m) * math.sqrt(max(0.0, 1.0 - m / n))
        max_error = max(float(np.abs(diff).max(initial=0.0)), float(np.sqrt(sq_out.max(initial=0.0))))
        return {
            "rmse": math.sqrt(mse),
            "psnr": _psnr(mse),
            "psnr_low": _psnr(mse + half),
            "psnr_high": _psnr(max(mse - half, 0.0)),
            "max_error": max_error,  # over the sample and the pixels outside the cube
        } | counts


def _psnr(mse: float) -> float:
    return math.inf if mse <= 0.0 else -10.0 * math.log10(mse)


def covered_pixels(camera: Camera, width: int, height: int, box: tuple[np.ndarray, float]) -> np.ndarray:
    """Flat indices of the pixels whose rays cross the cube ``box`` = (lo, edge)."""
    o, d = camera.rays(width, height)
    t0, t1 = box_chords(o.reshape(-1, 3), d.reshape(-1, 3), np.asarray(box[0], dtype=np.float64), float(box[1]))
    return np.flatnonzero(t0 < t1)


def reference_sample(
    march_at: Callable[[float, np.ndarray], ReferenceImage],
    box: tuple[np.ndarray, float],
    camera: Camera,
    width: int,
    height: int,
    *,
    pixels: int,
    dt: float,
    seed: int = 0,
    key: object = None,
    cache_dir: str | Path | None = None,
) -> ReferenceSample:
    """The reference ``march_at(dt, flat pixel indices)`` at ``pixels`` pixels of a width x
    height frame, drawn among those whose rays cross ``box``; ``key`` names what the march
    depends on besides the camera, size, sample and step (kept only with a key)."""
    covered = covered_pixels(camera, width, height, box)
    rng = np.random.default_rng(seed)
    chosen = np.sort(rng.choice(covered, size=min(pixels, len(covered)), replace=False))
    path = None
    if cache_dir is not None and key is not None:
        digest = hashlib.sha256(repr((key, camera, width, height, pixels, dt, seed)).encode()).hexdigest()
        path = Path(cache_dir) / f"reference-{digest[:24]}.npz"
    if path is not None and path.exists():
        with np.load(path) as kept:
            if np.array_equal(kept["pixels"], chosen):
                return ReferenceSample(width, height, chosen, covered, kept["rgba"], dt, float(kept["halving_psnr"]))
    coarse, fine = march_at(dt, chosen), march_at(dt / 2, chosen)
    halving = image_errors(coarse.rgba, fine.rgba)["psnr"]
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, pixels=chosen, rgba=fine.rgba, halving_psnr=halving)
        tmp.replace(path)  # whole or not at all: a run stopped midway leaves no partial file
    return ReferenceSample(width, height, chosen, covered, fine.rgba, dt, halving)


def hypertexture_sample(
    params, camera: Camera, width: int, height: int, *, pixels: int, density_scale: float, dt: float | None, **kw
) -> ReferenceSample:
    """The analytic reference of a hypertexture (HypertextureParams) at a sample of pixels;
    ``dt`` None: a quarter of the finest baked voxel, as reference_hypertexture."""
    box = hypertexture_box(params)
    if dt is None:
        dt = quarter_voxel(box[1], params.brick << params.max_depth)

    def march_at(step: float, chosen: np.ndarray) -> ReferenceImage:
        return reference_hypertexture(
            params, camera, width, height, density_scale=density_scale, dt=step, pixels=chosen
        )

    key = ("hypertexture", params, density_scale)
    return reference_sample(march_at, box, camera, width, height, pixels=pixels, dt=dt, key=key, **kw)


def file_sample(
    path: str | Path,
    camera: Camera,
    width: int,
    height: int,
    *,
    pixels: int,
    density_scale: float,
    dt: float | None,
    **kw,
) -> ReferenceSample:
    """The dense reference of a file's finest level (reference_gvo) at a sample of pixels;
    ``dt`` None: a quarter of its finest voxel, as reference_gvo."""
    from gv.format.reader import GvoFile

    with GvoFile(path) as gvo:
        box = (np.asarray(gvo.origin, dtype=np.float64), float(gvo.size))
        if dt is None:
            dt = quarter_voxel(box[1], gvo.layout.brick_res << gvo.max_depth)
    stat = Path(path).stat()

    def march_at(step: float, chosen: np.ndarray) -> ReferenceImage:
        return reference_gvo(path, camera, width, height, density_scale=density_scale, dt=step, pixels=chosen)

    key = ("file", str(Path(path).resolve()), stat.st_size, stat.st_mtime_ns, density_scale)
    return reference_sample(march_at, box, camera, width, height, pixels=pixels, dt=dt, key=key, **kw)
