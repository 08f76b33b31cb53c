"""Hypertexture objects (seed section 4.2) baked top-down into a flagged brick octree.

Density = transfer(s), s = sdf(x) - amplitude * f_N(frequency * x): 1 in the dense core
(s <= 0), 0 in the void (s >= shell), smoothstep in between. Colour comes from the shell
coordinate s / shell through a colour map (0 = core side), so it is constant wherever the
density is, and core nodes can be terminal. Normals (optional) are -grad(density).

Parameters (one frozen dataclass, TOML or dict with the same schema, see gv.params):

    [shape]   kind = "torus"  dims = [0.6, 0.25]     # tools/shapes.py for the dims
    [noise]   seed, octaves, persistence, check_outside, check_inside (tools/noise.py)
    amplitude = 0.08   # world units of displacement per unit of noise
    frequency = 3.0    # noise lattice cells per world unit at octave 0
    shell = 0.04       # world width of the soft shell
    colormap = "fire"  # or color = [r, g, b, a] for a constant colour
    normals = false    # add an s8 normal channel
    brick = 8          # interior voxels per brick side, 8 or 16
    max_depth = 5      # deepest level (the CLI can derive it from a resolution or a view)

Bake (HypertextureBaker): level by level from the root, each node's density is bounded
from the distance's Lipschitz bound and the noise bound D (tools/noise.py): void -> empty,
core -> terminal, else a brick, subdivided until the deepest level. Bricks of a level are
evaluated in batches, many per kernel launch, the next batch computing on the device while
the host stores the previous one. At the deepest level a computed brick whose every sample
is void (core) is stored as empty (terminal): trilinear filtering of a constant is that
constant, so nothing is lost, and the summary counts those as "sampled".
"""

from __future__ import annotations

import math
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from gv.errors import GvInputError
from gv.format.layout import MAX_DEPTH
from gv.format.writer import DEFAULT_WORKERS
from gv.tools.bake_budget import DEFAULT_MEMORY_MB, MAX_BATCH_BRICKS
from gv.tools.noise import FractalParams
from gv.tools.shapes import Shape

if TYPE_CHECKING:
    from gv.tools.hypertexture_encode import PendingEncoded

# Colour maps over the shell coordinate u in [0, 1] (0 = core side): control points.
COLORMAPS = {
    "fire": [(1.0, 0.95, 0.7), (1.0, 0.55, 0.1), (0.7, 0.1, 0.02), (0.15, 0.02, 0.0)],
    "nebula": [(0.95, 0.9, 1.0), (0.55, 0.35, 0.9), (0.2, 0.1, 0.5), (0.05, 0.02, 0.15)],
    "ice": [(1.0, 1.0, 1.0), (0.6, 0.85, 1.0), (0.2, 0.45, 0.8), (0.05, 0.1, 0.3)],
    "grey": [(1.0, 1.0, 1.0), (0.0, 0.0, 0.0)],
}


@dataclass(frozen=True)
class ShapeParams:
    kind: str = "torus"
    dims: tuple[float, ...] = (0.6, 0.25)

    def __post_init__(self) -> None:
        Shape(self.kind, self.dims)  # validates kind and dims


@dataclass(frozen=True)
class HypertextureParams:
    shape: ShapeParams = field(default_factory=ShapeParams)
    noise: FractalParams = field(default_factory=lambda: FractalParams(seed=0, octaves=10, persistence=0.5))
    amplitude: float = 0.08
    frequency: float = 3.0
    shell: float = 0.04
    colormap: str = "fire"
    color: tuple[float, float, float, float] | None = None
    normals: bool = False
    brick: int = 8
    max_depth: int = 5

    def __post_init__(self) -> None:
        for name in ("amplitude", "frequency", "shell"):
            if not math.isfinite(getattr(self, name)):
                raise GvInputError(f"{name} must be finite, got {getattr(self, name)!r}")
        if self.amplitude < 0:
            raise GvInputError(f"amplitude must be >= 0, got {self.amplitude}")
        if self.frequency <= 0 or self.shell <= 0:
            raise GvInputError(f"frequency and shell must be > 0, got {self.frequency}, {self.shell}")
        if self.colormap not in COLORMAPS:
            raise GvInputError(f"unknown colormap {self.colormap!r} (one of {', '.join(COLORMAPS)})")
        if self.color is not None and not all(math.isfinite(c) and 0 <= c <= 1 for c in self.color):
            raise GvInputError(f"color components must be in [0, 1], got {self.color}")
        if self.brick not in (8, 16):
            raise GvInputError(f"brick must be 8 or 16, got {self.brick}")
        if isinstance(self.max_depth, bool) or not 0 <= self.max_depth <= MAX_DEPTH:
            raise GvInputError(f"max_depth must be in 0..{MAX_DEPTH} (the format's limit), got {self.max_depth}")
        if self.noise.intervals:
            raise GvInputError("noise intervals are derived per voxel from the shell; do not set them")

    def base_shape(self) -> Shape:
        return Shape(self.shape.kind, self.shape.dims)


def transfer(u: np.ndarray) -> np.ndarray:
    """Density from the shell coordinate u = s / shell: 1 for u <= 0, 0 for u >= 1, C1 between."""
    t = np.clip(u, 0.0, 1.0)
    return 1.0 - t * t * (3.0 - 2.0 * t)


def colour(params: HypertextureParams, u: np.ndarray) -> np.ndarray:
    """RGBA (..., 4) float32 for shell coordinates u (a 1024-entry table: finer than u8)."""
    if params.color is not None:
        return np.broadcast_to(np.asarray(params.color, dtype=np.float32), np.shape(u) + (4,)).copy()
    table = _colour_table(params.colormap)
    index = np.rint(np.clip(u, 0.0, 1.0) * (len(table) - 1)).astype(np.intp)
    return table[index]


def colour_map(params: HypertextureParams) -> np.ndarray:
    """The colour over u in [0, 1] as the table ``colour`` looks up: (1024, 4) float32."""
    if params.color is not None:
        return np.broadcast_to(np.asarray(params.color, dtype=np.float32), (1024, 4)).copy()
    return _colour_table(params.colormap)


@cache
def _colour_table(name: str, size: int = 1024) -> np.ndarray:
    points = np.asarray(COLORMAPS[name], dtype=np.float64)
    t = np.linspace(0.0, len(points) - 1, size)
    k = np.minimum(t.astype(np.int64), len(points) - 2)
    frac = (t - k)[:, None]
    table = np.ones((size, 4), dtype=np.float32)
    table[:, :3] = points[k] * (1 - frac) + points[k + 1] * frac
    return table


def octave_weights(params: HypertextureParams, voxel: float) -> np.ndarray:
    """Octave weights p^i * fade_i for a level of voxel size ``voxel`` (world units).

    Octave i has cells of c = 1 / (frequency * 2^i * voxel) voxels. It is kept whole while
    c >= 4 and dropped at c <= 2 (Nyquist: two samples per cell), with a weight linear in
    log2(c) in between, so a level has only the detail it can represent and going one
    level down brings the next octave in gradually instead of popping. Trailing zero
    weights are trimmed; the result may be empty (a level too coarse for any octave).
    """
    fade = octave_fades(params, voxel)
    w = params.noise.weights().astype(np.float64) * fade
    keep = int(np.count_nonzero(fade))
    return w[:keep].astype(np.float32)


def octave_fades(params: HypertextureParams, voxel: float) -> np.ndarray:
    """The fade factor of each octave at voxel size ``voxel`` (see octave_weights)."""
    cells = 1.0 / (params.frequency * 2.0 ** np.arange(params.noise.octaves) * voxel)
    return np.clip(np.log2(cells) - 1.0, 0.0, 1.0)


def extent(params: HypertextureParams, shape: Shape) -> float:
    """Half side of the root cube: the shape grown by the largest displacement and shell."""
    grow = params.amplitude * params.noise.max_abs()
    return (shape.bounding_radius + grow + params.shell) * 1.02


def depth_for_resolution(resolution: int, brick: int) -> int:
    """Smallest depth whose finest level has at least ``resolution`` voxels per side."""
    if resolution < 1:
        raise GvInputError(f"resolution must be >= 1, got {resolution}")
    depth = max(0, math.ceil(math.log2(resolution / brick)))
    if depth > MAX_DEPTH:
        raise GvInputError(f"resolution {resolution} needs depth {depth} > the format's maximum {MAX_DEPTH}")
    return depth


def depth_for_view(
    camera: tuple[float, float, float],
    fov_degrees: float,
    width: int,
    half_side: float,
    radius: float,
    brick: int,
    lod_bias: float = 1.0,
) -> int:
    """Depth where a voxel gets smaller than a pixel's footprint (times the renderer's LOD
    bias) at the object's nearest point.

    Footprint of a pixel at distance z: 2 z tan(fov / 2) / width; the nearest point of the
    object is at least |camera| - radius away. A camera inside that ball has no finite
    answer: give the depth explicitly.
    """
    if not (all(math.isfinite(c) for c in camera) and 0 < fov_degrees < 180 and width >= 1):
        raise GvInputError(f"bad view: camera {camera}, fov {fov_degrees}, width {width}")
    nearest = math.sqrt(sum(c * c for c in camera)) - radius
    if nearest <= 0:
        raise GvInputError(
            f"camera {camera} is within the object's bounding ball (radius {radius:.3g}): use --max-depth"
        )
    if not (math.isfinite(lod_bias) and lod_bias > 0):
        raise GvInputError(f"LOD bias must be > 0, got {lod_bias}")
    footprint = 2 * nearest * math.tan(math.radians(fov_degrees) / 2) / width * lod_bias
    depth = max(0, math.ceil(math.log2(2 * half_side / (brick * footprint))))
    if depth > MAX_DEPTH:
        raise GvInputError(f"that view needs depth {depth} > the format's maximum {MAX_DEPTH}")
    return depth


@dataclass(frozen=True)
class View:
    """A camera the bake is for: position (object space), the field of view across ``width``
    pixels, and the renderer's LOD bias (voxel size sought / cone diameter). With ``forward``
    and ``up`` (object space) and ``aspect`` (image width / height, ``width`` then being the
    height the field of view spans, as a gv-render camera has it) it is a frustum: nodes
    wholly outside it need no more than the root's level."""

    camera: tuple[float, float, float]
    fov_degrees: float
    width: int
    lod_bias: float = 1.0
    forward: tuple[float, float, float] | None = None
    up: tuple[float, float, float] | None = None
    aspect: float = 1.0

    def levels(self, lo: np.ndarray, edge: np.ndarray, half_side: float, brick: int) -> np.ndarray:
        """The level each node (min corners (n, 3), edges (n,)) must reach for this view: the
        one whose voxel is no larger than a pixel's footprint at the node's nearest point to
        the camera, times the LOD bias; a camera inside a node needs every level."""
        cam = np.asarray(self.camera, dtype=np.float64)
        gap = np.maximum(np.maximum(lo - cam, cam - (lo + edge[:, None])), 0.0)
        distance = np.sqrt((gap * gap).sum(axis=1))
        footprint = 2 * distance * math.tan(math.radians(self.fov_degrees) / 2) / self.width * self.lod_bias
        with np.errstate(divide="ignore"):
            need = np.ceil(np.log2(2 * half_side / (brick * footprint)))
        need = np.clip(np.nan_to_num(need, posinf=MAX_DEPTH), 0, MAX_DEPTH).astype(np.int64)
        if self.forward is not None:
            need[~self._in_frustum(lo + edge[:, None] / 2, edge * math.sqrt(3) / 2)] = 0
        return need

    def _in_frustum(self, centre: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """Whether each sphere (centres (n, 3), radii (n,)) may meet the view's frustum."""
        f = np.asarray(self.forward, dtype=np.float64)
        f = f / np.linalg.norm(f)
        u = np.asarray(self.up, dtype=np.float64)
        u = u - (u @ f) * f
        u = u / np.linalg.norm(u)
        r = np.cross(f, u)
        tan_v = math.tan(math.radians(self.fov_degrees) / 2)
        tan_h = tan_v * self.aspect
        v: np.ndarray = centre - np.asarray(self.camera, dtype=np.float64)
        inside = v @ f > -radius  # not wholly behind the camera
        for side, tan in ((r, tan_h), (-r, tan_h), (u, tan_v), (-u, tan_v)):
            normal = side - tan * f  # outward normal of a side plane through the camera
            inside &= v @ normal / np.linalg.norm(normal) <= radius
        return inside


def depth_for_views(params: HypertextureParams, views) -> int:
    """The deepest level any of the views needs (depth_for_view at the object's nearest point)."""
    shape = params.base_shape()
    half = extent(params, shape)
    radius = shape.bounding_radius + params.amplitude * params.noise.max_abs() + params.shell
    return max(depth_for_view(v.camera, v.fov_degrees, v.width, half, radius, params.brick, v.lod_bias) for v in views)


# ---- the bake ---------------------------------------------------------------------------

BATCH_BRICKS = MAX_BATCH_BRICKS  # bricks per launch of shell_coords
PLAIN_KERNEL, SIMD_KERNEL = "gv_hypertexture_bricks", "gv_hypertexture_bricks_simd"
SIMD_LANES = 8  # voxels per work-item of the SIMD kernel
FIELD_KERNEL_ENV = "GV_FIELD_KERNEL"


def field_kernel(ctx) -> str:
    """The field kernel for a device: ``$GV_FIELD_KERNEL`` (plain or simd), else the SIMD one
    on CPUs, whose OpenCL compilers keep a work-item with a data-dependent loop scalar, and
    the plain one elsewhere (a GPU runs work-items in lockstep already). Same results."""
    import os

    choice = os.environ.get(FIELD_KERNEL_ENV) or ("simd" if ctx.info.kind == "cpu" else "plain")
    kernels = {"plain": PLAIN_KERNEL, "simd": SIMD_KERNEL}
    if choice not in kernels:
        raise GvInputError(f"{FIELD_KERNEL_ENV} must be one of {', '.join(kernels)}, got {choice!r}")
    return kernels[choice]


SUB = 4  # node bounds are taken over SUB^3 boxes per node
CLASSIFY_BATCH = 16384  # nodes per node-bound launch


@dataclass
class LevelStats:
    empty: int = 0
    terminal: int = 0
    brick: int = 0
    empty_sampled: int = 0  # deepest-level bricks found void at every sample (stored empty)
    terminal_sampled: int = 0  # ... found core at every sample (stored terminal)
    octaves: int = 0  # octaves evaluated over this level's brick voxels
    plain_octaves: int = 0  # what the unwindowed sum would have evaluated
    voxels: int = 0


@dataclass
class BakeSummary:
    path: str
    depth: int
    levels: list[LevelStats]
    seconds: float = 0.0
    bytes: int = 0
    kernels: list = field(default_factory=list)  # (name, launches, device seconds)
    memory: dict = field(default_factory=dict)  # the budget, bricks per batch, the most queued

    @property
    def bricks(self) -> int:
        return sum(s.brick for s in self.levels)

    def as_dict(self) -> dict:
        voxels = sum(s.voxels for s in self.levels)
        return {
            "path": self.path,
            "depth": self.depth,
            "levels": [vars(s) for s in self.levels],  # empty/terminal exclude the sampled ones
            "bricks": self.bricks,
            "bytes": self.bytes,
            "seconds": self.seconds,
            "kernels": [{"name": n, "launches": k, "seconds": t} for n, k, t in self.kernels],
            "memory": self.memory,
            "voxels_per_second": voxels / self.seconds if self.seconds > 0 else 0.0,
            "octaves": sum(s.octaves for s in self.levels),
            "plain_octaves": sum(s.plain_octaves for s in self.levels),
        }


@dataclass
class PendingBricks:
    """A launched batch of bricks; ``result()`` waits for it."""

    baker: HypertextureBaker
    out: np.ndarray
    counts: np.ndarray
    events: list
    plain: int
    keep_alive: tuple  # device buffers must outlive the copies

    def result(self) -> tuple[np.ndarray, int, int]:
        """(s / shell per voxel, octaves evaluated, octaves of the plain sum)."""
        for e in self.events:
            e.wait()
        self.baker.timer.collect()
        return self.out, int(self.counts.sum(dtype=np.int64)), self.plain


class HypertextureBaker:
    """Evaluates one hypertexture on a device: node bounds and batched bricks."""

    def __init__(
        self,
        ctx,
        params: HypertextureParams,
        shape: Shape | None = None,
        depth: int | None = None,
        *,
        workers: int = DEFAULT_WORKERS,
        classify_nodes: int = CLASSIFY_BATCH,
    ) -> None:
        """``workers`` threads prepare the node bounds, ``classify_nodes`` nodes at a time."""
        import pyopencl as cl

        from gv.cl.programs import build
        from gv.cl.timing import KernelTimer
        from gv.tools.noise import NoiseEvaluator, noise_defines, pack

        self._cl, self._pack, self._evaluator = cl, pack, NoiseEvaluator
        self.ctx, self.params = ctx, params
        self.shape = shape or params.base_shape()
        self.depth = params.max_depth if depth is None else depth
        if not 0 <= self.depth <= MAX_DEPTH:
            raise GvInputError(f"depth {self.depth} is not in 0..{MAX_DEPTH} (the format's limit)")
        self.half_side = extent(params, self.shape)
        self.origin = np.full(3, -self.half_side)
        self.size = 2.0 * self.half_side
        self.brick = params.brick
        self.timer = KernelTimer(ctx.queue)
        program = build(ctx, "hypertexture.cl", noise_defines(ctx))
        self.field_kernel = field_kernel(ctx)
        self._kernel = cl.Kernel(program, self.field_kernel)
        # The deepest level's weights bound every level's field (weights grow with depth).
        self.fine_weights = self.weights(self.depth)
        self._fine_tails = pack(params.noise, self.fine_weights if len(self.fine_weights) else [0.0])[0]["tail"]
        self._level_noise: dict[object, object] = {}
        self.workers, self.classify_nodes = workers, max(1, classify_nodes)
        self._pool: ThreadPoolExecutor | None = None

    @property
    def fine_weights_bound(self) -> float:
        """The bound D_0 on |f| of every level's field (noise bound a * sum |w_i|, rounded up)."""
        return float(self._fine_tails[0]) if len(self.fine_weights) else 0.0

    def edge(self, level: int) -> float:
        return self.size / (1 << level)

    def voxel(self, level: int) -> float:
        return self.edge(level) / self.brick

    def weights(self, level: int) -> np.ndarray:
        return octave_weights(self.params, self.voxel(level))

    def _noise_buffer(self, level: int, weights: np.ndarray | None = None):
        key: object = level if weights is None else tuple(np.asarray(weights, dtype=np.float32).tolist())
        if key not in self._level_noise:
            w = self.weights(level) if weights is None else np.asarray(weights, dtype=np.float32)
            struct = self._pack(self.params.noise, w if len(w) else [0.0])
            mf = self._cl.mem_flags
            self._level_noise[key] = (
                self._cl.Buffer(self.ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=struct),
                len(w),
            )
        return self._level_noise[key]

    # -- node bounds ------------------------------------------------------------------------
    def classify(self, level: int, coords: np.ndarray, boxes: list | None = None) -> np.ndarray:
        """EMPTY / TERMINAL / BRICK for nodes (n, 3) of a level, proven for every level below.

        Each node is cut into SUB^3 boxes of half-edge r. Over a box around c: sdf is within
        L * sqrt(3) * r of sdf(c); f_N is within G_n + D_n of f_n(c), with
        G_n = sum_{i<n} |w_i| * 5 * (3 r F 2^i) from the noise's per-axis gradient bound (L1
        radius 3 r in lattice units) and D_n the tail bound. n is the best trade-off among
        octaves whose cells span >= 4 voxels of this level: their weight is 1 here and at
        every deeper level, so f_n is the same for all of them. The node is empty (core)
        when every box is provably void (core). ``boxes``, if given, receives per batch
        (box centres, lower and upper bounds of s / shell, box half-edge) for inspection.
        """
        from gv.format.layout import BRICK, EMPTY, TERMINAL
        from gv.tools.noise import NOISE_GRADIENT_BOUND, FractalParams, to_fixed

        p = self.params
        r = self.edge(level) / (2 * SUB)
        w = np.abs(self.fine_weights.astype(np.float64))
        n_whole = int(np.count_nonzero(octave_fades(p, self.voxel(level)) >= 1.0))
        lattice_r = 3 * r * p.frequency * 2.0 ** np.arange(len(w))
        grad = np.concatenate([[0.0], np.cumsum(w * NOISE_GRADIENT_BOUND * lattice_r)])
        spread = grad + np.concatenate([self._fine_tails[: len(w)].astype(np.float64), [0.0]])
        n = int(np.argmin(spread[: n_whole + 1])) if p.amplitude > 0 else 0
        f_r = spread[n] + 1e-5  # + the float32 error of f_n(c), see tools/noise.tails
        sdf_r = self.shape.bound_lipschitz * math.sqrt(3) * r
        offsets = (np.stack(np.meshgrid(*[np.arange(SUB)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5) / SUB
        ev = None
        if n > 0:
            ev = self._evaluator(self.ctx, FractalParams(seed=p.noise.seed, octaves=n), weights=self.fine_weights[:n])
        edge = self.edge(level)

        def prepare(c: np.ndarray):  # NumPy releases the GIL: chunks overlap on worker threads
            centres = self.origin + (c[:, None, :] + offsets[None]) * edge
            fixed = to_fixed(centres.reshape(-1, 3) * p.frequency) if ev is not None else None
            return centres, self.shape.distance(centres), fixed

        def evaluated(prepared):  # the noise at the centres, on the device, from this thread
            for centres, sdf, fixed in prepared:
                f_c = ev.points(fixed, 0).value.reshape(sdf.shape) if ev is not None else np.zeros(sdf.shape)
                yield centres, sdf, f_c

        def decide(item):  # on worker threads too
            centres, sdf, f_c = item
            s_lo = sdf - sdf_r - p.amplitude * (f_c + f_r)
            s_hi = sdf + sdf_r - p.amplitude * (f_c - f_r)
            empty, core = np.all(s_lo >= p.shell, axis=1), np.all(s_hi <= 0.0, axis=1)
            kinds = np.where(empty, EMPTY, np.where(core, TERMINAL, BRICK))
            return kinds, ((centres, s_lo / p.shell, s_hi / p.shell, r) if boxes is not None else None)

        step = self.classify_nodes
        chunks = (coords[start : start + step] for start in range(0, len(coords), step))
        parts = []
        for chunk_kinds, box in self._in_order(decide, evaluated(self._in_order(prepare, chunks))):
            parts.append(chunk_kinds)
            if boxes is not None:
                boxes.append(box)
        kinds = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
        if ev is not None:
            stat = self.timer.stats["node_bounds"]
            for _, launches, seconds in ev.timer.report():
                stat.launches += launches
                stat.seconds += seconds
        return kinds

    def _in_order(self, fn, items):
        """``fn`` of each item, in order, at most ``workers`` computed ahead on worker threads
        (none for a Python-callable shape, which need not be thread-safe)."""
        if self.workers == 0 or self.shape.code < 0:
            yield from map(fn, items)
            return
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.workers, thread_name_prefix="gv-bounds")
        ahead: deque = deque()
        for item in items:
            ahead.append(self._pool.submit(fn, item))
            if len(ahead) > self.workers:
                yield ahead.popleft().result()
        while ahead:
            yield ahead.popleft().result()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    # -- bricks -----------------------------------------------------------------------------
    def shell_coords(
        self, level: int, coords: np.ndarray, pad: int = 0, weights: np.ndarray | None = None
    ) -> tuple[np.ndarray, int, int]:
        """s / shell on each node's brick lattice grown by ``pad`` voxels: (n, S, S, S) [z, y, x],
        plus the octaves evaluated and the octaves a plain sum would have taken.
        ``weights`` replaces the level's band-limited octave weights (benchmarks)."""
        parts = [
            self.launch_bricks(level, coords[start : start + BATCH_BRICKS], pad, weights).result()
            for start in range(0, len(coords), BATCH_BRICKS)
        ]
        if not parts:
            side = self.brick + 2 + 2 * pad
            return np.zeros((0, side, side, side), dtype=np.float32), 0, 0
        return np.concatenate([u for u, _, _ in parts]), sum(o for _, o, _ in parts), sum(n for _, _, n in parts)

    def launch_bricks(
        self, level: int, coords: np.ndarray, pad: int = 0, weights: np.ndarray | None = None
    ) -> PendingBricks:
        """Enqueue one batch (all of ``coords`` in one launch) and return without waiting, so
        the host can store the previous batch while the device computes this one."""
        cl = self._cl
        side = self.brick + 2 + 2 * pad
        nb = len(coords)
        shell_out, oct_out, n_oct, inputs = self._launch_field(level, coords, pad, weights)
        out = np.zeros((nb, side, side, side), dtype=np.float32)
        counts = np.zeros(nb * side**3, dtype=np.uint8)
        events = []
        if nb:
            events = [
                cl.enqueue_copy(self.ctx.queue, out, shell_out, is_blocking=False),
                cl.enqueue_copy(self.ctx.queue, counts, oct_out, is_blocking=False),
            ]
        return PendingBricks(self, out, counts, events, out.size * n_oct, (inputs, shell_out, oct_out))

    def launch_encoded(self, level: int, coords: np.ndarray, pad: int, encoder) -> tuple[PendingEncoded, int]:
        """Enqueue one batch computed and encoded on the device (tools/hypertexture_encode.py):
        (its PendingEncoded, the octaves a plain sum would have taken)."""
        side = self.brick + 2 + 2 * pad
        shell_out, oct_out, n_oct, inputs = self._launch_field(level, coords, pad, None)
        pending = encoder.launch(shell_out, oct_out, len(coords), pad)
        pending.keep_alive += (inputs, shell_out, oct_out)
        return pending, len(coords) * side**3 * n_oct

    def _launch_field(self, level: int, coords: np.ndarray, pad: int, weights: np.ndarray | None):
        """Enqueue the field kernel: (shell coordinate buffer, octave count buffer, octaves
        of the level's sum, input buffers to keep alive)."""
        from gv.tools.noise import to_fixed

        cl, p = self._cl, self.params
        side = self.brick + 2 + 2 * pad
        voxel = self.voxel(level)
        first = self.origin + coords * self.edge(level) + (0.5 - 1 - pad) * voxel  # voxel (0,0,0)
        noise_buf, n_oct = self._noise_buffer(level, weights)
        amplitude = p.amplitude if n_oct else 0.0
        nb = len(coords)
        world = np.zeros((nb, 4), dtype=np.float32)
        world[:, :3] = first
        noise_origin = np.ascontiguousarray(to_fixed(first * p.frequency))
        if self.shape.code < 0:
            t = np.arange(side) * voxel
            z, y, x = np.meshgrid(t, t, t, indexing="ij")
            grid = np.stack([x, y, z], axis=-1)
            sdf = self.shape.distance(first[:, None, None, None, :] + grid[None]).astype(np.float32)
        else:
            sdf = np.zeros(1, dtype=np.float32)
        mf = cl.mem_flags
        bufs = [
            cl.Buffer(self.ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=a)
            for a in (world, noise_origin, np.ascontiguousarray(sdf))
        ]
        shell_out = cl.Buffer(self.ctx.context, mf.READ_WRITE, max(nb, 1) * side**3 * 4)
        oct_out = cl.Buffer(self.ctx.context, mf.READ_WRITE, max(nb, 1) * side**3)
        if nb:
            items = -(-(side**3) // SIMD_LANES) if self.field_kernel == SIMD_KERNEL else side**3
            self.timer.launch(
                f"hypertexture_bricks_{side}", self._kernel, (items, nb), None,
                noise_buf, np.int32(self.shape.code), self.shape.device_dims(),
                np.float32(amplitude), np.float32(p.shell), np.int32(p.noise.switches),
                np.int32(side), np.float32(voxel), np.uint64(to_fixed(np.array([voxel * p.frequency]))[0]),
                *bufs, shell_out, oct_out,
            )  # fmt: skip
        return shell_out, oct_out, n_oct, bufs

    def brick_channels(self, u: np.ndarray, pad: int) -> dict[str, np.ndarray]:
        """Channel arrays of the bricks, stacked, from shell coordinates grown by ``pad`` (1 with normals)."""
        density = transfer(u)
        inner = (slice(None),) + (slice(pad, u.shape[1] - pad),) * 3
        out = {"density": density[inner], "color": colour(self.params, u[inner])}
        if self.params.normals:
            gz, gy, gx = np.gradient(density, axis=(1, 2, 3))
            g = -np.stack([gx, gy, gz], axis=-1)[inner]
            norm = np.linalg.norm(g, axis=-1, keepdims=True)
            out["normal"] = np.where(norm > 1e-6, g / np.maximum(norm, 1e-12), 0.0).astype(np.float32)
        return out


def bake(
    ctx,
    params: HypertextureParams,
    path,
    *,
    shape: Shape | None = None,
    depth: int | None = None,
    codec: str = "zstd",
    progress=None,
    provenance: dict | None = None,
    memory_mb: int = DEFAULT_MEMORY_MB,
    workers: int = DEFAULT_WORKERS,
    views: tuple[View, ...] = (),
    only=None,
) -> BakeSummary:
    """Bake to ``path`` (atomic: nothing is left there on failure). ``progress(level,
    done, total)`` is called as each level's bricks are computed; ``provenance`` adds keys
    to the file's provenance block. ``memory_mb`` bounds the working memory (see
    tools/bake_budget.py; a budget too small is refused before anything is written);
    ``workers`` threads compress bricks and prepare node bounds: the bytes do not depend on it.
    ``views``, if given, refine each node only to the level its nearest view resolves
    (View.levels), ``depth`` still the deepest; elsewhere coarser bricks are leaves.
    ``only(level, coords)``, if given, says before each level which of its nodes to bake (a
    boolean mask); the others are stored empty, so that tools/split_bake.py can bake a file's
    subtrees in parts."""
    import os
    import time

    from gv.format.builder import OctreeBuilder
    from gv.format.channels import COLOR, DENSITY, NORMAL, BrickLayout
    from gv.params import to_dict
    from gv.tools.bake_budget import MAX_BATCH_BRICKS_GPU, MemoryPlan
    from gv.tools.hypertexture_encode import DeviceEncoder
    from gv.tools.noise import NOISE_BOUND
    from gv.version import __version__

    t0 = time.perf_counter()
    channels = (DENSITY, COLOR, NORMAL) if params.normals else (DENSITY, COLOR)
    layout = BrickLayout(params.brick, 1, channels)
    pad = 1 if params.normals else 0
    host_sdf = (shape or params.base_shape()).code < 0
    max_batch = MAX_BATCH_BRICKS_GPU if ctx.info.kind == "gpu" else MAX_BATCH_BRICKS
    plan = MemoryPlan.for_bake(memory_mb, layout, pad, workers, host_sdf, max_batch)
    baker = HypertextureBaker(ctx, params, shape, depth, workers=workers, classify_nodes=plan.classify_nodes)
    encoder = DeviceEncoder(ctx, layout, colour_map(params), baker.timer)
    summary = BakeSummary(str(path), baker.depth, [])
    summary.memory = {"budget_mb": plan.budget_mb, "batch_bricks": plan.batch_bricks}
    try:
        with OctreeBuilder(
            path,
            layout,
            origin=tuple(baker.origin),
            size=baker.size,
            codec=codec,
            workers=workers,
            max_pending_bytes=plan.pending_bytes,
        ) as builder:
            nodes = np.array([builder.root])
            coords = np.zeros((1, 3), dtype=np.int64)
            for level in range(baker.depth + 1):
                stats = LevelStats()
                summary.levels.append(stats)
                if only is not None:  # a part of a split bake: the other nodes are another part's
                    keep = np.asarray(only(level, coords), dtype=bool)
                    builder.set_empties(nodes[~keep])
                    nodes, coords = nodes[keep], coords[keep]
                nodes, coords = _bake_level(baker, builder, encoder, level, nodes, coords, plan, stats, progress, views)
            provenance = {
                "tool": "gv-bake hypertexture",
                "gv_version": __version__,
                "params": to_dict(params) if shape is None else {**to_dict(params), "shape": "python callable"},
                "depth": baker.depth,
                "noise_bound": NOISE_BOUND,
                "codec": codec,
                **({"views": [vars(v) for v in views]} if views else {}),
                **(provenance or {}),  # what the caller knows of the shape (e.g. the mesh it came from)
            }
            summary.memory["peak_queued_mb"] = builder.peak_pending_bytes / 2**20
            out = builder.finish(provenance=provenance)
    finally:
        baker.close()
    summary.seconds = time.perf_counter() - t0
    summary.kernels = baker.timer.report()
    summary.bytes = os.path.getsize(out)
    summary.path = str(out)
    return summary


def _bake_level(baker, builder, encoder, level, nodes, coords, plan, stats, progress, views=()):
    """Decide one level's nodes; returns the next level's (nodes, coords)."""
    from gv.format.layout import BRICK, EMPTY, TERMINAL

    params = baker.params
    pad = 1 if params.normals else 0
    core = {"density": 1.0, "color": colour(params, np.zeros(()))}
    kinds = baker.classify(level, coords) if len(coords) else np.zeros(0, dtype=np.int64)
    builder.set_empties(nodes[kinds == EMPTY])
    builder.set_terminals(nodes[kinds == TERMINAL], core)
    stats.empty, stats.terminal = int((kinds == EMPTY).sum()), int((kinds == TERMINAL).sum())
    shell = np.flatnonzero(kinds == BRICK)
    del kinds
    size = plan.batch_bricks
    next_nodes, next_coords = [], []
    batches = [shell[s : s + size] for s in range(0, len(shell), size)]
    pending = baker.launch_encoded(level, coords[batches[0]], pad, encoder) if batches else None
    last = level == baker.depth
    for k, batch in enumerate(batches):
        # Keep the device busy on the next batch while this one is stored.
        current = pending
        if k + 1 < len(batches):
            pending = baker.launch_encoded(level, coords[batches[k + 1]], pad, encoder)
        assert current is not None
        done, plain = current[0].result(), current[1]
        stats.octaves += done.octaves
        stats.plain_octaves += plain
        stats.voxels += len(batch) * (params.brick + 2 + 2 * pad) ** 3
        # A leaf (the deepest level, or as deep as every view needs) that is constant
        # (border included) interpolates to that constant everywhere: storing it as
        # empty/terminal loses nothing.
        leaf = np.full(len(batch), last)
        if views and not last:
            lo = baker.origin + coords[batch] * baker.edge(level)
            edge = np.full(len(batch), baker.edge(level))
            need = np.max([v.levels(lo, edge, baker.half_side, params.brick) for v in views], axis=0)
            leaf = need <= level
        void = done.void & leaf
        solid = done.core & leaf & ~void
        stored = ~(void | solid)
        builder.set_empties(nodes[batch][void])
        builder.set_terminals(nodes[batch][solid], core)
        builder.set_encoded_bricks(nodes[batch][stored], done.select(stored))
        del done, current
        stats.empty_sampled += int(void.sum())
        stats.terminal_sampled += int(solid.sum())
        stats.brick += int(stored.sum())
        if not last:
            children = builder.subdivide_many(nodes[batch][stored & ~leaf]).reshape(-1)
            next_nodes.append(children)
            next_coords.append(builder.coords_many(children))
        if progress:
            progress(level, k * size + len(batch), len(shell))
    if progress and not len(shell):
        progress(level, 0, 0)
    nodes = np.concatenate(next_nodes) if next_nodes else np.zeros(0, dtype=np.int64)
    coords = np.concatenate(next_coords) if next_coords else np.zeros((0, 3), dtype=np.int64)
    return nodes, coords
