"""Cone-tracing benchmark: warm-cache frame time, convergence from cold, upload throughput.

    python bench/bench_render.py [FILE.gvo] [--device pocl|nvidia|P:D] [--json OUT] [--quick]
                                 [--sizes 512x512,1920x1080] [--frames 20] [--vdb-render]
                                 [--local 8x8,16x8,...]

Without a file it bakes the torus hypertexture (tools/hypertexture.py, default parameters,
``--depth``) or, where that baker is unavailable, the sample sphere. For each image size:
- cold: a fresh renderer converges from an empty cache: frames, bricks and bytes uploaded,
  upload throughput (raw brick bytes / device time of the staging copy and the pool scatter
  or copies), wall time;
- warm: ``--frames`` further frames of the same view: the render kernel's device time
  (median, from profiling events) and the whole frame's wall time with the image left on the
  device (``download=False``: read-back is an I/O-slot cost, timed by itself: the RGBA and
  depth buffers copied to the host, median of 3);
- where the time of a warm frame goes, per kernel; the same for the software filter.
``--local`` times each of these work-group shapes of the render kernel (pixels; default the
renderer's 8x8), a case each.
``--vdb-render`` also exports the finest level as a .vdb fog volume and times OpenVDB's
``vdb_render`` on the same view (CPU), for a side-by-side ratio.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import pyopencl as cl  # noqa: E402

from gv.cl.device import get_context  # noqa: E402
from gv.runtime.camera import orbit  # noqa: E402
from gv.runtime.renderer import LOCAL, Renderer  # noqa: E402
from gv.runtime.settings import RenderSettings  # noqa: E402

UPLOAD_KERNELS = ("upload_bricks", "pool_copy", "pool_scatter", "set_slots")


def bake_default(ctx, out: Path, depth: int) -> tuple[Path, str]:
    try:
        from gv.tools.hypertexture import HypertextureParams, bake
    except ImportError:
        bake = None
    if bake is not None:
        path = out / "torus.gvo"
        bake(ctx, HypertextureParams(max_depth=depth), path, depth=depth)
        return path, f"torus hypertexture, depth {depth}"
    from gv.tools.sample import bake_sphere

    return bake_sphere(out / "sphere.gvo", depth=depth), f"sample sphere, depth {depth}"


def parse_sizes(text: str) -> list[tuple[int, int]]:
    return [tuple(int(v) for v in s.split("x")) for s in text.split(",")]  # type: ignore[misc]


def bench_size(ctx, path: Path, w: int, h: int, args, filter: str, local: tuple[int, int] = LOCAL) -> dict:
    light = None if args.light == "none" else tuple(float(v) for v in args.light.split(","))
    settings = RenderSettings(density_scale=args.density_scale, light=light)  # type: ignore[arg-type]
    with Renderer(ctx, path, cache_mb=args.cache_mb, filter=filter, local_size=local) as r:
        cam = orbit(args.distance * r.gvo.size / 2, 30.0, 25.0)
        t0 = time.perf_counter()
        cold = r.render_until_converged(cam, w, h, settings, max_frames=50, download=False)
        cold_s = time.perf_counter() - t0
        up_bytes = sum(s.bytes_uploaded for s in cold.history)
        up_s = sum(sec for s in cold.history for name, (_, sec) in s.kernels.items() if name in UPLOAD_KERNELS)
        render_ms: list[float] = []
        wall_ms: list[float] = []
        kernels: dict[str, list[float]] = {}
        for _ in range(args.frames):
            t = time.perf_counter()
            res = r.render(cam, w, h, settings, download=False)
            wall_ms.append(1e3 * (time.perf_counter() - t))
            render_ms.append(1e3 * res.stats.render_s)
            for name, (_, sec) in res.stats.kernels.items():
                kernels.setdefault(name, []).append(1e3 * sec)
        full = r.render(cam, w, h, settings)
        # the image's way to the host (RGBA float4 and depth), timed by itself: the
        # difference of two frame times drowns in the frames' noise where frames are long
        rgba_dev, depth_dev = r.device_images()
        host_rgba, host_depth = np.zeros((h, w, 4), np.float32), np.zeros((h, w), np.float32)
        copies = []
        for _ in range(3):
            t = time.perf_counter()
            cl.enqueue_copy(r.ctx.queue, host_rgba, rgba_dev)
            cl.enqueue_copy(r.ctx.queue, host_depth, depth_dev, is_blocking=True)
            copies.append(1e3 * (time.perf_counter() - t))
        readback_ms = statistics.median(copies)
        coverage = float(full.rgba[..., 3].mean())
        shape = "" if local == LOCAL else f" {local[0]}x{local[1]}"
        return {
            "case": f"warm {filter}" + ("" if light else " unlit") + shape,
            "local_size": list(local),
            "size": f"{w}x{h}",
            "frame_s": statistics.median(render_ms) / 1e3,
            "fps": 1e3 / statistics.median(render_ms),
            "render_ms_median": statistics.median(render_ms),
            "render_ms_min": min(render_ms),
            "frame_wall_ms_median": statistics.median(wall_ms),
            "readback_ms": readback_ms,
            "cold_frames": len(cold.history),
            "cold_converged": cold.stats.converged,
            "cold_wall_s": cold_s,
            "bricks_uploaded": sum(s.uploads for s in cold.history),
            "bytes_uploaded": up_bytes,
            "upload_gb_s": up_bytes / up_s / 1e9 if up_s > 0 else float("nan"),
            "bytes_read": sum(s.bytes_read for s in cold.history),
            "cache_bricks": r.cache.capacity,
            "coverage": coverage,
            "warm_kernels_ms": {k: statistics.median(v) for k, v in kernels.items()},
        }


def vdb_side_by_side(path: Path, w: int, h: int, args, tmp: Path) -> dict | None:
    exe = shutil.which("vdb_render")
    if exe is None:
        print("vdb_render not found: skipping the OpenVDB comparison")
        return None
    try:
        from gv.tools.vdb_export import export_level
    except ImportError as exc:
        print(f"no OpenVDB export ({exc}): skipping the OpenVDB comparison")
        return None
    from gv.format.reader import GvoFile

    vdb = tmp / "density.vdb"
    export_level(path, vdb)
    with GvoFile(path) as f:
        size, origin = f.size, f.origin
    cam = orbit(args.distance * size / 2, 30.0, 25.0)
    centre = [o + size / 2 for o in origin]
    eye = [c + p for c, p in zip(centre, cam.position, strict=True)]
    cmd = [
        exe,
        str(vdb),
        str(tmp / "vdb.exr"),
        "-res",
        f"{w}x{h}",
        "-translate",
        ",".join(map(str, eye)),
        "-lookat",
        ",".join(map(str, centre)),
        "-fov",
        str(cam.fov),
        "-step",
        "0.5",
        "-v",
    ]
    t = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - t
    if out.returncode != 0:
        print(f"vdb_render failed: {out.stderr.strip()[:200]}")
        return None
    return {"case": "vdb_render (CPU, all cores)", "size": f"{w}x{h}", "frame_s": seconds, "fps": 1 / seconds}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gvo", nargs="?", help="a .gvo file (default: bake the torus hypertexture)")
    ap.add_argument("--device", default=None)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--quick", action="store_true", help="small sizes and few frames (a smoke run)")
    ap.add_argument("--sizes", default="512x512,1920x1080")
    ap.add_argument("--frames", type=int, default=20, help="warm frames timed per size")
    ap.add_argument("--depth", type=int, default=5, help="depth of the baked default scene")
    ap.add_argument("--distance", type=float, default=3.2, help="camera distance in half root sizes")
    ap.add_argument("--density-scale", type=float, default=40.0)
    ap.add_argument("--cache-mb", type=float, default=1024.0)
    ap.add_argument("--filters", default="hw,sw")
    ap.add_argument("--light", default="0.5,0.8,0.3", help="direction towards the light, or none (emission only)")
    ap.add_argument("--vdb-render", action="store_true", help="time OpenVDB's vdb_render on the same view")
    ap.add_argument("--local", default=None, help="work-group shapes WxH,... (default: the renderer's)")
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.frames, args.depth = "128x128", 3, min(args.depth, 3)
    ctx = get_context(args.device)
    tmp = Path(tempfile.mkdtemp(prefix="gv-bench-render-"))
    try:
        if args.gvo:
            path, scene = Path(args.gvo), Path(args.gvo).name
        else:
            t = time.perf_counter()
            path, scene = bake_default(ctx, tmp, args.depth)
            print(f"baked {scene} in {time.perf_counter() - t:.1f} s ({path.stat().st_size / 1e6:.1f} MB)")
        rows = []
        for w, h in parse_sizes(args.sizes):
            locals_ = parse_sizes(args.local) if args.local else [LOCAL]
            for filter in args.filters.split(","):
                for local in locals_:
                    row = bench_size(ctx, path, w, h, args, filter, local)
                    row["scene"] = scene
                    rows.append(row)
            if args.vdb_render:
                vdb = vdb_side_by_side(path, w, h, args, tmp)
                if vdb is not None:
                    vdb["scene"] = scene
                    first_case = -len(args.filters.split(",")) * len(locals_)
                    vdb["ratio_vs_gv_hw"] = vdb["frame_s"] / rows[first_case]["frame_s"]
                    rows.append(vdb)
        device = f"{ctx.info.platform} / {ctx.info.name}"
        print(f"\ndevice: {device}\nscene: {scene}\n")
        hdr = (
            f"{'case':<28} {'size':>10} {'render ms':>10} {'frame ms':>9} {'readback':>9} {'cold fr':>7} "
            f"{'bricks':>7} {'upload GB/s':>11} {'coverage':>8}"
        )
        print(hdr)
        for r in rows:
            if "render_ms_median" not in r:
                ratio = r["ratio_vs_gv_hw"]
                print(f"{r['case']:<28} {r['size']:>10} {1e3 * r['frame_s']:10.1f}   (vdb_render / gv hw: {ratio:.2f})")
                continue
            print(
                f"{r['case']:<28} {r['size']:>10} {r['render_ms_median']:10.3f} {r['frame_wall_ms_median']:9.2f} "
                f"{r['readback_ms']:9.2f} {r['cold_frames']:7d} {r['bricks_uploaded']:7d} "
                f"{r['upload_gb_s']:11.3f} {r['coverage']:8.3f}"
            )
        print("\nwarm frame, device time per kernel (ms, median):")
        for r in rows:
            if "warm_kernels_ms" in r:
                top = sorted(r["warm_kernels_ms"].items(), key=lambda kv: -kv[1])[:6]
                print(f"  {r['case']} {r['size']}: " + ", ".join(f"{k} {v:.3f}" for k, v in top))
        if args.json:
            doc = {"bench": "render", "device": device, "scene": scene, "rows": rows}
            Path(args.json).write_text(
                json.dumps(doc, indent=1, default=lambda o: None if isinstance(o, float) and math.isnan(o) else o)
            )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
