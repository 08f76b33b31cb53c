"""Fractal gradient noise with interval early termination (BRIEF item 3, seed section 4).

Two implementations of the same function: the OpenCL one in ``kernels/noise.h`` (used by
the bake) and the NumPy reference here (float64 arithmetic on the very same integer
lattice: same permutation, same per-octave offsets, same 24-bit cell fractions), which the
tests hold the device to.

Positions are Q8.56 fixed point (``to_fixed``): the lattice has period 256, so x mod 256 is
all that matters at every octave and 2^i * x is a shift, exact up to the 32nd octave and at
any distance from the origin. Float32 positions would band past 2^i * x ~ 2^23.

Amplitude bound (the ``a`` of the seed), proven, hash-independent. Improved noise at cell
fraction t is sum_c w_c(t) * (g_c . d_c(t)) over the 8 corners c, with w_c >= 0 the fade
products (sum_c w_c = 1), d_c = t - c, and g_c one of Perlin's edge gradients, whose dot
product with d is at most the sum of the two largest |d_k|. So for every permutation

    |noise(t)| <= A(t) = sum_c w_c(t) * (sum of the two largest |d_c,k(t)|).

A is symmetric under t_k -> 1 - t_k, so its maximum over [0, 1/2]^3 is its maximum over the
cell. Each partial derivative of A is at most 8.5 (sum_c |dw_c/dt_k| = 2 |fade'| <= 3.75,
times two-largest-sum <= 2, plus sum_c w_c * 1), so on a box of half-width h, A <= A(centre)
+ 3 * 8.5 * h. A branch-and-bound over boxes of [0, 1/2]^3 with that margin proves
A < 1.045 everywhere (tests/test_noise.py reruns it); the sampled maximum is 1.03635 at
t = (0.355, 0.4825, 0.5). Hence NOISE_BOUND = 1.045, 0.8% above the best-case gradient
choice, which the empirical test compares against the attained maximum.

Gradient bound (used by the bake to bound noise over a node from its centre):
|d noise / d t_k| <= sum_c |dw_c/dt_k| * (two-largest-sum) + sum_c w_c |g_c,k|, the second
sum <= 1; the same branch-and-bound (Lipschitz margin 3 * 32 * h from |fade''| <= 5.78)
proves the bound below 5, so |noise(x) - noise(y)| <= 5 * ||x - y||_1 in lattice units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gv.cl.structs import DeviceStruct
from gv.errors import GvInputError

MAX_OCTAVES = 32  # the Q8.56 shift keeps >= 24 fraction bits up to octave 32
NOISE_BOUND = 1.045  # |noise(x)| <= NOISE_BOUND for every x and seed (module docstring)
NOISE_GRADIENT_BOUND = 5.0  # |d noise / d x_k| <= this, per axis, in lattice units
MAX_INTERVALS = 4

CHECK_OUTSIDE = 1  # check 1 of the seed
CHECK_INSIDE = 2  # check 2 of the seed
FULL, BELOW, ABOVE, BETWEEN, INSIDE = 0, 1, 2, 3, 4
CLASS_NAMES = {FULL: "full", BELOW: "below", ABOVE: "above", BETWEEN: "between", INSIDE: "inside"}

_Q = 56  # fraction bits of a position
_U64 = np.uint64

NOISE_DTYPE = np.dtype(
    {
        "names": ["offset", "lo", "hi", "amp", "perm", "tail", "octaves", "flags"],
        "formats": [
            ("<u8", (3 * MAX_OCTAVES,)),
            ("<f4", (4,)),
            ("<f4", (4,)),
            ("<f4", (MAX_OCTAVES,)),
            ("u1", (256,)),
            ("<f4", (MAX_OCTAVES + 1,)),
            "<i4",
            "<i4",
        ],
        "offsets": [0, 768, 784, 800, 928, 1184, 1316, 1320],
        "itemsize": 1328,  # rounded up to the float4 alignment, as the C compiler does
    }
)
NOISE_STRUCT = DeviceStruct("gv_noise", "noise.h", NOISE_DTYPE)


@dataclass(frozen=True)
class FractalParams:
    """A fractal sum and its early-termination setup.

    ``intervals``: up to four (lower, upper) bounds of interest (infinite bounds allowed);
    with none, the sum is unwindowed and both checks are off whatever the switches say.
    """

    seed: int = 0
    octaves: int = 8
    persistence: float = 0.5
    intervals: tuple[tuple[float, float], ...] = ()
    check_outside: bool = True
    check_inside: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise GvInputError(f"noise seed must be a non-negative integer, got {self.seed!r}")
        if isinstance(self.octaves, bool) or not isinstance(self.octaves, int):
            raise GvInputError(f"octaves must be an integer, got {self.octaves!r}")
        if not 1 <= self.octaves <= MAX_OCTAVES:
            raise GvInputError(f"octaves must be in 1..{MAX_OCTAVES}, got {self.octaves}")
        p = float(self.persistence)
        if not (math.isfinite(p) and -1.0 < p < 1.0):
            raise GvInputError(f"persistence must be in ]-1, 1[, got {self.persistence!r}")
        if len(self.intervals) > MAX_INTERVALS:
            raise GvInputError(f"at most {MAX_INTERVALS} intervals, got {len(self.intervals)}")
        for pair in self.intervals:
            if len(pair) != 2 or any(math.isnan(float(b)) for b in pair) or pair[0] > pair[1]:
                raise GvInputError(f"an interval is (lower, upper) with lower <= upper, got {pair!r}")

    @property
    def switches(self) -> int:
        """The check flags as switched, whatever the intervals (callers with their own)."""
        return (CHECK_OUTSIDE if self.check_outside else 0) | (CHECK_INSIDE if self.check_inside else 0)

    @property
    def flags(self) -> int:
        """The check flags for this object's own intervals (none: unwindowed)."""
        return self.switches if self.intervals else 0

    def weights(self) -> np.ndarray:
        """amp[i] = p^i as the device sees it (float32)."""
        return (float(self.persistence) ** np.arange(self.octaves)).astype(np.float32)

    def max_abs(self) -> float:
        """The bound a * sum |p|^i on |f_N|."""
        return NOISE_BOUND * float(np.abs(self.weights().astype(np.float64)).sum())


def _splitmix64(state: int, count: int) -> list[int]:
    """A fixed PRNG (Steele et al. 2014) so a seed means the same noise everywhere."""
    mask = (1 << 64) - 1
    out = []
    for _ in range(count):
        state = (state + 0x9E3779B97F4A7C15) & mask
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        out.append(z ^ (z >> 31))
    return out


def permutation_and_offsets(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(perm uint8[256], offsets uint64[MAX_OCTAVES, 3]) of a seed (Fisher-Yates shuffle)."""
    stream = _splitmix64(seed, 255 + 3 * MAX_OCTAVES)
    perm = list(range(256))
    for i in range(255, 0, -1):
        j = stream[255 - i] % (i + 1)
        perm[i], perm[j] = perm[j], perm[i]
    offsets = np.array(stream[255:], dtype=_U64).reshape(MAX_OCTAVES, 3)
    return np.array(perm, dtype=np.uint8), offsets


def to_fixed(x: np.ndarray) -> np.ndarray:
    """float64 lattice coordinates -> Q8.56 of x mod 256 (uint64, same shape)."""
    x = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(x)):
        raise GvInputError("noise positions must be finite")
    m = np.mod(x, 256.0)
    m = np.where(m >= 256.0, 0.0, m)  # mod of a tiny negative number rounds up to 256
    cell = np.floor(m)
    frac_bits = np.floor((m - cell) * 2.0**_Q)  # m - cell is exact; < 2^56 fits in int64
    return (cell.astype(np.int64).astype(_U64) << _U64(_Q)) | frac_bits.astype(np.int64).astype(_U64)


def tails(weights: np.ndarray) -> np.ndarray:
    """tail[n] >= a * sum_{i>=n} |w_i| plus the device's float32 error, rounded up to float32.

    The margin covers each octave's float32 evaluation (a few ulp of values <= 2) and the
    rounding of every addition into |f| <= a * sum |w|: N * 2^-18 * (1 + a * sum |w|) is
    several times the worst case.
    """
    w = np.abs(np.asarray(weights, dtype=np.float64))
    n = len(w)
    total = NOISE_BOUND * w.sum()
    out = np.zeros(MAX_OCTAVES + 1, dtype=np.float64)
    suffix = NOISE_BOUND * np.cumsum(w[::-1])[::-1]
    out[:n] = suffix + n * 2.0**-18 * (1.0 + total)
    up = out.astype(np.float32)
    return np.where(up.astype(np.float64) < out, np.nextafter(up, np.float32(np.inf)), up)


def interval_bounds(intervals: tuple[tuple[float, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    """The two float4 of the seed; unused slots are the empty interval [+inf, -inf]."""
    lo = np.full(MAX_INTERVALS, np.inf, dtype=np.float32)
    hi = np.full(MAX_INTERVALS, -np.inf, dtype=np.float32)
    for k, (a, b) in enumerate(intervals):
        lo[k], hi[k] = a, b
    return lo, hi


def pack(params: FractalParams, weights: np.ndarray | None = None) -> np.ndarray:
    """The gv_noise struct for ``params``; ``weights`` overrides p^i (e.g. a faded last octave)."""
    w = params.weights() if weights is None else np.asarray(weights, dtype=np.float32)
    if not 1 <= len(w) <= MAX_OCTAVES:
        raise GvInputError(f"octaves must be in 1..{MAX_OCTAVES}, got {len(w)}")
    perm, offsets = permutation_and_offsets(params.seed)
    s = np.zeros(1, dtype=NOISE_DTYPE)
    s["offset"][0] = offsets.reshape(-1)
    s["lo"][0], s["hi"][0] = interval_bounds(params.intervals)
    s["amp"][0][: len(w)] = w
    s["perm"][0] = perm
    s["tail"][0] = tails(w)
    s["octaves"] = len(w)
    s["flags"] = params.flags
    return s


# ---- NumPy reference ------------------------------------------------------------------


def _fade(t: np.ndarray) -> np.ndarray:
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


def _grad(h: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    h = h & 15
    u = np.where(h < 8, x, y)
    v = np.where(h < 4, y, np.where((h == 12) | (h == 14), x, z))
    return np.where(h & 1, -u, u) + np.where(h & 2, -v, v)


def noise_fixed(perm: np.ndarray, ux: np.ndarray, uy: np.ndarray, uz: np.ndarray) -> np.ndarray:
    """Improved Perlin noise at Q8.56 positions, float64 (the lattice logic of noise.h)."""
    P = perm.astype(np.int64)
    cells = [(u >> _U64(_Q)).astype(np.int64) for u in (ux, uy, uz)]
    fr = [((u >> _U64(32)) & _U64(0xFFFFFF)).astype(np.float64) * 2.0**-24 for u in (ux, uy, uz)]
    X, Y, Z = cells
    x, y, z = fr
    u, v, w = _fade(x), _fade(y), _fade(z)
    A, B = P[X] + Y, P[(X + 1) & 255] + Y
    AA, AB = P[A & 255] + Z, P[(A + 1) & 255] + Z
    BA, BB = P[B & 255] + Z, P[(B + 1) & 255] + Z
    x1, y1, z1 = x - 1.0, y - 1.0, z - 1.0

    def lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
        return a + (b - a) * t

    nx00 = lerp(_grad(P[AA & 255], x, y, z), _grad(P[BA & 255], x1, y, z), u)
    nx10 = lerp(_grad(P[AB & 255], x, y1, z), _grad(P[BB & 255], x1, y1, z), u)
    nx01 = lerp(_grad(P[(AA + 1) & 255], x, y, z1), _grad(P[(BA + 1) & 255], x1, y, z1), u)
    nx11 = lerp(_grad(P[(AB + 1) & 255], x, y1, z1), _grad(P[(BB + 1) & 255], x1, y1, z1), u)
    return lerp(lerp(nx00, nx10, v), lerp(nx01, nx11, v), w)


def octave_values(struct: np.ndarray, q: np.ndarray) -> np.ndarray:
    """noise_i(x) for every octave i < N and point: (N, npoints) float64; q is (npoints, 3)."""
    s = struct[0]
    offsets = s["offset"].reshape(MAX_OCTAVES, 3)
    out = np.zeros((int(s["octaves"]), len(q)), dtype=np.float64)
    for i in range(out.shape[0]):
        shifted = [(q[:, k] << _U64(i)) + offsets[i, k] for k in range(3)]
        out[i] = noise_fixed(s["perm"], *shifted)
    return out


def fractal_reference(
    struct: np.ndarray, q: np.ndarray, flags: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(value, octaves computed, class) for Q8.56 points ``q`` (n, 3): gv_fractal in float64."""
    s = struct[0]
    flags = int(s["flags"]) if flags is None else flags
    n_oct = int(s["octaves"])
    w = s["amp"][:n_oct].astype(np.float64)
    partial = np.vstack([np.zeros(len(q)), np.cumsum(w[:, None] * octave_values(struct, q), axis=0)])
    lo, hi = s["lo"].astype(np.float64), s["hi"].astype(np.float64)
    tail = s["tail"].astype(np.float64)
    done = np.full(len(q), n_oct, dtype=np.int64)
    cls = np.full(len(q), FULL, dtype=np.int64)
    checking = np.full(len(q), bool(flags & (CHECK_OUTSIDE | CHECK_INSIDE)))
    stopped = np.zeros(len(q), dtype=bool)
    for n in range(n_oct):
        live = checking & ~stopped
        bmin, bmax = partial[n] - tail[n], partial[n] + tail[n]
        if flags & CHECK_OUTSIDE:
            miss = np.all((bmax[:, None] < lo) | (bmin[:, None] > hi), axis=1) & live
            below, above = bmax < lo.min(), bmin > hi.max()
            cls[miss] = np.where(below, BELOW, np.where(above, ABOVE, BETWEEN))[miss]
            done[miss] = n
            stopped |= miss
            live &= ~miss
        if flags & CHECK_INSIDE:
            inside = np.any((bmin[:, None] >= lo) & (bmax[:, None] <= hi), axis=1) & live
            cls[inside] = INSIDE
            checking &= ~inside
    value = partial[done, np.arange(len(q))]
    return value, done, cls


# ---- OpenCL ---------------------------------------------------------------------------


@dataclass(frozen=True)
class NoiseResult:
    value: np.ndarray  # float32: f_N, or f_n where check 1 stopped at octave n
    octaves: np.ndarray  # uint8: octaves computed
    cls: np.ndarray  # uint8: FULL / BELOW / ABOVE / BETWEEN / INSIDE


SPACE_ENV = "GV_NOISE_SPACE"  # "constant" or "global": where kernels read the gv_noise struct


def noise_defines(ctx, space: str | None = None) -> dict[str, str]:
    """Build defines placing the gv_noise struct in constant or global memory (noise.h).

    Default: ``$GV_NOISE_SPACE``, else constant memory on CPUs and global memory on GPUs,
    whose constant caches serialise the permutation's data-dependent reads.
    """
    import os

    space = space or os.environ.get(SPACE_ENV) or ("global" if ctx.info.kind == "gpu" else "constant")
    if space not in ("constant", "global"):
        raise GvInputError(f"{SPACE_ENV} must be 'constant' or 'global', got {space!r}")
    return {"GV_NOISE_AS": f"__{space}"}


class NoiseEvaluator:
    """Evaluates one FractalParams on an OpenCL device (kernels/noise.cl)."""

    def __init__(self, ctx, params: FractalParams, weights: np.ndarray | None = None, space: str | None = None) -> None:
        import pyopencl as cl

        from gv.cl.programs import build
        from gv.cl.timing import KernelTimer

        self._cl = cl
        self.ctx = ctx
        self.params = params
        self.struct = pack(params, weights)
        program = build(ctx, "noise.cl", noise_defines(ctx, space))
        self._points_kernel = cl.Kernel(program, "gv_noise_points")
        self._grid_kernel = cl.Kernel(program, "gv_noise_grid")
        self.timer = KernelTimer(ctx.queue)
        mf = cl.mem_flags
        self._struct_buf = cl.Buffer(ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=self.struct)

    def _outputs(self, count: int):
        mf = self._cl.mem_flags
        return [self._cl.Buffer(self.ctx.context, mf.WRITE_ONLY, max(count, 1) * size) for size in (4, 1, 1)]

    def _read(self, bufs, shape: tuple[int, ...]) -> NoiseResult:
        self.timer.collect()
        count = int(np.prod(shape))
        host = [np.zeros(count, dtype=t) for t in (np.float32, np.uint8, np.uint8)]
        for h, b in zip(host, bufs, strict=True):
            if count:
                self._cl.enqueue_copy(self.ctx.queue, h, b)
        self.ctx.queue.finish()
        return NoiseResult(*(h.reshape(shape) for h in host))

    def points(self, xyz: np.ndarray, flags: int | None = None) -> NoiseResult:
        """f_N at points (n, 3) in lattice units (float64, or Q8.56 uint64 from to_fixed)."""
        xyz = np.asarray(xyz)
        q = xyz if xyz.dtype == np.uint64 else to_fixed(xyz)
        q = np.ascontiguousarray(q.reshape(-1, 3))
        count = len(q)
        mf = self._cl.mem_flags
        pos = self._cl.Buffer(self.ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=q) if count else None
        outs = self._outputs(count)
        if count:
            kernel = self._points_kernel
            flags = self.struct["flags"][0] if flags is None else flags
            gsize = ((count + 63) // 64 * 64,)
            self.timer.launch(
                "noise_points",
                kernel,
                gsize,
                None,
                self._struct_buf,
                pos,
                np.int32(count),
                np.int32(flags),
                *outs,
            )
        return self._read(outs, (count,))

    def grid(self, origin, step, shape: tuple[int, int, int], flags: int | None = None) -> NoiseResult:
        """f_N at origin + (i, j, k) * step, shape (nx, ny, nz); arrays come back [k, j, i].

        origin and step are lattice units (float64) or Q8.56 (uint64, as from to_fixed).
        """
        nx, ny, nz = (int(n) for n in shape)
        if min(nx, ny, nz) < 1:
            raise GvInputError(f"grid shape must be positive, got {shape}")
        o, s = (np.asarray(v).reshape(3) for v in (origin, step))
        o, s = (v if v.dtype == np.uint64 else to_fixed(v) for v in (o, s))
        outs = self._outputs(nx * ny * nz)
        flags = self.struct["flags"][0] if flags is None else flags
        self.timer.launch(
            "noise_grid",
            self._grid_kernel,
            (nx, ny, nz),
            None,
            self._struct_buf,
            *(_U64(v) for v in o),
            *(_U64(v) for v in s),
            np.int32(nx),
            np.int32(ny),
            np.int32(nz),
            np.int32(flags),
            *outs,
        )
        return self._read(outs, (nz, ny, nx))
