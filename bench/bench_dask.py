"""Bakes on a Dask cluster: a batch on 1 and on N local workers, and one bake split across them.

    python bench/bench_dask.py [--device pocl|nvidia|P:D] [--workers 2] [--assets 8] [--repeat 1]
                               [--asset-resolution 256] [--bake-threads N] [--resolution 1024]
                               [--level 3]
                               [--skip-batch] [--skip-split] [--json OUT.json]

1. Batch: ``--assets`` hypertexture tori (seeds 0..n-1, ``--asset-resolution``) baked by
   ``gv-bake batch`` on an embedded LocalCluster of 1 worker, then of ``--workers`` workers,
   each into a fresh folder (no cache). Target on 2 cores: 2 workers >= 1.7x quicker.
2. Split: the seed's torus at ``--resolution`` baked by one process, then split below
   ``--level`` across ``--workers`` workers (tools/split_bake.py) and merged; time, speed-up,
   and whether the two files are the same bytes (sha256).

The machine's load average is printed with each time: these machines are shared.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def load() -> str:
    return "load {:.1f} {:.1f} {:.1f}".format(*os.getloadavg())


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def batch_manifest(folder: Path, assets: int, resolution: int) -> Path:
    text = '[batch]\noutput = "out"\n'
    for i in range(assets):
        text += (
            f'\n[[asset]]\nname = "torus{i}"\nkind = "hypertexture"\n'
            f'options = {{ shape = "torus", seed = {i}, resolution = {resolution} }}\n'
        )
    folder.mkdir(parents=True)
    (folder / "m.toml").write_text(text)
    return folder / "m.toml"


def time_batch(tmp: Path, workers: int, args: argparse.Namespace) -> float:
    folder = tmp / f"batch-{workers}"
    shutil.rmtree(folder, ignore_errors=True)  # no cache: every asset is baked
    manifest = batch_manifest(folder, args.assets, args.asset_resolution)
    cmd = [sys.executable, "-m", "gv.tools.cli", "batch", str(manifest), "--workers", str(workers), "-q"]
    if args.device:
        cmd += ["--device", args.device]
    env = dict(os.environ)
    if args.bake_threads:  # PoCL's threads a bake: 1 shows how the batch spreads over cores (as over machines)
        env["POCL_MAX_PTHREAD_COUNT"] = str(args.bake_threads)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--assets", type=int, default=8)
    ap.add_argument("--asset-resolution", type=int, default=256)
    ap.add_argument("--resolution", type=int, default=1024)
    ap.add_argument("--level", type=int, default=3)
    ap.add_argument("--bake-threads", type=int, default=None, help="PoCL threads a batch's bake (default: all)")
    ap.add_argument("--repeat", type=int, default=1, help="batch runs of each size, alternated; the best counts")
    ap.add_argument("--skip-batch", action="store_true")
    ap.add_argument("--skip-split", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from gv.cl.device import get_context
    from gv.tools.batch_dask import dask_client
    from gv.tools.hypertexture import HypertextureParams, bake, depth_for_resolution
    from gv.tools.split_bake import split_bake

    report: dict = {"device": get_context(args.device).info.label, "workers": args.workers}
    print(f"device: {report['device']}; {os.cpu_count()} CPUs; {load()}")
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        if not args.skip_batch:
            ones, manys = [], []
            for _ in range(args.repeat):
                ones.append(time_batch(tmp, 1, args))
                what = f"batch of {args.assets} tori at {args.asset_resolution}^3"
                print(f"{what}, 1 worker: {ones[-1]:.2f} s ({load()})")
                manys.append(time_batch(tmp, args.workers, args))
                print(f"batch, {args.workers} workers: {manys[-1]:.2f} s ({load()}): {ones[-1] / manys[-1]:.2f}x")
            one, many = min(ones), min(manys)
            print(f"batch, best of {args.repeat}: 1 worker {one:.2f} s, {args.workers} workers {many:.2f} s: ", end="")
            print(f"{one / many:.2f}x")
            report["batch"] = {"assets": args.assets, "one_worker_s": one, "workers_s": many, "speedup": one / many}
        if not args.skip_split:
            params = HypertextureParams()
            depth = depth_for_resolution(args.resolution, params.brick)
            t0 = time.perf_counter()
            single = bake(get_context(args.device), params, tmp / "single.gvo", depth=depth)
            single_s = time.perf_counter() - t0
            print(f"torus {args.resolution}^3 (depth {depth}), one process: {single_s:.2f} s ({load()})")
            with dask_client(workers=args.workers) as client:
                split = split_bake(client, params, tmp / "split.gvo", depth=depth, level=args.level, device=args.device)
            same = sha256(Path(single.path)) == sha256(Path(split.path))
            print(
                f"split below level {args.level} into {split.parts} parts on {args.workers} workers: "
                f"{split.seconds:.2f} s (parts {split.bake_seconds:.2f} s, merge {split.merge_seconds:.2f} s; "
                f"{load()}): "
                f"{single_s / split.seconds:.2f}x; {split.bricks} bricks, {split.bytes / 2**20:.1f} MiB; "
                f"same bytes: {same}; the parts' bakes: {sum(split.part_seconds):.2f} s in all, the longest "
                f"{max(split.part_seconds):.2f} s"
            )
            report["split"] = {
                "resolution": args.resolution,
                "depth": depth,
                "level": args.level,
                "parts": split.parts,
                "single_s": single_s,
                "split_s": split.seconds,
                "parts_s": split.bake_seconds,
                "merge_s": split.merge_seconds,
                "part_s": split.part_seconds,
                "speedup": single_s / split.seconds,
                "bricks": split.bricks,
                "bytes": split.bytes,
                "same_bytes": same,
            }
            if not same:
                print("the split bake's bytes differ from the single bake's", file=sys.stderr)
                return 1
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
