"""What adaptive subsampling (runtime/subsample.py) buys and costs at each image size, per preset.

    python bench/bench_subsample.py [--device pocl|nvidia|P:D] [--json OUT] [--frames 5] [--quick]
                                    [--sizes WxH,...] [--subsample 2,4,8] [--tolerance 0.1,0.3]
                                    [--depth-tolerance 0.05] [--presets fast,accurate]
                                    [--fill-tile 16|32]

On the trade-off sweep's bakes (torus and nebula, depth 6, 8^3 bricks) and views, each preset
of runtime/presets.py is timed as the sweep times it (render and fill passes, best of
``--frames`` warm frames, summed over the views) without subsampling and with every
(subsample, tolerance) asked for. A subsampled image is compared with the same preset's image
traced at every pixel (worst PSNR over the views): what the interpolation alone costs, at any
size, without a reference (the sweep measures the whole error against the reference at its
size). ``rays`` is the share of the pixels traced; a subsampled line also splits its time
into the first pass, the listed pixels' passes, the fill passes and the compositing of split
rays (runtime/segments.py). The last lines give each configuration's
speed-up over the accurate preset traced at every pixel.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench/: the sweep's configurations
from bench_tradeoff import FULL  # noqa: E402

from gv.cl.device import get_context  # noqa: E402
from gv.pipelines.reference import image_errors  # noqa: E402
from gv.pipelines.sweep_config import default_scenes  # noqa: E402
from gv.runtime import segments, subsample  # noqa: E402
from gv.runtime.cache import resolve_filter  # noqa: E402
from gv.runtime.camera import orbit  # noqa: E402
from gv.runtime.presets import PRESETS  # noqa: E402
from gv.runtime.renderer import RENDER_KERNELS, Renderer  # noqa: E402
from gv.runtime.settings import RenderSettings  # noqa: E402


def _numbers(text: str, kind: type) -> list:
    return [kind(v) for v in text.split(",") if v]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--sizes", default="64x64", help="image sizes WxH,...")
    ap.add_argument("--subsample", default="2,4", help="strides of the first pass")
    ap.add_argument("--tolerance", default="0.1,0.3", help="subsample tolerances")
    ap.add_argument("--depth-tolerance", type=float, default=0.05, help="subsample depth tolerance")
    ap.add_argument("--presets", default="fast", help="presets to subsample (accurate is always timed)")
    ap.add_argument("--passes", default="auto", help="subsample_passes: auto, levels, single or a list")
    ap.add_argument("--quick", action="store_true", help="32x32, one stride and tolerance, 2 frames (a smoke run)")
    ap.add_argument("--segment-items", type=int, default=None, help="work items a compute unit for split rays")
    ap.add_argument("--fill-tile", type=int, default=None, help="pixels a side of a tile the fills take a group")
    args = ap.parse_args(argv)
    if args.segment_items:
        segments.SEGMENT_ITEMS_PER_COMPUTE_UNIT = args.segment_items
    if args.fill_tile:
        subsample.FILL_TILE = args.fill_tile
    if args.quick:
        args.sizes, args.subsample, args.tolerance, args.frames = "32x32", "2", "0.1", 2
    from gv.tools.hypertexture import bake

    cfg = FULL
    sizes = [tuple(int(v) for v in wh.lower().split("x")) for wh in args.sizes.split(",")]
    passes = [p for p in args.passes.split(",") if p]
    variants = [
        (s, t, p) for s in _numbers(args.subsample, int) for t in _numbers(args.tolerance, float) for p in passes
    ]
    names = [n for n in args.presets.split(",") if n]
    ctx = get_context(args.device)
    cams = [orbit(d, az, el) for d, az, el in cfg.views]
    rows = []
    with tempfile.TemporaryDirectory(prefix="gv-bench-subsample-") as tmp:
        for scene, params in default_scenes().items():
            path = Path(tmp) / f"{scene}.gvo"
            bake(ctx, dataclasses.replace(params, brick=cfg.brick[0], max_depth=cfg.max_depth[0]), path)
            for width, height in sizes:
                plans = [("accurate", 1, 0.0, "auto")] + [(n, 1, 0.0, "auto") for n in names if n != "accurate"]
                plans += [(n, s, t, p) for n in names for s, t, p in variants]
                renderers = []
                for name in dict.fromkeys(n for n, _, _, _ in plans):
                    f = resolve_filter(ctx, PRESETS[name].filter)
                    renderers.append((name, [Renderer(ctx, path, cache_mb=cfg.cache_mb[0], filter=f) for _ in cams]))
                by_name = dict(renderers)
                full_images: dict[tuple[str, int], object] = {}
                for name, stride, tol, pass_mode in plans:
                    # the preset's settings with the plan's subsampling (the preset may subsample)
                    own = ("filter", "subsample", "subsample_tolerance", "subsample_depth_tolerance", "subsample_fit")
                    knobs = {k: v for k, v in PRESETS[name].knobs.items() if k not in own}
                    s = RenderSettings(
                        density_scale=cfg.density_scale,
                        subsample=stride,
                        subsample_tolerance=tol,
                        subsample_depth_tolerance=args.depth_tolerance,
                        subsample_passes=pass_mode,
                        **knobs,  # type: ignore[arg-type]
                    )
                    total, rays, steps, worst = 0.0, 0, 0, float("inf")
                    by_pass = dict.fromkeys(RENDER_KERNELS, 0.0)  # the best frames' time per kind of pass
                    for view, (r, cam) in enumerate(zip(by_name[name], cams, strict=True)):
                        r.render_until_converged(cam, width, height, s)
                        frames = [r.render(cam, width, height, s) for _ in range(args.frames)]
                        best = min(frames, key=lambda f: f.stats.render_s)
                        total += best.stats.render_s
                        for kernel in RENDER_KERNELS:
                            by_pass[kernel] += best.stats.kernels.get(kernel, (0, 0.0))[1]
                        rays += frames[-1].stats.rays
                        steps += frames[-1].stats.steps
                        if stride == 1:
                            full_images[(name, view)] = frames[-1].rgba
                        else:
                            psnr = image_errors(frames[-1].rgba, full_images[(name, view)])["psnr"]
                            worst = min(worst, psnr)
                    case = f"{scene} {name}" + (f" subsample {stride}/{tol:g} {pass_mode}" if stride > 1 else "")
                    row = {"case": case, "scene": scene, "size": f"{width}x{height}", "preset": name}
                    row |= {"subsample": stride, "passes": pass_mode}
                    row |= {"tolerance": tol, "seconds": total, "rays": rays / (width * height * len(cams))}
                    row |= {"psnr_vs_full": worst if stride > 1 else None, "steps": steps}
                    row |= {f"{kernel}_seconds": by_pass[kernel] for kernel in RENDER_KERNELS}
                    rows.append(row)
                    db = f"{worst:6.2f} dB" if stride > 1 else "    full"
                    split = " / ".join(f"{1e3 * by_pass[k]:.3f}" for k in RENDER_KERNELS)
                    print(f"{scene:>7} {width}x{height} {name:>9} subsample {stride} tol {tol:4.2f} {pass_mode:>6}: "
                          f"{total * 1e3:8.3f} ms  rays {100 * row['rays']:5.1f} %  {steps / 1e6:8.3f} M steps  {db}"
                          + (f"  (first pass / listed / fills / compositing {split} ms)" if stride > 1 else ""),
                          flush=True)  # fmt: skip
                for _, rs in renderers:
                    for r in rs:
                        r.close()
    print(f"\ndevice: {ctx.info.label}")
    for row in rows:
        if row["preset"] == "accurate" and row["subsample"] == 1:
            base = row
        else:
            x, w = base["seconds"] / row["seconds"], base["steps"] / max(row["steps"], 1)
            print(f"{row['scene']} {row['size']} {row['preset']} subsample {row['subsample']} "
                  f"tol {row['tolerance']} {row['passes']}: {x:.2f}x quicker than accurate, "
                  f"{w:.2f}x fewer march steps")  # fmt: skip
    if args.json:
        doc = {"bench": "subsample", "device": ctx.info.label, "rows": rows}
        Path(args.json).write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
