"""Reference renders, independent of the octree and the cache: the ground truth of accuracy.

    ref = reference_hypertexture(params, camera, 64, 64, density_scale=10.0)
    ref = reference_gvo("torus.gvo", camera, 64, 64, density_scale=10.0)

Both march every pixel's ray (the rays of ``Camera.rays``, as the kernel builds them) in
fine midpoint steps of length ``dt`` and composite emission-absorption front to back, as
the cone tracer does: per step alpha = 1 - exp(-sigma ds), C += T alpha c, T *= 1 - alpha,
with sigma = density * density_scale; depth is where 1 - T first reaches the threshold. All
arithmetic is float64.

- ``reference_hypertexture`` evaluates the analytic field: transfer(sdf(x) - amplitude *
  f_N(frequency x)) with every octave at its full weight p^i (the bake drops octaves a level
  cannot represent; the reference does not), the noise from the NumPy twin of the device's
  (tools/noise.py), colour from the same colour map.
- ``reference_gvo`` samples the finest level of a file densely (empty and terminal nodes
  filled with their constant, coarser leaf bricks resampled, the outer border from the
  bricks' borders), trilinear between voxel centres.

Exactness shortcuts, none of which changes the image: where |sdf| proves the point void or
core whatever the noise (|f_N| <= a sum |p|^i), the noise is not evaluated; a ray stops once
its transmittance is below ``t_min`` (1e-9: at most 1e-9 of light is missed).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gv.runtime.camera import Camera

Field = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # points (n, 3) -> (density (n,), rgb (n, 3))
BLOCK = 48  # steps per ray evaluated at once: amortises NumPy's per-call cost


@dataclass
class ReferenceImage:
    rgba: np.ndarray  # (H, W, 4) float64, premultiplied ((n, 4) for a sample of pixels)
    depth: np.ndarray  # (H, W) float64 ray distance, +inf where the threshold is never reached
    dt: float
    samples: int  # field evaluations that were not shortcut


def box_chords(origins: np.ndarray, dirs: np.ndarray, lo: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    """(entry clamped to 0, exit) of each ray with the cube [lo, lo + size]; exit <= entry: missed."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        ta, tb = (lo - origins) * inv, (lo + size - origins) * inv
    near = np.nan_to_num(np.minimum(ta, tb), nan=-np.inf)
    far = np.nan_to_num(np.maximum(ta, tb), nan=np.inf)
    return np.maximum(near.max(axis=-1), 0.0), far.min(axis=-1)


def march(
    camera: Camera,
    width: int,
    height: int,
    field: Field,
    box: tuple[np.ndarray, float],
    *,
    density_scale: float,
    dt: float,
    depth_threshold: float = 0.5,
    t_min: float = 1e-9,
    pixels: np.ndarray | None = None,
) -> ReferenceImage:
    """Fine-step emission-absorption march of ``field`` inside the cube ``box`` = (lo, size).

    ``pixels``: flat indices (y * width + x) of the only pixels to march; the image is then
    (n, 4) and the depth (n,), in that order (a sample of a frame too large to march whole)."""
    o, d = camera.rays(width, height)
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    if pixels is not None:
        o, d = o[pixels], d[pixels]
    t0, t1 = box_chords(o, d, np.asarray(box[0], dtype=np.float64), float(box[1]))
    n = len(o)
    T = np.ones(n)
    C = np.zeros((n, 3))
    depth = np.full(n, np.inf)
    k0 = np.zeros(n, dtype=np.int64)  # steps done per ray
    live = np.flatnonzero(t0 < t1)
    samples = 0
    ks = np.arange(BLOCK)
    while len(live):
        start = t0[live, None] + (k0[live, None] + ks) * dt  # (m, BLOCK) step starts
        ds = np.clip(t1[live, None] - start, 0.0, dt)
        mid = start + 0.5 * ds
        pts = o[live, None, :] + d[live, None, :] * mid[..., None]
        dens, rgb = field(pts.reshape(-1, 3))
        samples += int(np.count_nonzero(ds > 0))
        sigma = np.maximum(dens.reshape(ds.shape), 0.0) * density_scale
        tau = sigma * ds
        # transmittance before each step: T * exp(-cumulative optical depth so far)
        before = T[live, None] * np.exp(-(np.cumsum(tau, axis=1) - tau))
        alpha = -np.expm1(-tau)
        C[live] += np.einsum("mk,mkc->mc", before * alpha, rgb.reshape(*ds.shape, 3))
        after = before * (1.0 - alpha)
        crossed = (1.0 - after >= depth_threshold) & np.isinf(depth[live, None])
        first = np.argmax(crossed, axis=1)
        hit = crossed[np.arange(len(live)), first]
        if hit.any():
            rows = np.flatnonzero(hit)
            kk = first[rows]
            b, s = before[rows, kk], sigma[rows, kk]
            x = np.where(s > 0, np.log(np.maximum(b / (1.0 - depth_threshold), 1.0)) / np.where(s > 0, s, 1.0), 0.0)
            depth[live[rows]] = start[rows, kk] + np.clip(x, 0.0, ds[rows, kk])
        T[live] = after[:, -1]
        k0[live] += BLOCK
        done = (t0[live] + k0[live] * dt >= t1[live]) | (T[live] < t_min)
        live = live[~done]
    rgba = np.concatenate([C, (1.0 - T)[:, None]], axis=1)
    if pixels is not None:
        return ReferenceImage(rgba, depth, dt, samples)
    return ReferenceImage(rgba.reshape(height, width, 4), depth.reshape(height, width), dt, samples)


# ---- the analytic hypertexture ---------------------------------------------------------------


def hypertexture_field(params, shape=None) -> tuple[Field, tuple[np.ndarray, float]]:
    """The analytic field of ``params`` (HypertextureParams) and the bake's root cube."""
    from gv.tools.hypertexture import colour, transfer
    from gv.tools.noise import octave_values, pack, to_fixed

    shape = shape or params.base_shape()
    noise = params.noise
    struct = pack(noise)
    w = float(noise.persistence) ** np.arange(noise.octaves, dtype=np.float64)
    bound = params.amplitude * noise.max_abs()
    core_rgb = colour(params, np.zeros(1))[0, :3].astype(np.float64)

    def field(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sdf = shape.distance(pts)
        dens = np.where(sdf + bound <= 0.0, 1.0, 0.0)
        rgb = np.broadcast_to(core_rgb, (len(pts), 3)).copy()
        shell = np.flatnonzero((sdf - bound < params.shell) & (sdf + bound > 0.0))
        if len(shell):
            f = w @ octave_values(struct, to_fixed(pts[shell] * params.frequency))
            u = (sdf[shell] - params.amplitude * f) / params.shell
            dens[shell] = transfer(u)
            rgb[shell] = colour(params, u)[:, :3]
        return dens, rgb

    return field, hypertexture_box(params, shape)


def quarter_voxel(edge: float, voxels: int) -> float:
    """The references' default step: a quarter of the finest voxel of a cube of ``voxels`` a side."""
    return edge / voxels / 4


def hypertexture_box(params, shape=None) -> tuple[np.ndarray, float]:
    """(lo corner, edge) of the cube a hypertexture is baked in: nothing lies outside it."""
    from gv.tools.hypertexture import extent

    half = extent(params, shape or params.base_shape())
    return np.full(3, -half), 2.0 * half


def reference_hypertexture(
    params, camera: Camera, width: int, height: int, *, density_scale: float, dt: float | None = None, **kw
) -> ReferenceImage:
    """Analytic reference; ``dt`` defaults to a quarter of the finest baked voxel."""
    field, box = hypertexture_field(params)
    if dt is None:
        dt = quarter_voxel(box[1], params.brick << params.max_depth)
    return march(camera, width, height, field, box, density_scale=density_scale, dt=dt, **kw)


def pixel_average(rgba: np.ndarray, k: int) -> np.ndarray:
    """The (H, W) image whose pixels are the means of k x k blocks of an (H k, W k) image.

    The rays of ``Camera.rays(W k, H k)`` go through the centres of a k x k grid of sub-pixels
    of each of the W x H pixels, so the mean is a pixel's average over its area: what one
    centre ray estimates, with that estimate's aliasing."""
    h, w = rgba.shape[0] // k, rgba.shape[1] // k
    if (h * k, w * k) != rgba.shape[:2]:
        raise ValueError(f"image {rgba.shape[1]}x{rgba.shape[0]} is not a multiple of {k}")
    return rgba.reshape(h, k, w, k, -1).mean(axis=(1, 3))


# ---- the finest level of a file --------------------------------------------------------------


def dense_finest(gvo) -> tuple[np.ndarray, np.ndarray]:
    """(density, rgb) float32 at the finest level's voxel centres, one border voxel each side:
    shape (N + 2,) * 3 and (N + 2,) * 3 + (3,), [z, y, x], N = brick_res * 2^max_depth.

    Empty nodes give 0, terminal nodes their constant (white without a colour channel), leaf
    bricks above the finest level are resampled trilinearly. The outer border comes from the
    finest bricks' own borders (the field just outside the cube, as the renderer reads it),
    else it repeats the face.
    """
    from gv.format.layout import BRICK, EMPTY, NONE

    res, depth = gvo.layout.brick_res, gvo.max_depth
    n = res << depth
    dens = np.zeros((n + 2,) * 3, dtype=np.float32)
    rgb = np.ones((n + 2,) * 3 + (3,), dtype=np.float32)
    have_border = np.zeros((n + 2,) * 3, dtype=bool)
    slices = gvo.layout.component_slices()
    has_color = "color" in slices
    nodes = gvo.nodes
    stack = [(0, 0, np.zeros(3, dtype=np.int64))]
    while stack:
        node, level, c = stack.pop()
        rec = nodes[node]
        span = n >> level  # finest voxels per side of this node
        lo = c * span + 1
        region = (slice(lo[2], lo[2] + span), slice(lo[1], lo[1] + span), slice(lo[0], lo[0] + span))
        kind = int(rec["kind"])
        if kind == BRICK and int(rec["child"]) != NONE:
            for k in range(8):
                off = np.array([k & 1, (k >> 1) & 1, (k >> 2) & 1])
                stack.append((int(rec["child"]) + k, level + 1, 2 * c + off))
            continue
        if kind == BRICK:
            b = gvo.read_brick(int(rec["brick"]))
            chans = [b["density"][..., 0]] + ([b["color"][..., ch] for ch in range(3)] if has_color else [])
            if span == res:  # border included; interiors written later win over borders
                grown = tuple(slice(r.start - 1, r.stop + 1) for r in region)
                outer = ~have_border[grown]
                dens[grown][outer] = chans[0][outer]
                for ch in range(1, len(chans)):
                    rgb[grown + (ch - 1,)][outer] = chans[ch][outer]
                have_border[grown] = True
            dens[region] = _resample(chans[0], span, res)
            for ch in range(1, len(chans)):
                rgb[region + (ch - 1,)] = _resample(chans[ch], span, res)
            continue
        value = rec["value"]
        dens[region] = 0.0 if kind == EMPTY else float(value[slices["density"]][0])
        if has_color and kind != EMPTY:
            rgb[region] = value[slices["color"]][:3]
    _fill_border(dens, have_border)
    _fill_border(rgb, have_border)
    return dens, rgb


def _fill_border(a: np.ndarray, known: np.ndarray) -> None:
    """Outer border voxels no brick provided repeat the face voxel next to them."""
    for axis in range(3):
        for side, inner in ((0, 1), (-1, -2)):
            face: list[int | slice] = [slice(None)] * 3
            face[axis] = side
            nxt = list(face)
            nxt[axis] = inner
            miss = ~known[tuple(face)]
            a[tuple(face)][miss] = a[tuple(nxt)][miss]


def _resample(brick: np.ndarray, span: int, res: int) -> np.ndarray:
    """A bordered brick (S, S, S) at ``span`` evenly spaced voxel centres per side (trilinear)."""
    if span == res:
        return brick[1:-1, 1:-1, 1:-1]
    q = (np.arange(span) + 0.5) / span * res + 0.5  # brick index space: voxel i centred at q = i
    i0 = np.clip(np.floor(q).astype(np.int64), 0, res)
    f = q - i0
    out = brick
    for axis in range(3):
        a = np.take(out, i0, axis=axis)
        b = np.take(out, i0 + 1, axis=axis)
        shape = [1, 1, 1]
        shape[axis] = span
        out = a + (b - a) * f.reshape(shape)
    return out.astype(np.float32)


def trilinear_field(dens: np.ndarray, rgb: np.ndarray, lo: np.ndarray, size: float) -> Field:
    """Trilinear interpolation of a voxel-centred lattice with a one-voxel border (dense_finest)."""
    n = dens.shape[0] - 2
    table = np.concatenate([dens[..., None], rgb], axis=-1).reshape(-1, 4)
    side = n + 2

    def field(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # index space: lattice voxel i (border included) has its centre at q = i
        q = np.clip((pts - lo) / size * n + 0.5, 0.0, n + 1.0)
        i0 = np.minimum(np.floor(q).astype(np.int64), n)
        f = q - i0
        out = np.zeros((len(pts), 4))
        for k in range(8):
            o = np.array([k & 1, (k >> 1) & 1, (k >> 2) & 1])
            w = np.prod(np.where(o, f, 1.0 - f), axis=-1)
            idx = i0 + o
            out += w[:, None] * table[(idx[:, 2] * side + idx[:, 1]) * side + idx[:, 0]]
        return out[:, 0], out[:, 1:]

    return field


def reference_gvo(
    path: str | os.PathLike[str],
    camera: Camera,
    width: int,
    height: int,
    *,
    density_scale: float,
    dt: float | None = None,
    **kw,
) -> ReferenceImage:
    """Dense reference of a file's finest level; ``dt`` defaults to a quarter voxel."""
    from gv.format.reader import GvoFile

    with GvoFile(path) as gvo:
        dens, rgb = dense_finest(gvo)
        lo, size = np.asarray(gvo.origin, dtype=np.float64), float(gvo.size)
    field = trilinear_field(dens, rgb, lo, size)
    if dt is None:
        dt = quarter_voxel(size, dens.shape[0] - 2)
    return march(camera, width, height, field, (lo, size), density_scale=density_scale, dt=dt, **kw)


# ---- error measures --------------------------------------------------------------------------


def image_errors(rgba: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """RMSE, PSNR (peak 1, over the four premultiplied channels) and max abs error."""
    diff = np.asarray(rgba, dtype=np.float64) - np.asarray(ref, dtype=np.float64)
    if not np.all(np.isfinite(diff)):
        return {"rmse": float("inf"), "psnr": float("-inf"), "max_error": float("inf")}
    rmse = float(np.sqrt(np.mean(diff * diff)))
    psnr = float("inf") if rmse == 0 else float(-20.0 * np.log10(rmse))
    return {"rmse": rmse, "psnr": psnr, "max_error": float(np.abs(diff).max())}
