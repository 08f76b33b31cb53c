"""The longest ray of each preset's views, in march steps: what bounds a small frame on a GPU.

    python bench/longest_rays.py [--device pocl|nvidia|P:D] [--sizes 64x64,512x512] [--zero-blocks auto|on|off]

On a GPU a frame of the trade-off sweep's size (64x64: a few warps) takes about as long as its
longest ray, whatever the others cost; a large frame takes about as long as all its steps.
This prints both measures of work for each preset (and the fast one traced at every pixel)
on the sweep's bakes and views: the longest ray per view, found by halving ``max_steps``
until the image stops changing (a ray cut short changes its pixel), and the march steps and
rays of the whole frame (FrameStats). The counts are the same on every device for the same
kernels and filter, except that zero-block jumps are on only on CPUs by default: ``--zero-blocks
off`` counts what a GPU does. They are a model of the GPU's time, not a measurement of it.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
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
from gv.runtime.renderer import FrameResult, Renderer  # noqa: E402
from gv.runtime.settings import RenderSettings  # noqa: E402

MAX_PROBE = 1 << 14  # steps of the longest ray sought at most


def longest_ray(renderer: Renderer, cam, width: int, height: int, settings: RenderSettings) -> tuple[int, FrameResult]:
    """(the fewest ``max_steps`` that leave the converged frame unchanged, that frame)."""
    full = renderer.render_until_converged(cam, width, height, settings, max_frames=64)
    lo, hi = 1, MAX_PROBE
    while lo < hi:
        mid = (lo + hi) // 2
        cut = renderer.render(cam, width, height, dataclasses.replace(settings, max_steps=mid))
        if np.array_equal(cut.rgba, full.rgba):
            hi = mid
        else:
            lo = mid + 1
    return lo, full


def main(argv: list[str] | None = None) -> int:
    from gv.tools.hypertexture import bake

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--sizes", default="64x64", help="image sizes WxH,...")
    ap.add_argument("--zero-blocks", choices=("auto", "on", "off"), default="off")
    args = ap.parse_args(argv)
    sizes = [tuple(int(v) for v in wh.lower().split("x")) for wh in args.sizes.split(",")]
    zero = {"auto": None, "on": True, "off": False}[args.zero_blocks]
    ctx = get_context(args.device)
    cams = [orbit(d, az, el) for d, az, el in FULL.views]
    variants = {name: dict(p.knobs) for name, p in PRESETS.items()}
    variants["fast, every pixel"] = dict(variants["fast"], subsample=1)
    print(f"device: {ctx.info.label}, zero blocks {args.zero_blocks}")
    with tempfile.TemporaryDirectory(prefix="gv-longest-") as tmp:
        for scene, params in default_scenes().items():
            path = Path(tmp) / f"{scene}.gvo"
            bake(ctx, dataclasses.replace(params, brick=FULL.brick[0], max_depth=FULL.max_depth[0]), path)
            for (width, height), (name, knobs) in itertools.product(sizes, variants.items()):
                settings = RenderSettings(density_scale=FULL.density_scale, **knobs)  # type: ignore[arg-type]
                longest, steps, rays = [], 0, 0
                for cam in cams:
                    with Renderer(
                        ctx, path, cache_mb=FULL.cache_mb[0], filter=resolve_filter(ctx, "sw"), zero_blocks=zero
                    ) as r:
                        n, frame = longest_ray(r, cam, width, height, settings)
                    longest.append(n)
                    steps += frame.stats.steps
                    rays += frame.stats.rays
                print(f"{scene:>7} {width}x{height} {name:>17}: longest rays {', '.join(map(str, longest))} "
                      f"(sum {sum(longest)}), {steps:,} steps, {rays:,} rays", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
