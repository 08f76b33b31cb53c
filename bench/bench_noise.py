"""Fractal noise throughput with and without interval early termination (seed section 4.1).

    python bench/bench_noise.py [--device pocl|nvidia|P:D] [--size 128] [--json OUT.json]

Regular grid of size^3 points, kernel time from OpenCL profiling events (best of --repeat).
Modes: "plain" = unwindowed sum (no checks), "check1" = stop when the range misses every
interval, "check1+2" = also finish without checks once inside one. The "window 12 oct" rows
use one fixed thin interval (12 octaves, p = 0.5); the "nebula sphere" rows are the seed's
Fig. 10 set-up proper: a sphere hypertexture on a full regular grid, whose interval of
interest follows the distance to the sphere voxel by voxel. The seed reports 5x there.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from gv.cl.device import get_context
from gv.tools.noise import CHECK_INSIDE, CHECK_OUTSIDE, FractalParams, NoiseEvaluator

MODES = {"plain": 0, "check1": CHECK_OUTSIDE, "check1+2": CHECK_OUTSIDE | CHECK_INSIDE}


def cases() -> list[tuple[str, FractalParams]]:
    out = []
    for p in (0.5, 0.7, -0.6):
        for width in (0.05, 0.3, 1.0):
            interval = ((0.1, 0.1 + width),)
            out.append((f"p={p:+.1f} w={width}", FractalParams(seed=1, octaves=16, persistence=p, intervals=interval)))
    window = FractalParams(seed=1, octaves=12, persistence=0.5, intervals=((0.05, 0.25),))
    out.append(("window 12 oct", window))
    return out


def nebula(ctx, level: int, repeat: int) -> list[dict]:
    """The seed's Fig. 10 set-up: a sphere hypertexture, 12 octaves at p = 0.5 evaluated on
    the full regular grid of one level (every node, border voxels included) with the
    interval of interest derived per voxel from the sphere's distance (kernels/hypertexture.cl)."""
    from gv.tools.hypertexture import HypertextureBaker, HypertextureParams, ShapeParams

    rows, times = [], {}
    n = 1 << level
    coords = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    for mode, flags in MODES.items():
        noise = FractalParams(seed=1, octaves=12, persistence=0.5, check_outside=bool(flags & CHECK_OUTSIDE),
                              check_inside=bool(flags & CHECK_INSIDE))  # fmt: skip
        params = HypertextureParams(shape=ShapeParams("sphere", (0.6,)), noise=noise, amplitude=0.15,
                                    frequency=2.0, shell=0.1)  # fmt: skip
        baker = HypertextureBaker(ctx, params, depth=level)
        weights = noise.weights()
        baker.shell_coords(level, coords[:8], weights=weights)  # build and warm up
        best, octaves, voxels = np.inf, 0, 0
        for _ in range(repeat):
            baker.timer.reset()
            u, octaves, _ = baker.shell_coords(level, coords, weights=weights)
            best = min(best, sum(s for _, _, s in baker.timer.report()))
            voxels = u.size
        times[mode] = best
        rows.append({"case": "nebula sphere", "mode": mode, "octaves": 12, "seconds": best,
                     "evals_per_s": voxels / best, "mean_octaves": octaves / voxels})  # fmt: skip
    rows[-1]["speedup"] = times["plain"] / times["check1+2"]
    rows[-2]["speedup"] = times["plain"] / times["check1"]
    return rows


def measure(ev: NoiseEvaluator, size: int, flags: int, repeat: int) -> tuple[float, float]:
    """(best kernel seconds, mean octaves computed) over ``repeat`` launches."""
    step = np.full(3, 8.0 / size)  # 8 lattice cells across the grid at octave 0
    best = np.inf
    mean_octaves = 0.0
    for _ in range(repeat):
        ev.timer.reset()
        r = ev.grid((0.37, 0.11, 0.73), step, (size, size, size), flags=flags)
        best = min(best, sum(s for _, _, s in ev.timer.report()))
        mean_octaves = float(r.octaves.mean())
    return best, mean_octaves


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--nebula-level", type=int, default=4, help="level of the nebula grid (8 * 2^L voxels a side)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    ctx = get_context(args.device)
    points = args.size**3
    rows = []
    for name, params in cases():
        ev = NoiseEvaluator(ctx, params)
        ev.grid((0, 0, 0), np.ones(3), (8, 8, 8))  # first launch compiles/warms up
        times = {}
        for mode, flags in MODES.items():
            seconds, octaves = measure(ev, args.size, flags, args.repeat)
            times[mode] = seconds
            rows.append(
                {
                    "case": name,
                    "mode": mode,
                    "octaves": params.octaves,
                    "seconds": seconds,
                    "evals_per_s": points / seconds,
                    "mean_octaves": octaves,
                }
            )
        rows[-1]["speedup"] = times["plain"] / times["check1+2"]
        rows[-2]["speedup"] = times["plain"] / times["check1"]
    rows += nebula(ctx, args.nebula_level, args.repeat)
    print(f"device: {ctx.info.label}, grid {args.size}^3")
    print(f"{'case':<18}{'mode':<10}{'Meval/s':>10}{'octaves':>9}{'speed-up':>10}")
    for r in rows:
        speed = f"{r['speedup']:.2f}x" if "speedup" in r else ""
        print(f"{r['case']:<18}{r['mode']:<10}{r['evals_per_s'] / 1e6:>10.2f}{r['mean_octaves']:>9.2f}{speed:>10}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"device": ctx.info.label, "size": args.size, "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
