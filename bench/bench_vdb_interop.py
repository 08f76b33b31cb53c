"""OpenVDB round-trip costs: what colour adds to ``gv-bake vdb`` and the level set to
``gv-bake export-vdb``, on one narrow-band level-set sphere, side by side in one run.

    python bench/bench_vdb_interop.py [--radius 120] [--brick 8] [--repeat 3]

Host work only (no OpenCL device). The colour case adds a ``Cd`` vec3 grid on the same lattice
(colour from position over the band); the export cases write the deepest level as
``density`` (+ ``Cd``), then with ``--surface`` (meshed ½ isosurface turned back into a
3-voxel level set). The cases alternate, ``--repeat`` times; each row reports the median.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyopenvdb as vdb

from gv.tools.vdb_bake import bake_vdb
from gv.tools.vdb_export import export_level


def sphere_with_colour(radius: float) -> tuple[vdb.FloatGrid, vdb.Vec3SGrid]:
    ls = vdb.createLevelSetSphere(radius=radius, center=(0, 0, 0), voxelSize=1.0, halfWidth=3.0)
    ls.name = "surface"
    lo, hi = ls.evalActiveVoxelBoundingBox()
    shape = tuple(int(h - l + 1) for l, h in zip(lo, hi, strict=True))
    axes = [np.linspace(0.0, 1.0, n, dtype=np.float32) for n in shape]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    colour = vdb.Vec3SGrid()
    colour.name, colour.transform = "Cd", ls.transform
    colour.copyFromArray(np.stack([x, y, z], axis=-1), ijk=tuple(int(c) for c in lo))
    return ls, colour


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radius", type=float, default=120.0, help="sphere radius in voxels")
    ap.add_argument("--brick", type=int, default=8, choices=(8, 16))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    ls, colour = sphere_with_colour(args.radius)
    times: dict[str, list[float]] = {}

    def timed(name: str, fn) -> None:
        t0 = time.perf_counter()
        fn()
        times.setdefault(name, []).append(time.perf_counter() - t0)

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        vdb.write(str(d / "plain.vdb"), grids=[ls])
        vdb.write(str(d / "colour.vdb"), grids=[ls, colour])
        for _ in range(args.repeat):
            timed("bake, density", lambda: bake_vdb(d / "plain.vdb", d / "plain.gvo", brick_res=args.brick))
            timed("bake, density + Cd", lambda: bake_vdb(d / "colour.vdb", d / "colour.gvo", brick_res=args.brick))
            timed("export, density + Cd", lambda: export_level(d / "colour.gvo", d / "a.vdb"))
            timed("export, + surface", lambda: export_level(d / "colour.gvo", d / "b.vdb", surface=True))
    print(
        f"level-set sphere, radius {args.radius:g} voxels, {ls.activeVoxelCount()} active voxels, {args.brick}^3 bricks"
    )
    for name, ts in times.items():
        print(f"{name:<22} {statistics.median(ts):7.2f} s  (median of {len(ts)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
