"""OpenVDB bake time: a narrow-band level-set sphere baked into a ``.gvo`` file.

    python bench/bench_vdb_bake.py [--radius 120] [--half-width 3] [--brick 8] [--json OUT.json]

The bake is host work (OpenVDB reads, box filters, brick encoding): no OpenCL device is
used, so this script is not part of ``run_all.py``'s device suite. It needs OpenVDB, which
is pinned with NumPy 1.26 (see the README). Reports the bake's wall time, active voxels
per second, node counts per level and kind, and the file size.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import pyopenvdb as vdb

from gv.format.reader import GvoFile
from gv.tools.vdb_bake import bake_vdb


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radius", type=float, default=120.0, help="sphere radius in voxels")
    ap.add_argument("--half-width", type=float, default=3.0, help="narrow band half width in voxels")
    ap.add_argument("--brick", type=int, default=8, choices=(8, 16))
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    grid = vdb.createLevelSetSphere(radius=args.radius, center=(0, 0, 0), voxelSize=1.0, halfWidth=args.half_width)
    grid.name = "surface"
    with tempfile.TemporaryDirectory() as tmp:
        src, out = Path(tmp) / "sphere.vdb", Path(tmp) / "sphere.gvo"
        vdb.write(str(src), grids=[grid])
        t0 = time.perf_counter()
        bake_vdb(src, out, brick_res=args.brick)
        seconds = time.perf_counter() - t0
        with GvoFile(out) as f:
            kinds = f.kind_counts_per_level()
            depth = f.max_depth
        size = out.stat().st_size
    active = grid.activeVoxelCount()
    side = args.brick << depth
    print(f"level-set sphere, radius {args.radius:g} voxels, {active} active voxels, {side}^3 (depth {depth})")
    print(f"{'level':>5} {'empty':>8} {'terminal':>8} {'brick':>8}")
    for level, k in sorted(kinds.items()):
        print(f"{level:>5} {k['empty']:>8} {k['terminal']:>8} {k['brick']:>8}")
    print(f"bake {seconds:.2f} s, {active / seconds / 1e6:.2f} M active voxels/s, file {size / 2**20:.1f} MiB")
    if args.json:
        row = {
            "case": "level-set sphere",
            "size": f"{side}^3",
            "seconds": seconds,
            "throughput": active / seconds / 1e6,
            "unit": "M active voxels/s",
        }
        doc = {
            "radius": args.radius,
            "active_voxels": active,
            "depth": depth,
            "bytes": size,
            "levels": kinds,
            "rows": [row],
        }
        Path(args.json).write_text(json.dumps(doc, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
