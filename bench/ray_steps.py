"""How the steps of a first pass's rays spread: what bounds the pass on a GPU.

    python bench/ray_steps.py [--device pocl|nvidia|P:D] [--size 1920x1080] [--stride 4] [--preset fast]

On the trade-off sweep's bakes and views, the preset's frame traced at every pixel is drawn
again with ``max_steps`` cut at 1, 2, 3, ... steps; a pixel's steps are the fewest that leave
it as it is uncut (zero blocks off, as on GPUs; software filter). For the rays of a first pass
of ``--stride`` (every stride-th pixel of every stride-th row) it prints their mean and
longest steps and how many take more than 8, 16, 24 and 32: on a GPU such a pass, about as
many rays as the device holds at once, lasts about as long as its longest rays. A count, the
same on every device for the same kernels; a model of a GPU's time, not a measurement of it.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench/: the sweep's configurations
from bench_tradeoff import FULL  # noqa: E402

from gv.cl.device import get_context  # noqa: E402
from gv.pipelines.sweep_config import default_scenes  # noqa: E402
from gv.runtime.cache import resolve_filter  # noqa: E402
from gv.runtime.camera import orbit  # noqa: E402
from gv.runtime.presets import PRESETS  # noqa: E402
from gv.runtime.renderer import Renderer  # noqa: E402
from gv.runtime.settings import RenderSettings  # noqa: E402

CAPS = (1, 2, 3, 4, 5, 6, 7, 8, 10, 12, 14, 16, 18, 20, 24, 28, 32, 36, 40, 48, 56, 64, 80, 96, 128, 192, 256, 1 << 16)


def pixel_steps(r: Renderer, cam, width: int, height: int, s: RenderSettings) -> np.ndarray:
    """Per pixel, the fewest of CAPS that leave it as uncut (an upper bound of its steps)."""
    full = r.render_until_converged(cam, width, height, s, max_frames=64)
    steps = np.full((height, width), CAPS[-1], dtype=np.int64)
    done = np.zeros((height, width), dtype=bool)
    for cap in CAPS:
        cut = r.render(cam, width, height, dataclasses.replace(s, max_steps=cap))
        same = np.all(cut.rgba == full.rgba, axis=-1) & (cut.depth == full.depth)
        steps[same & ~done] = cap
        done |= same
        if done.all():
            break
    return steps


def main(argv: list[str] | None = None) -> int:
    from gv.tools.hypertexture import bake

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--stride", type=int, default=4)
    ap.add_argument("--preset", default="fast")
    args = ap.parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split("x"))
    ctx = get_context(args.device)
    settings = PRESETS[args.preset].settings(density_scale=FULL.density_scale)
    settings = dataclasses.replace(settings, subsample=1, ray_segments=1)
    print(f"device: {ctx.info.label}; {args.preset} at {width}x{height}, a first pass of stride {args.stride}")
    with tempfile.TemporaryDirectory(prefix="gv-ray-steps-") as tmp:
        for scene, params in default_scenes().items():
            path = Path(tmp) / f"{scene}.gvo"
            bake(ctx, dataclasses.replace(params, brick=FULL.brick[0], max_depth=FULL.max_depth[0]), path)
            for view in FULL.views:
                with Renderer(
                    ctx, path, cache_mb=FULL.cache_mb[0], filter=resolve_filter(ctx, "sw"), zero_blocks=False
                ) as r:
                    first = pixel_steps(r, orbit(*view), width, height, settings)[:: args.stride, :: args.stride]
                over = ", ".join(f">{n}: {int((first > n).sum()):,}" for n in (8, 16, 24, 32))
                print(f"{scene:>6} view {view}: {first.size:,} rays, mean {first.mean():.1f} steps, "
                      f"longest {first.max()}; {over}", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
