"""Frame time of each named preset on the trade-off sweep's scenes and views, without references.

    python bench/bench_presets.py [--device pocl|nvidia|P:D] [--json OUT] [--quick] [--frames 5]
                                  [--sizes WxH,WxH...] [--filters auto,hw,sw] [--empty-runs on,off]
                                  [--zero-blocks auto,on,off] [--ray-segments 1,0,4]
                                  [--reference-pixels N] [--fill-tile 16|32]
                                  [--reference-dir DIR] [--jobs J] [--references-only]

The sweep (bench/bench_tradeoff.py) measures time and error for every configuration and picks
the presets; the error of a configuration does not depend on the device (the same kernels, the
software filter), its time does. This times the three presets of runtime/presets.py alone on
the sweep's bakes (torus and nebula, depth 6, 8^3 bricks) and views (three 64x64 views), as
the sweep does: the render kernel's device time, best of ``--frames`` warm frames, summed over
the views; then the fast preset's speed-up over the accurate one per scene, and its ratio of
march steps (FrameStats.steps: the work, which timing noise does not blur). ``--sizes`` times
the same views at other image sizes too (on a GPU the sweep's 64x64 keeps only a few warps
busy, so its times are the latency of the longest rays; larger images show the throughput).
``--filters`` times each preset with each of these brick filters instead of its own ("auto":
images on GPUs, software on CPUs). ``--empty-runs on,off`` times each with and without the
empty runs (runtime/empty_runs.py: empty nodes crossed a cube at a time, or one by one).
``--zero-blocks on,off`` times each with rays jumping the zero blocks of bricks and without
(runtime/zero_blocks.py; "auto", the default, is the renderer's choice: on CPUs only).
``--ray-segments 1,0`` times each with its passes' rays whole and split (runtime/segments.py;
0 is "auto"; default: the preset's own), ``--segment-items N`` with N work items a compute unit
for a split pass instead of runtime/segments.py's.
``--reference-pixels N`` also measures each preset's last frame of each view against the
analytic reference at N of its pixels (pipelines/reference_sample.py: those outside the
scene's cube exactly, a sample of the others with a 95 % interval), at the sweep's reference
step; the samples are marched first, ``--jobs`` at a time, and kept in ``--reference-dir``
(march them on one machine, carry the folder to another; ``--references-only`` stops there).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import itertools
import json
import os
import sys
import tempfile
from pathlib import Path

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench/: the sweep's configurations
from bench_tradeoff import FULL, QUICK  # noqa: E402

from gv.cl.device import get_context  # noqa: E402
from gv.pipelines.reference_sample import hypertexture_sample  # noqa: E402
from gv.pipelines.sweep_config import default_scenes  # noqa: E402
from gv.pipelines.tradeoff import warm_render_time  # noqa: E402
from gv.runtime import segments, subsample  # noqa: E402
from gv.runtime.cache import resolve_filter  # noqa: E402
from gv.runtime.camera import orbit  # noqa: E402
from gv.runtime.presets import PRESETS  # noqa: E402
from gv.runtime.renderer import Renderer  # noqa: E402
from gv.runtime.settings import RenderSettings  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--quick", action="store_true", help="the quick sweep's bakes and views (a smoke run)")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--sizes", default=None, help="image sizes WxH,... (default: the sweep's)")
    ap.add_argument("--filters", default=None, help="brick filters to time each preset with (default: its own)")
    ap.add_argument("--empty-runs", default="on", help="on, off or on,off: empty runs in the node table")
    ap.add_argument("--zero-blocks", default="auto", help="auto, on, off or a list: zero-block jumps")
    ap.add_argument("--ray-segments", default=None, help="ray segments to time each preset with, e.g. 1,0")
    ap.add_argument("--segment-items", type=int, default=None, help="work items a compute unit for split rays")
    ap.add_argument("--fill-tile", type=int, default=None, help="pixels a side of a tile the fills take a group")
    ap.add_argument("--reference-pixels", type=int, default=0, help="judge each frame at N reference pixels a view")
    ap.add_argument("--reference-dir", default=None, help="keep (and reuse) the reference samples here")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="reference samples marched at once")
    ap.add_argument("--references-only", action="store_true", help="march and keep the reference samples, no frames")
    args = ap.parse_args(argv)
    if args.segment_items:
        segments.SEGMENT_ITEMS_PER_COMPUTE_UNIT = args.segment_items
    if args.fill_tile:
        subsample.FILL_TILE = args.fill_tile
    if args.references_only and not (args.reference_pixels > 0 and args.reference_dir):
        ap.error("--references-only needs --reference-pixels and --reference-dir")
    from gv.tools.hypertexture import bake

    cfg = QUICK if args.quick else FULL
    sizes = [(cfg.width, cfg.height)]
    if args.sizes:
        sizes = [tuple(int(v) for v in wh.lower().split("x")) for wh in args.sizes.split(",")]
    filters = args.filters.split(",") if args.filters else [None]
    runs = [v == "on" for v in args.empty_runs.split(",")]
    if not set(args.empty_runs.split(",")) <= {"on", "off"}:
        ap.error(f"--empty-runs {args.empty_runs}: a list of on and off")
    zero_choices = {"auto": None, "on": True, "off": False}
    if not set(args.zero_blocks.split(",")) <= set(zero_choices):
        ap.error(f"--zero-blocks {args.zero_blocks}: a list of auto, on and off")
    zeros = [zero_choices[v] for v in args.zero_blocks.split(",")]
    splits = [int(v) for v in args.ray_segments.split(",")] if args.ray_segments else [None]
    cams = [orbit(d, az, el) for d, az, el in cfg.views]
    bake_knobs = {"brick": cfg.brick[0], "max_depth": cfg.max_depth[0]}
    scenes = {k: dataclasses.replace(p, **bake_knobs) for k, p in default_scenes().items()}
    refs = sample_references(scenes, cams, sizes, cfg, args) if args.reference_pixels > 0 else {}
    if args.references_only:
        return 0
    ctx = get_context(args.device)
    rows, speedups, step_ratios = [], {}, {}
    with tempfile.TemporaryDirectory(prefix="gv-bench-presets-") as tmp:
        for scene, params in scenes.items():
            path = Path(tmp) / f"{scene}.gvo"
            bake(ctx, params, path)
            for (width, height), chosen, empty_runs, zero, split in itertools.product(
                sizes, filters, runs, zeros, splits
            ):
                seconds: dict[str, float] = {}
                steps: dict[str, int] = {}
                size = f"{width}x{height}x{len(cams)} views"
                tag = ("" if chosen is None else f" {chosen}") + ("" if empty_runs else " no-runs")
                tag += {None: "", True: " zero-blocks", False: " no-zero-blocks"}[zero]
                tag += "" if split is None else f" segments {split or 'auto'}"
                for name, preset in PRESETS.items():
                    knobs = dict(preset.knobs)
                    if split is not None:
                        knobs["ray_segments"] = split
                    s = RenderSettings(density_scale=cfg.density_scale, **knobs)  # type: ignore[arg-type]
                    filter = resolve_filter(ctx, str(preset.filter if chosen is None else chosen))
                    total, total_steps, strides, errors = 0.0, 0, set(), []
                    for view, cam in enumerate(cams):
                        with Renderer(
                            ctx, path, cache_mb=cfg.cache_mb[0], filter=filter, empty_runs=empty_runs, zero_blocks=zero
                        ) as r:
                            best, _, last = warm_render_time(r, cam, width, height, s, args.frames)
                            total += best
                            total_steps += last.stats.steps
                            strides.add(last.stats.subsample)
                            if refs:
                                errors.append(refs[scene, view, width, height].errors(last.rgba))
                    seconds[name], steps[name] = total, total_steps
                    case = f"{scene} {name}{tag}"
                    row = {"case": case, "size": size, "filter": filter, "empty_runs": empty_runs, "zero_blocks": zero}
                    row |= {"seconds": total, "fps": len(cams) / total, "steps": total_steps}
                    row["subsample"] = sorted(strides)  # the strides drawn with (subsample_fit may lower it)
                    accuracy = ""
                    if errors:  # the worst view, as the sweep judges a configuration
                        worst = min(errors, key=lambda e: e["psnr"])
                        row |= {"views": errors} | {k: worst[k] for k in ("psnr", "psnr_low", "psnr_high")}
                        accuracy = f", {worst['psnr']:.2f} dB ({worst['psnr_low']:.2f}-{worst['psnr_high']:.2f})"
                    rows.append(row)
                    print(f"{scene:>7} {width}x{height} {name:>9}{tag} ({filter}): {total * 1e3:8.3f} ms, "
                          f"{total_steps / 1e6:8.3f} M steps, stride {'/'.join(map(str, sorted(strides)))}"
                          f"{accuracy}", flush=True)  # fmt: skip
                key = f"{scene} {width}x{height}{tag}"
                speedups[key] = seconds["accurate"] / seconds["fast"]
                step_ratios[key] = steps["accurate"] / max(steps["fast"], 1)
    print(f"\ndevice: {ctx.info.label}")
    for case, x in speedups.items():
        print(f"{case}: fast is {x:.2f}x quicker than accurate (goal 5x), {step_ratios[case]:.2f}x fewer march steps")
    if args.json:
        doc = {"bench": "presets", "device": ctx.info.label, "rows": rows, "speedup_fast_vs_accurate": speedups}
        doc["steps_fast_vs_accurate"] = step_ratios
        Path(args.json).write_text(json.dumps(doc, indent=1))
    return 0


def sample_references(scenes: dict, cams: list, sizes: list, cfg, args) -> dict:
    """{(scene, view, width, height): ReferenceSample}, marched ``args.jobs`` at a time."""
    kw = {"pixels": args.reference_pixels, "density_scale": cfg.density_scale, "dt": cfg.reference_dt}
    kw["cache_dir"] = args.reference_dir
    keys = [(scene, view, w, h) for scene in scenes for view in range(len(cams)) for w, h in sizes]
    with concurrent.futures.ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = {k: pool.submit(hypertexture_sample, scenes[k[0]], cams[k[1]], k[2], k[3], **kw) for k in keys}
        out = {k: f.result() for k, f in futures.items()}
    for (scene, view, w, h), ref in out.items():
        print(f"reference {scene} view {view} {w}x{h}: {len(ref.pixels)} of {len(ref.covered)} covered pixels, "
              f"dt {ref.dt:g}, halving changes them by {ref.halving_psnr:.1f} dB", flush=True)  # fmt: skip
    return out


if __name__ == "__main__":
    sys.exit(main())
