"""What a step of the render kernel costs on a device: its compiler report, and time against steps.

    python bench/kernel_report.py [--device pocl|nvidia|P:D] [--out DIR] [--sizes 64x64,512x512]
                                  [--views 2] [--passes]

On the trade-off sweep's torus (depth 6, 8^3 bricks) and first two views, it prints the
render kernel's private memory per work item and, on NVIDIA's driver, the register and stack
report of its compiler for whole and split rays and for the fill passes (``-cl-nv-verbose``;
the PTX goes to ``DIR/render.ptx``, ``DIR/render_split.ptx``, their builds for the presets'
frames, ``DIR/render_specialized.ptx`` and ``DIR/render_split_specialized.ptx``, and
``DIR/render_fill.ptx``).
Then it times
the fast preset traced at every pixel and the accurate preset with ``max_steps`` capped at
1, 2, 4, ... steps per ray (best of 10 warm frames): while the cap is below the longest ray,
the slope of time against the cap is what one step of the longest ray costs, the latency
that bounds a frame too small to fill the device. ``--passes`` adds the fast preset as it is
set (subsampled where the frame fits the device), with each cap's time split by pass: the
first rays, the listed pixels, the fills and the split rays' compositing.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import pyopencl as cl  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench/: the sweep's configuration
from bench_tradeoff import FULL  # noqa: E402

from gv.cl.device import get_context  # noqa: E402
from gv.cl.programs import _options, kernel_source  # noqa: E402
from gv.pipelines.sweep_config import default_scenes  # noqa: E402
from gv.runtime.cache import resolve_filter  # noqa: E402
from gv.runtime.camera import orbit  # noqa: E402
from gv.runtime.presets import PRESETS  # noqa: E402
from gv.runtime.renderer import RENDER_KERNELS, Renderer  # noqa: E402
from gv.runtime.settings import RenderSettings  # noqa: E402
from gv.runtime.specialize import frame_defines  # noqa: E402
from gv.runtime.subsample import fill_defines  # noqa: E402

CAPS = (1, 2, 4, 8, 16, 32, 64, 128, 256, 1 << 16)


def compiler_report(ctx, renderer: Renderer, out: Path | None) -> None:
    kernel = renderer.kernel
    info = cl.kernel_work_group_info
    private = kernel.get_work_group_info(info.PRIVATE_MEM_SIZE, ctx.device)
    most = kernel.get_work_group_info(info.WORK_GROUP_SIZE, ctx.device)
    print(f"render kernel: {private} B private memory per work item, work groups up to {most}")
    if "NVIDIA" not in ctx.device.platform.name:
        return
    # the whole rays' build, the split rays' (runtime/segments.py) and the fill passes' of a
    # GPU (runtime/subsample.py)
    spec = frame_defines(RenderSettings(level_filter="nearest"), traced_pixel=False, bvh=False)
    builds = [
        ("render", "render.cl", renderer.cache.defines()),
        ("render_split", "render.cl", renderer.cache.defines() | {"GV_SPLIT_RAYS": 1}),
        # the build a GPU draws the presets' frames with (runtime/specialize.py)
        ("render_specialized", "render.cl", renderer.cache.defines() | spec),
        ("render_split_specialized", "render.cl", renderer.cache.defines() | {"GV_SPLIT_RAYS": 1} | spec),
        ("render_fill", "render_fill.cl", fill_defines(local_counters=True)),
    ]
    for build_name, source, defines in builds:
        options = [*_options(defines), "-cl-nv-verbose"]
        program = cl.Program(ctx.context, kernel_source(source)).build(options=options)
        log = program.get_build_info(ctx.device, cl.program_build_info.LOG)
        print(f"{build_name}:")
        for line in log.splitlines():
            if any(w in line for w in ("registers", "stack", "spill", "Function properties")):
                print("  " + line.strip())
        if out is not None:
            ptx = program.get_info(cl.program_info.BINARIES)[0].rstrip(b"\0")  # ptxas refuses a NUL
            (out / f"{build_name}.ptx").write_bytes(ptx)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default=None, help="write the PTX here (NVIDIA)")
    ap.add_argument("--sizes", default="64x64,512x512")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--report-only", action="store_true", help="the compiler's report, no timing")
    ap.add_argument("--timing-only", action="store_true", help="the timing, no compiler's report")
    ap.add_argument("--views", type=int, default=2, help="views of the sweep to time, from the first")
    ap.add_argument(
        "--passes",
        action="store_true",
        help="also the fast preset as set (subsampled where it fits), its time split by pass",
    )
    args = ap.parse_args(argv)
    from gv.tools.hypertexture import bake

    ctx = get_context(args.device)
    out = Path(args.out) if args.out else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    sizes = [tuple(int(v) for v in wh.lower().split("x")) for wh in args.sizes.split(",")]
    print(f"device: {ctx.info.label}")
    with tempfile.TemporaryDirectory(prefix="gv-kernel-report-") as tmp:
        path = Path(tmp) / "torus.gvo"
        params = default_scenes()["torus"]
        bake(ctx, dataclasses.replace(params, brick=FULL.brick[0], max_depth=FULL.max_depth[0]), path)
        f = resolve_filter(ctx, "auto")
        with Renderer(ctx, path, cache_mb=FULL.cache_mb[0], filter=f) as r:
            if not args.timing_only:
                compiler_report(ctx, r, out)
            if args.report_only:
                return 0
            # whole rays: the report times the longest ray's steps
            plans = {
                "fast traced": dict(PRESETS["fast"].knobs, subsample=1),
                "accurate": dict(PRESETS["accurate"].knobs, ray_segments=1),
            }
            if args.passes:
                plans["fast"] = dict(PRESETS["fast"].knobs)
            for width, height in sizes:
                for view in FULL.views[: args.views]:
                    cam = orbit(*view)
                    for name, knobs in plans.items():
                        base = RenderSettings(density_scale=FULL.density_scale, **knobs)
                        r.render_until_converged(cam, width, height, base)
                        cells, by_pass = [], {k: [] for k in RENDER_KERNELS}
                        for cap in CAPS:
                            s = dataclasses.replace(base, max_steps=cap)
                            frames = [r.render(cam, width, height, s, download=False).stats for _ in range(args.frames)]
                            best = min(frames, key=lambda f: f.render_s)
                            cells.append(f"{1e6 * best.render_s:7.1f}")
                            for k in RENDER_KERNELS:
                                by_pass[k].append(f"{1e6 * best.kernels.get(k, (0, 0.0))[1]:7.1f}")
                        print(f"{width}x{height} view {view} {name:>11}: " + " ".join(cells) + " us")
                        if name == "fast":  # a subsampled frame's passes (runtime/renderer.py)
                            for k in RENDER_KERNELS:
                                print(
                                    f"{'':>{len(str(width)) + len(str(height)) + len(str(view)) + 7}}"
                                    f"{k:>14}: " + " ".join(by_pass[k]) + " us"
                                )
    print("columns: max_steps " + " ".join(str(c) for c in CAPS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
