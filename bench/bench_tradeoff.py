"""Speed/accuracy trade benchmark: `gv-render tradeoff` on the torus and nebula scenes.

    python bench/bench_tradeoff.py [--device pocl|nvidia|P:D] [--json OUT] [--quick] [--out DIR]
                                   [--grid-only] [--pixel-samples K] [--config SWEEP.toml]

Runs the sweep of pipelines/tradeoff.py (64x64 views, depth-6 bakes; --quick: 32x32, depth 4,
a smaller grid), prints the presets it derives and whether the goals are met
(accurate >= 45 dB, fast > 30 dB and >= 5x quicker), and writes rows per preset for
bench/run_all.py. ``--out`` keeps the CSV, JSON and PNG of the sweep. ``--pixel-samples K``
also measures every row against each pixel's mean over K x K reference rays (K^2 times the
reference's cost: 4 took about 19 minutes for the six 64x64 views on PoCL's 2-core machine,
the centre-ray references included). ``--config`` runs the sweep of a configuration file
instead (``gv-render tradeoff``'s TOML, e.g. bench/tradeoff_gpu.toml, the GPU suite's).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gv.cl.device import get_context  # noqa: E402
from gv.pipelines.cli_tradeoff import preset_table, write_outputs  # noqa: E402
from gv.pipelines.sweep_config import OTHER_KNOBS, SweepConfig, default_scenes, load_config  # noqa: E402
from gv.pipelines.tradeoff import Sweep  # noqa: E402

FULL = SweepConfig(
    width=64,
    height=64,
    step_factor=(0.5, 1.0, 2.0, 4.0, 8.0),
    lod_bias=(0.25, 0.35, 0.5, 0.6, 0.7, 1.0),
    opacity_cutoff=(0.95, 0.98, 0.995),
    level_filter=("linear", "nearest"),
    # traced at every pixel, and subsampled as the fast preset is (bench/tradeoff_subsample.toml
    # sweeps the strides and tolerances): the suite's sweep then holds the presets' settings
    subsample=(1, 4),
    subsample_tolerance=(0.3,),
    subsample_depth_tolerance=(0.1,),
    max_depth=(6, 5),  # depth 5 leaves the torus 0.6 dB short of 45 dB at lod_bias 0.25
    frames=5,  # the best of 5 warm frames: robust to other processes on a shared CPU
    reference_dt=0.002,  # halving it changes the image by ~70 dB (reported in the JSON)
)
QUICK = SweepConfig(
    width=32,
    height=32,
    views=((3.0, 30.0, 35.0), (4.5, 260.0, 70.0)),
    step_factor=(0.25, 1.0, 2.0),
    lod_bias=(0.25, 0.5, 1.0),
    opacity_cutoff=(0.98, 0.999),
    level_filter=("linear", "nearest"),
    cache_mb=(256.0, 1.0),
    max_depth=(4, 3),
    frames=2,
    reference_dt=0.004,
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--quick", action="store_true", help="small images and grid (a smoke run)")
    ap.add_argument("--out", default=None, help="keep tradeoff.csv/.json/.png here")
    ap.add_argument("--grid-only", action="store_true", help="the presets' grid alone, no bake/filter/cache variants")
    ap.add_argument(
        "--pixel-samples", type=int, default=1, help="also judge against each pixel's mean over K x K rays (slow)"
    )
    ap.add_argument("--config", default=None, help="the sweep of this TOML file (its scenes too)")
    args = ap.parse_args(argv)
    ctx = get_context(args.device)
    cfg, scenes = (QUICK if args.quick else FULL), default_scenes()
    if args.config:
        cfg, scenes = load_config(args.config)
    if args.grid_only:
        cfg = dataclasses.replace(cfg, **{k: getattr(cfg, k)[:1] for k in OTHER_KNOBS})
    if args.pixel_samples != 1:
        cfg = dataclasses.replace(cfg, pixel_samples=args.pixel_samples)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="gv-bench-tradeoff-") as tmp:
        sweep = Sweep(cfg, scenes, Path(tmp), ctx=ctx, log=lambda t: print(t, flush=True))
        result = sweep.run()
    device = f"{ctx.info.platform} / {ctx.info.name}"
    result["device"] = device
    result["sweep_wall_s"] = time.perf_counter() - t0
    if args.out:
        write_outputs(result, Path(args.out))
    print(f"\ndevice: {device}\n{preset_table(result)}")
    rows = []
    for scene, g in result["goals"].items():
        for name in ("fast", "balanced", "accurate"):
            rows.append(
                {"case": f"{scene} {name}", "size": f"{cfg.width}x{cfg.height}x{len(cfg.views)} views"}
                | {"seconds": g[name]["seconds"], "psnr": g[name]["worst_psnr"]}
                | {"fps": len(cfg.views) / g[name]["seconds"] if g[name]["seconds"] > 0 else 0.0}
            )  # fmt: skip
    if args.json:
        doc = {"bench": "tradeoff", "device": device, "rows": rows, "presets": result["presets"]}
        doc |= {"goals": result["goals"], "references": result["references"]}
        Path(args.json).write_text(json.dumps(doc, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
