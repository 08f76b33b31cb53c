"""One frame of a preset on the sweep's torus after the cache has converged, for a profiler.

    python bench/one_frame.py [--device nvidia] [--preset fast] [--size 1920x1080]

It prints how many launches of kernels named *render* the convergence made and how many the
frame made (what a profiler skips and what it records: bench/gpu-floor.sh), then the
frame's device time per kernel in microseconds.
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
from gv.pipelines.sweep_config import default_scenes  # noqa: E402
from gv.runtime.cache import resolve_filter  # noqa: E402
from gv.runtime.camera import orbit  # noqa: E402
from gv.runtime.presets import PRESETS  # noqa: E402
from gv.runtime.renderer import Renderer  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--size", default="1920x1080")
    args = ap.parse_args(argv)
    from gv.tools.hypertexture import bake

    width, height = (int(v) for v in args.size.lower().split("x"))
    launches = [0]
    enqueue = cl.enqueue_nd_range_kernel

    def counted(queue, kernel, *rest, **kw):
        launches[0] += "render" in kernel.function_name
        return enqueue(queue, kernel, *rest, **kw)

    cl.enqueue_nd_range_kernel = counted  # every launch goes through gv.cl.timing's call of it
    ctx = get_context(args.device)
    with tempfile.TemporaryDirectory(prefix="gv-one-frame-") as tmp:
        path = Path(tmp) / "torus.gvo"
        params = dataclasses.replace(default_scenes()["torus"], brick=FULL.brick[0], max_depth=FULL.max_depth[0])
        bake(ctx, params, path)
        preset = PRESETS[args.preset]
        with Renderer(ctx, path, cache_mb=FULL.cache_mb[0], filter=resolve_filter(ctx, preset.filter)) as r:
            s = preset.settings(density_scale=FULL.density_scale)
            cam = orbit(*FULL.views[0])
            launches[0] = 0
            r.render_until_converged(cam, width, height, s)
            skip, launches[0] = launches[0], 0
            stats = r.render(cam, width, height, s, download=False).stats
            times = {k: round(v[1] * 1e6, 1) for k, v in stats.kernels.items()}
            print(f"SKIP {skip} COUNT {launches[0]}")
            print(f"{ctx.info.label}: {args.preset} {width}x{height}, device time per kernel (us): {times}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
