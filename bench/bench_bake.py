"""Hypertexture bake throughput: the seed's torus at 512^3 effective resolution (or more).

    python bench/bench_bake.py [--device pocl|nvidia|P:D] [--resolution 512] [--brick 8]
                               [--normals] [--memory-mb 1024] [--workers N] [--no-checks]
                               [--for-view X,Y,Z,FOV,WIDTH | --for-scene SCENE.toml]
                               [--compare OLD_TREE] [--repeat 1]
                               [--tmp DIR] [--json OUT.json]

Each bake runs in a process of its own, so its peak RSS (ru_maxrss) is its own. Reports
wall time, dense voxels per second (the finest level's side cubed over the time), computed
voxels per second, peak RSS, nodes per kind, octaves against the plain sum, the per-kernel
device time and the file size against a dense grid of the same channels (density f16 +
colour rgba8 = 6 bytes per voxel).

``--for-view`` / ``--for-scene`` refine each node only as deep as the views resolve it, the
depth being their deepest (``--resolution`` is then ignored): the close-up of the issue is
``--for-scene bench/closeup_torus.toml`` (1080p, depth 11: 16384^3 where the camera looks).

``--compare OLD_TREE`` also bakes with the gv source tree at OLD_TREE (e.g. a worktree of an
older commit: ``git worktree add --detach /tmp/gv-old <commit>``), alternating old and new
``--repeat`` times in this one run, and prints both with the speed-up (best of the runs)
and whether every run's file has the same sha256: the machine's load changes by the
minute, so figures from separate runs do not compare.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

DENSE_BYTES_PER_VOXEL = 2 + 4  # density f16 + colour rgba8
HERE = Path(__file__).resolve().parent
PACKAGES = {
    "gv": "gv",
    "gv.tools": "tools",
    "gv.runtime": "runtime",
    "gv.kernels": "kernels",
    "gv.pipelines": "pipelines",
}


def _use_tree(root: str) -> None:
    """Import ``gv`` from the source tree at ``root`` (pyproject's package-dir layout)."""
    import importlib.util

    for name, folder in PACKAGES.items():
        path = Path(root) / folder
        spec = importlib.util.spec_from_file_location(
            name, path / "__init__.py", submodule_search_locations=[str(path)]
        )
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        if "." in name:
            setattr(sys.modules["gv"], name.split(".")[1], module)


def _child(args: argparse.Namespace) -> int:
    """One bake in this process; prints its report as JSON on the last line."""
    import hashlib
    import resource
    import tempfile
    import time

    if args.tree:
        _use_tree(args.tree)
    from gv.cl.device import get_context
    from gv.tools import hypertexture as ht
    from gv.tools.noise import FractalParams

    ctx = get_context(args.device)
    checks = not args.no_checks
    noise = FractalParams(seed=0, octaves=10, persistence=0.5, check_outside=checks, check_inside=checks)
    params = ht.HypertextureParams(noise=noise, brick=args.brick, normals=args.normals)
    depth = ht.depth_for_resolution(args.resolution, args.brick)
    options: dict = {}
    if args.for_view or args.for_scene:
        if args.for_scene:
            from gv.pipelines.bake_views import scene_views

            views = scene_views(args.for_scene)  # every instance of every volume
        else:
            x, y, z, fov, width = (float(v) for v in args.for_view.split(","))
            views = (ht.View((x, y, z), fov, int(width)),)
        depth = ht.depth_for_views(params, views)
        options["views"] = views
    if not args.tree:  # the older code has none of these options
        options |= {"memory_mb": args.memory_mb} | ({"workers": args.workers} if args.workers is not None else {})
    with tempfile.TemporaryDirectory(dir=args.tmp) as tmp:
        t0, cpu0 = time.perf_counter(), time.process_time()
        summary = ht.bake(ctx, params, Path(tmp) / "torus.gvo", depth=depth, **options)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - cpu0
        digest = hashlib.sha256()
        with open(summary.path, "rb") as f:
            while block := f.read(1 << 24):
                digest.update(block)
    report = summary.as_dict()
    report.update(
        device=ctx.info.label,
        tree=args.tree or str(HERE.parent),
        wall=wall,
        depth=depth,
        side=args.brick << depth,
        peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        cpu_seconds=cpu,
        sha256=digest.hexdigest(),
        params={"brick": args.brick, "normals": args.normals, "amplitude": params.amplitude},
    )
    print(json.dumps(report))
    return 0


def _run(args: argparse.Namespace, tree: str | None) -> dict:
    cmd = [sys.executable, __file__, "--child", "--resolution", str(args.resolution), "--brick", str(args.brick)]
    cmd += ["--memory-mb", str(args.memory_mb)]
    for flag, on in (("--normals", args.normals), ("--no-checks", args.no_checks)):
        cmd += [flag] if on else []
    named = (("--device", args.device), ("--workers", args.workers), ("--tmp", args.tmp), ("--tree", tree))
    for flag, value in (*named, ("--for-view", args.for_view), ("--for-scene", args.for_scene)):
        cmd += [flag, str(value)] if value is not None else []
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        sys.stderr.write(done.stderr)
        raise SystemExit(f"bake failed ({'tree ' + tree if tree else 'this tree'}): exit {done.returncode}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _describe(r: dict, label: str) -> list[str]:
    levels = r["levels"]
    kinds = {k: sum(s[k] for s in levels) for k in ("empty", "terminal", "brick", "empty_sampled", "terminal_sampled")}
    nodes = sum(kinds.values())
    side = r["side"]
    dense = side**3 * DENSE_BYTES_PER_VOXEL
    lines = [f"== {label}: {r['tree']}", f"device: {r['device']}"]
    lines.append(
        f"torus, {side}^3 (depth {r['depth']}, brick {r['params']['brick']}, normals {r['params']['normals']})"
    )
    lines.append(f"{'level':>5} {'empty':>8} {'terminal':>8} {'brick':>8} {'sampled e/t':>12} {'oct/plain':>10}")
    for d, s in enumerate(levels):
        ratio = s["octaves"] / s["plain_octaves"] if s["plain_octaves"] else 0.0
        sampled = f"{s['empty_sampled']}/{s['terminal_sampled']}"
        lines.append(f"{d:>5} {s['empty']:>8} {s['terminal']:>8} {s['brick']:>8} {sampled:>12} {ratio:>10.3f}")
    lines.append(
        f"nodes {nodes}: empty {(kinds['empty'] + kinds['empty_sampled']) / nodes:.1%}, "
        f"terminal {(kinds['terminal'] + kinds['terminal_sampled']) / nodes:.1%}, brick {kinds['brick'] / nodes:.1%}"
    )
    lines.append(
        f"time {r['seconds']:.2f} s, {side**3 / r['seconds'] / 1e6:.1f} M dense voxel/s, "
        f"{r['voxels_per_second'] / 1e6:.2f} M computed voxel/s, CPU {r['cpu_seconds']:.2f} s, "
        f"peak RSS {r['peak_rss_mb']:.0f} MiB"
    )
    for k in r.get("kernels", []):
        lines.append(f"  device time {k['name']}: {k['launches']} launches, {k['seconds']:.2f} s")
    if r.get("memory"):
        lines.append(f"  memory plan {r['memory']}")
    lines.append(f"file {r['bytes'] / 2**20:.1f} MiB vs dense {dense / 2**20:.0f} MiB ({r['bytes'] / dense:.2%})")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--brick", type=int, default=8, choices=(8, 16))
    ap.add_argument("--normals", action="store_true")
    ap.add_argument("--memory-mb", type=int, default=1024)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--no-checks", action="store_true", help="unwindowed sums (no early termination)")
    ap.add_argument("--for-view", default=None, metavar="X,Y,Z,FOV,WIDTH", help="refine for this view (new tree)")
    ap.add_argument("--for-scene", default=None, metavar="SCENE.toml", help="refine for a scene's views (new tree)")
    ap.add_argument("--compare", default=None, metavar="OLD_TREE", help="also bake with the gv tree there")
    ap.add_argument("--repeat", type=int, default=1, help="bakes per tree (the best is reported)")
    ap.add_argument("--tmp", default=None, help="folder for the baked files (default: the system's)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--tree", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return _child(args)
    runs: dict[str, list[dict]] = {"new": [], "old": []}
    for _ in range(max(1, args.repeat)):
        if args.compare:
            runs["old"].append(_run(args, args.compare))
        runs["new"].append(_run(args, None))
    best = {k: min(v, key=lambda r: r["seconds"]) for k, v in runs.items() if v}
    lines = []
    if "old" in best:
        lines += _describe(best["old"], "old")
    lines += _describe(best["new"], "new")
    side = best["new"]["side"]
    lines.append(f"== summary ({best['new']['device']}, best of {max(1, args.repeat)})")
    lines.append(f"{'tree':>5} {'seconds':>8} {'CPU s':>7} {'Mvox/s dense':>13} {'peak RSS MiB':>13} {'file MiB':>9}")
    for label, r in best.items():
        rate = side**3 / r["seconds"] / 1e6
        lines.append(
            f"{label:>5} {r['seconds']:>8.2f} {r['cpu_seconds']:>7.2f} {rate:>13.1f} {r['peak_rss_mb']:>13.0f} "
            f"{r['bytes'] / 2**20:>9.1f}"
        )
    if "old" in best:
        times = {k: [round(r["seconds"], 2) for r in v] for k, v in runs.items()}
        speedup = best["old"]["seconds"] / best["new"]["seconds"]
        cpu = best["old"]["cpu_seconds"] / best["new"]["cpu_seconds"]
        lines.append(f"speed-up {speedup:.2f}x wall, {cpu:.2f}x CPU (all runs: old {times['old']}, new {times['new']})")
        same = {r["sha256"] for v in runs.values() for r in v}
        lines.append(f"files byte for byte the same: {'yes' if len(same) == 1 else 'NO'} (sha256 {sorted(same)})")
    print("\n".join(lines))
    if args.json:
        report = dict(best["new"])
        report["rows"] = [  # the rows bench/run_all.py puts in its table
            {
                "case": f"torus ({label})" if "old" in best else "torus",
                "size": f"{side}^3",
                "seconds": r["seconds"],
                "throughput": side**3 / r["seconds"] / 1e6,
                "unit": "M dense voxel/s",
            }
            for label, r in best.items()
        ]
        report["runs"] = runs
        Path(args.json).write_text(json.dumps(report, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
