"""Hypertexture bake throughput: the seed's torus at 512^3 effective resolution.

    python bench/bench_bake.py [--device pocl|nvidia|P:D] [--resolution 512] [--brick 8]
                               [--no-checks] [--json OUT.json]

Reports wall time (and the per-kernel device time), nodes per kind, octaves evaluated
against the plain sum, and the file size against a dense grid of the same channels
(density f16 + colour rgba8 = 6 bytes per voxel). The target on 2 CPU cores
(PoCL): under 30 s.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from gv.cl.device import get_context
from gv.tools.hypertexture import HypertextureParams, bake, depth_for_resolution
from gv.tools.noise import FractalParams

DENSE_BYTES_PER_VOXEL = 2 + 4  # density f16 + colour rgba8


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--brick", type=int, default=8, choices=(8, 16))
    ap.add_argument("--no-checks", action="store_true", help="unwindowed sums (no early termination)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    ctx = get_context(args.device)
    checks = not args.no_checks
    noise = FractalParams(seed=0, octaves=10, persistence=0.5, check_outside=checks, check_inside=checks)
    params = HypertextureParams(noise=noise, brick=args.brick)
    depth = depth_for_resolution(args.resolution, args.brick)
    with tempfile.TemporaryDirectory() as tmp:
        summary = bake(ctx, params, Path(tmp) / "torus.gvo", depth=depth)
    report = summary.as_dict()
    levels = report["levels"]
    kinds = {k: sum(s[k] for s in levels) for k in ("empty", "terminal", "brick", "empty_sampled", "terminal_sampled")}
    nodes = kinds["empty"] + kinds["terminal"] + kinds["brick"] + kinds["empty_sampled"] + kinds["terminal_sampled"]
    side = args.brick << depth
    dense = side**3 * DENSE_BYTES_PER_VOXEL
    print(f"device: {ctx.info.label}")
    print(f"torus {params.shape.dims}, amplitude {params.amplitude}, {side}^3 (depth {depth}, brick {args.brick})")
    print(f"{'level':>5} {'empty':>8} {'terminal':>8} {'brick':>8} {'sampled e/t':>12} {'oct/plain':>10}")
    for d, s in enumerate(levels):
        ratio = s["octaves"] / s["plain_octaves"] if s["plain_octaves"] else 0.0
        sampled = f"{s['empty_sampled']}/{s['terminal_sampled']}"
        print(f"{d:>5} {s['empty']:>8} {s['terminal']:>8} {s['brick']:>8} {sampled:>12} {ratio:>10.3f}")
    print(
        f"nodes {nodes}: empty {(kinds['empty'] + kinds['empty_sampled']) / nodes:.1%}, "
        f"terminal {(kinds['terminal'] + kinds['terminal_sampled']) / nodes:.1%}, brick {kinds['brick'] / nodes:.1%}"
    )
    print(
        f"time {report['seconds']:.2f} s, {report['voxels_per_second'] / 1e6:.2f} Mvoxel/s, octaves "
        f"{report['octaves'] / max(report['plain_octaves'], 1):.1%} of the plain sum"
    )
    print(f"file {report['bytes'] / 2**20:.1f} MiB vs dense {dense / 2**20:.0f} MiB ({report['bytes'] / dense:.2%})")
    if args.json:
        report.update(device=ctx.info.label, resolution=side, dense_bytes=dense, node_kinds=kinds)
        # the row bench/run_all.py puts in its table
        rate = report["voxels_per_second"]
        report["rows"] = [
            {
                "case": "torus",
                "size": f"{side}^3",
                "seconds": report["seconds"],
                "throughput": rate / 1e6,
                "unit": "Mvoxel/s",
            }
        ]
        Path(args.json).write_text(json.dumps(report, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
