"""Fractal noise: device vs NumPy reference, golden values, the proven bound, far/deep
positions, and early termination never deciding wrongly.

Golden arrays: regenerate with ``GV_REGEN_GOLDEN=1 pytest tests/test_noise.py`` (written
from the float64 reference, then every run checks both implementations against them).
"""

from __future__ import annotations

import itertools
import math
import os
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from gv.errors import GvInputError
from gv.tools import noise as N

GOLDEN = Path(__file__).parent / "data" / "noise_golden.npz"
REGEN = os.environ.get("GV_REGEN_GOLDEN") == "1"

# Device float32 vs float64 reference, same lattice: a few ulp per octave, summed.
VALUE_TOL = 2e-5
# Decisions may differ between float32 and float64 only this close to an interval bound.
DECISION_TOL = 1e-4

CONFIGS = [
    N.FractalParams(seed=1, octaves=8, persistence=0.5, intervals=((-0.1, 0.2),)),
    N.FractalParams(seed=2, octaves=24, persistence=-0.7, intervals=((-1.0, -0.3), (0.1, 0.15))),
    N.FractalParams(seed=3, octaves=12, persistence=0.9, intervals=((-math.inf, -2.0), (0.0, 0.5), (3.0, math.inf))),
    N.FractalParams(seed=4, octaves=32, persistence=0.3, intervals=((0.2, 0.25), (0.3, 0.35), (0.4, 0.45), (0.5, 0.9))),
]


def random_points(n: int, scale: float, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-scale, scale, (n, 3))


def test_struct_layout(ctx):
    N.NOISE_STRUCT.check(ctx)


# ---- amplitude bound ------------------------------------------------------------------


def _fade(t):
    return t * t * t * (t * (t * 6 - 15) + 10)


def _dfade(t):
    return 30 * t * t * (t - 1) ** 2


_CORNERS = np.array(list(itertools.product((0, 1), repeat=3)), dtype=float)


def _corner_terms(t):
    for c in _CORNERS:
        d = np.sort(np.abs(t - c), axis=-1)
        weights = np.where(c == 1, _fade(t), 1 - _fade(t))
        yield c, weights, d[..., 1] + d[..., 2]


def amplitude_majorant(t):
    """A(t) of the tools.noise docstring: sum_c w_c * (two largest |d_c,k|)."""
    return sum(np.prod(w, axis=-1) * h for _, w, h in _corner_terms(t))


def gradient_majorant(t):
    """Bound on |d noise / d t_0|: sum_c |dw_c/dt_0| * (two largest |d_c,k|) + 1."""
    total = 1.0
    for _, w, h in _corner_terms(t):
        total = total + _dfade(t[..., 0]) * np.prod(w[..., 1:], axis=-1) * h
    return total


def proves_below(f, lipschitz: float, claimed: float, sorted_axes: bool = False, max_boxes: int = 4_000_000) -> bool:
    """Branch and bound over cubes of [0, 1/2]^3: True once every cube's upper bound
    f(centre) + lipschitz * 3 * half_width is at most ``claimed``. ``sorted_axes``: f is
    symmetric under axis permutations, so only cubes meeting t0 <= t1 <= t2 matter."""
    n = 16
    g = (np.arange(n) + 0.5) * 0.5 / n
    centres = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    half = 0.25 / n
    children = np.array(list(itertools.product((-1, 1), repeat=3)), dtype=float)
    while len(centres):
        v = f(centres)
        if v.max() > claimed:
            return False
        keep = v + lipschitz * 3 * half > claimed
        if sorted_axes:
            keep &= (centres[:, 0] <= centres[:, 1] + 2 * half) & (centres[:, 1] <= centres[:, 2] + 2 * half)
        centres = centres[keep]
        half /= 2
        centres = (centres[:, None, :] + children[None] * half).reshape(-1, 3)
        assert len(centres) <= max_boxes, "bound too tight for this proof budget"
    return True


def test_amplitude_bound_is_proven():
    assert proves_below(amplitude_majorant, 8.5, N.NOISE_BOUND, sorted_axes=True)
    # ...and is not loose: the majorant itself reaches 1.0363 (the docstring's point).
    assert amplitude_majorant(np.array([0.355, 0.4825, 0.5])) > 0.99 * N.NOISE_BOUND


def test_gradient_bound_is_proven():
    assert proves_below(gradient_majorant, 32.0, N.NOISE_GRADIENT_BOUND)


def test_bound_holds_and_is_attained(ctx):
    """Random points never exceed a; the worst-case fraction in every one of the 256^3
    cells gets within 2% of a (so early termination is not throwing speed away)."""
    for seed in (0, 7):
        ev = N.NoiseEvaluator(ctx, N.FractalParams(seed=seed, octaves=1))
        r = ev.points(random_points(400_000, 300.0, seed))
        assert np.abs(r.value).max() <= N.NOISE_BOUND
        offset = ev.struct["offset"][0][:3]
        origin = N.to_fixed(np.array([0.355, 0.4825, 0.5])) - offset
        g = ev.grid(origin, np.ones(3), (256, 256, 256), flags=0)
        assert np.abs(g.value).max() <= N.NOISE_BOUND
        assert np.abs(g.value).max() >= 0.98 * N.NOISE_BOUND


def test_gradient_bound_on_samples(ctx):
    ev = N.NoiseEvaluator(ctx, N.FractalParams(seed=5, octaves=1))
    x = random_points(100_000, 50.0, 5)
    h = 1e-4
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = h
        slope = (ev.points(x + step).value.astype(np.float64) - ev.points(x).value) / h
        assert np.abs(slope).max() <= N.NOISE_GRADIENT_BOUND


# ---- device vs reference ----------------------------------------------------------------


@pytest.mark.parametrize("params", CONFIGS, ids=lambda p: f"N{p.octaves}p{p.persistence}")
def test_device_matches_reference(ctx, params):
    ev = N.NoiseEvaluator(ctx, params)
    q = N.to_fixed(random_points(4000, 40.0, params.seed))
    tail = ev.struct["tail"][0].astype(np.float64)
    lo, hi = (ev.struct[k][0].astype(np.float64) for k in ("lo", "hi"))
    for flags in (0, N.CHECK_OUTSIDE, N.CHECK_INSIDE, N.CHECK_OUTSIDE | N.CHECK_INSIDE):
        dev = ev.points(q, flags)
        val, done, cls = N.fractal_reference(ev.struct, q, flags)
        same = (dev.octaves == done) & (dev.cls == cls)
        assert np.abs(dev.value[same] - val[same]).max() <= VALUE_TOL
        # Disagreements: only where float32 and float64 straddle a decision threshold.
        assert (~same).mean() <= 1e-3
        for k in np.flatnonzero(~same):
            n = min(int(dev.octaves[k]), int(done[k]))
            partial = N.fractal_reference(ev.struct, q[k : k + 1], 0)
            f_n = np.cumsum(N.octave_values(ev.struct, q[k : k + 1])[:, 0] * ev.struct["amp"][0][: params.octaves])
            f_n = np.concatenate([[0.0], f_n])[n : n + 2]
            gaps = np.abs(np.subtract.outer(np.concatenate([f_n - tail[n], f_n + tail[n]]), np.concatenate([lo, hi])))
            assert np.nanmin(gaps) <= DECISION_TOL, (k, partial)


def test_golden_values(ctx):
    rng = np.random.default_rng(1234)
    x = np.concatenate([rng.uniform(-3, 3, (96, 3)), rng.uniform(-1e5, 1e5, (32, 3))])
    q = N.to_fixed(x)
    configs = CONFIGS[:2]
    if REGEN:
        ref = [N.fractal_reference(N.pack(p), q, 0)[0].astype(np.float32) for p in configs]
        GOLDEN.parent.mkdir(exist_ok=True)
        np.savez_compressed(GOLDEN, x=x, values=np.stack(ref))
    golden = np.load(GOLDEN)
    np.testing.assert_array_equal(golden["x"], x)
    for k, p in enumerate(configs):
        dev = N.NoiseEvaluator(ctx, p).points(q, 0).value
        ref = N.fractal_reference(N.pack(p), q, 0)[0]
        np.testing.assert_allclose(ref, golden["values"][k], rtol=0, atol=1e-6)
        np.testing.assert_allclose(dev, golden["values"][k], rtol=0, atol=VALUE_TOL)


# ---- far from the origin, deep octaves -------------------------------------------------


def perlin_exact(perm: np.ndarray, coords: list[Fraction]) -> float:
    """Ken Perlin's reference improved noise at an exact rational position (no fixed point)."""
    P = [int(v) for v in perm] * 2
    cells = [math.floor(c) for c in coords]
    X, Y, Z = (c & 255 for c in cells)
    x, y, z = (float(c - f) for c, f in zip(coords, cells, strict=True))
    u, v, w = _fade(x), _fade(y), _fade(z)

    def grad(h, a, b, c):
        h &= 15
        s = a if h < 8 else b
        t = b if h < 4 else (a if h in (12, 14) else c)
        return (-s if h & 1 else s) + (-t if h & 2 else t)

    def lerp(t, a, b):
        return a + t * (b - a)

    A, B = P[X] + Y, P[X + 1] + Y
    AA, AB, BA, BB = P[A] + Z, P[A + 1] + Z, P[B] + Z, P[B + 1] + Z
    return lerp(
        w,
        lerp(
            v,
            lerp(u, grad(P[AA], x, y, z), grad(P[BA], x - 1, y, z)),
            lerp(u, grad(P[AB], x, y - 1, z), grad(P[BB], x - 1, y - 1, z)),
        ),
        lerp(
            v,
            lerp(u, grad(P[AA + 1], x, y, z - 1), grad(P[BA + 1], x - 1, y, z - 1)),
            lerp(u, grad(P[AB + 1], x, y - 1, z - 1), grad(P[BB + 1], x - 1, y - 1, z - 1)),
        ),
    )


def single_octave_weights(octave: int) -> np.ndarray:
    w = np.zeros(octave + 1, dtype=np.float32)
    w[octave] = 1.0
    return w


def test_octave_24_at_1e5_matches_exact_arithmetic(ctx):
    """Octave 24 at |x| ~ 1e5 (2^24 * x ~ 1.7e12) against exact rational arithmetic."""
    params = N.FractalParams(seed=9, octaves=25)
    ev = N.NoiseEvaluator(ctx, params, weights=single_octave_weights(24))
    x = 1e5 + random_points(60, 1.0, 9)
    dev = ev.points(x, 0).value
    perm, offsets = N.permutation_and_offsets(9)
    for k in range(len(x)):
        coords = [Fraction(float(x[k, a])) * 2**24 + Fraction(int(offsets[24, a]), 2**56) for a in range(3)]
        # The device keeps 24 fraction bits: 5 * 3 * 2^-24 from the gradient bound, plus float32.
        assert abs(dev[k] - perlin_exact(perm, coords)) <= 1e-5


def test_no_banding_or_collapse_far_and_deep(ctx):
    params = N.FractalParams(seed=11, octaves=25)
    deep = N.NoiseEvaluator(ctx, params, weights=single_octave_weights(24))
    near = N.NoiseEvaluator(ctx, params, weights=single_octave_weights(0))
    far_points = 1e5 + random_points(200_000, 1e3, 11)
    var_deep = deep.points(far_points, 0).value.astype(np.float64).var()
    var_near = near.points(random_points(200_000, 100.0, 12), 0).value.astype(np.float64).var()
    assert 0.8 < var_deep / var_near < 1.25
    # 16 samples per octave-24 cell along x at 1e5: a smooth, non-constant curve (float32
    # positions would give one constant value here).
    line = np.zeros((4096, 3))
    line[:, 0] = 1e5 + np.arange(4096) * 2.0**-28
    line[:, 1:] = (1e5 + 0.3, -1e5 + 0.7)
    v = deep.points(line, 0).value.astype(np.float64)
    assert len(np.unique(v)) > 0.9 * len(v)
    assert np.abs(np.diff(v)).max() <= N.NOISE_GRADIENT_BOUND / 16 * 1.01
    assert v.std() > 0.1


def test_bound_of_the_sum_at_24_octaves_far(ctx):
    for p in (0.9, -0.9):
        params = N.FractalParams(seed=13, octaves=24, persistence=p)
        r = N.NoiseEvaluator(ctx, params).points(
            1e5 * np.sign(random_points(100_000, 1, 3)) + random_points(100_000, 5.0, 4), 0
        )
        assert np.abs(r.value).max() <= params.max_abs()
        assert r.value.std() > 0.3  # |p| = 0.9 keeps the high octaves alive


# ---- early termination ------------------------------------------------------------------


def _in_any(v, lo, hi):
    return np.any((v[:, None] >= lo) & (v[:, None] <= hi), axis=1)


@pytest.mark.parametrize("params", CONFIGS, ids=lambda p: f"N{p.octaves}p{p.persistence}")
def test_early_termination_never_decides_wrongly(ctx, params):
    ev = N.NoiseEvaluator(ctx, params)
    origin = np.array([0.25, -3.5, 7.0]) + params.seed
    step = np.full(3, 1.0 / 37.0)
    full = ev.grid(origin, step, (48, 48, 48), flags=0)
    one = ev.grid(origin, step, (48, 48, 48), flags=N.CHECK_OUTSIDE)
    both = ev.grid(origin, step, (48, 48, 48), flags=N.CHECK_OUTSIDE | N.CHECK_INSIDE)
    lo, hi = (ev.struct[k][0].astype(np.float64) for k in ("lo", "hi"))
    tail = ev.struct["tail"][0].astype(np.float64)
    f = full.value.ravel().astype(np.float64)
    assert np.all(full.octaves == params.octaves) and np.all(full.cls == N.FULL)
    for r in (one, both):
        c, v, n = r.cls.ravel(), r.value.ravel().astype(np.float64), r.octaves.ravel()
        assert np.all(np.abs(f - v) <= tail[n])  # the range [f_n - D, f_n + D] holds f_N
        assert np.all(f[c == N.BELOW] < lo.min())
        assert np.all(f[c == N.ABOVE] > hi.max())
        assert not np.any(_in_any(f[c == N.BETWEEN], lo, hi))
        assert np.all(n[c == N.FULL] == params.octaves)
    # Check 2 finishes the sum: exactly the full value, really inside an interval.
    inside = both.cls.ravel() == N.INSIDE
    assert inside.any()
    np.testing.assert_array_equal(both.value.ravel()[inside], full.value.ravel()[inside])
    assert np.all(_in_any(f[inside], lo, hi))
    # The class agrees with the full sum wherever a decision was taken.
    stopped = one.cls.ravel() != N.FULL
    assert stopped.any() and one.octaves.mean() < params.octaves


def test_narrow_window_saves_octaves(ctx):
    params = N.FractalParams(seed=0, octaves=16, persistence=0.5, intervals=((0.3, 0.32),))
    r = N.NoiseEvaluator(ctx, params).grid((0.1, 0.2, 0.3), np.full(3, 0.05), (64, 64, 16))
    assert r.octaves.mean() < 4  # most points leave after a couple of octaves


def test_no_intervals_means_unwindowed():
    assert N.FractalParams(octaves=4, intervals=()).flags == 0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"persistence": 1.0},
        {"persistence": -1.0},
        {"persistence": float("nan")},
        {"octaves": 33},
        {"octaves": 0},
        {"seed": -1},
        {"intervals": ((0.0, 1.0),) * 5},
        {"intervals": ((1.0, 0.0),)},
    ],
)
def test_bad_parameters(kwargs):
    with pytest.raises(GvInputError):
        N.FractalParams(**kwargs)


def test_positions_must_be_finite():
    with pytest.raises(GvInputError):
        N.to_fixed(np.array([0.0, np.inf, 1.0]))
