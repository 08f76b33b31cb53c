"""Soak: thousands of frames in one process, the camera flying from far away into the volume and
back, through a pool of a tenth of the file's bricks.

    python bench/soak_out_of_core.py [--device pocl|nvidia|P:D] [--frames 10000] [--size 64x64]
                                     [--depth 5] [--file X.gvo] [--pool-share 0.1] [--json OUT]

Each frame moves the camera a step along a loop (orbit distance 8 -> 1.1 -> 8, turning round
the torus), so the pool keeps swapping bricks. Host memory (RSS, from /proc/self/statm) and the
device memory the renderer holds (its buffers and images, counted as allocated) are sampled
every ``--every`` frames. Every ``--check-every`` frames the frame is checked for holes
against renders of the same view with a pool that holds the file, at full detail and at each
``max_level``: a pixel the full-detail render covers (alpha > 0.5) must show at least half the
alpha of the faintest of those renders there (a coarse level blurs a silhouette; a hole shows
nothing). The run fails (exit 1) on an error, on a frame with a hole, or when the host or device
memory after the first 100 frames grows by more than 5 %.
"""

from __future__ import annotations

import argparse
import json
import math
import os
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
from gv.pipelines import bake_hypertexture  # noqa: E402
from gv.runtime.camera import orbit  # noqa: E402
from gv.runtime.renderer import Renderer  # noqa: E402
from gv.runtime.settings import RenderSettings  # noqa: E402


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def device_bytes(r: Renderer) -> int:
    """Bytes of the device buffers and images the renderer and its cache hold now."""
    seen, total = set(), 0
    for owner in (r, r.cache, r.compactor):
        for value in vars(owner).values():
            if isinstance(value, cl.MemoryObject) and id(value) not in seen:
                seen.add(id(value))
                total += int(value.get_info(cl.mem_info.SIZE))
    return total


def camera_at(frame: int, period: int):
    """The loop: far (8) to close (1.1) and back every ``period`` frames, turning all the while."""
    phase = (frame % period) / period
    dist = 1.1 + (8.0 - 1.1) * (0.5 + 0.5 * math.cos(2 * math.pi * phase))
    return orbit(dist, 360.0 * frame / (3 * period), 20.0 + 15.0 * math.sin(2 * math.pi * frame / (5 * period)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--frames", type=int, default=10000)
    ap.add_argument("--size", default="64x64", help="WxH (or one side)")
    ap.add_argument("--depth", type=int, default=5, help="torus bake (ignored with --file)")
    ap.add_argument("--file", default=None, help="a .gvo file instead of the bake")
    ap.add_argument("--pool-share", type=float, default=0.1, help="pool size, a share of the file's bricks")
    ap.add_argument("--period", type=int, default=400, help="frames of one far-near-far loop")
    ap.add_argument("--every", type=int, default=100, help="frames between memory samples")
    ap.add_argument(
        "--check-every",
        type=int,
        default=10,
        help="frames between checks for holes (0: none; the reference renders' pools fill host memory on a CPU device)",
    )
    ap.add_argument("--json", default=None, help="write the samples here")
    args = ap.parse_args(argv)
    w, _, h = args.size.partition("x")
    size = (int(w), int(h or w))
    ctx = get_context(args.device)
    settings = RenderSettings()
    samples, holes, checked, failure = [], 0, 0, None
    with tempfile.TemporaryDirectory(prefix="gv-soak-") as tmp:
        path = Path(args.file) if args.file else Path(tmp) / "torus.gvo"
        if not args.file:
            bake_hypertexture(path, {"shape": {"kind": "torus"}}, depth=args.depth, device=ctx)
        with Renderer(ctx, path, cache_bricks=1) as probe:
            bricks = len(probe.gvo.bricks)
        cap = max(9, int(bricks * args.pool_share))
        start = time.perf_counter()
        r = Renderer(ctx, path, cache_bricks=cap)
        depth = r.gvo.max_depth
        levels = [*range(depth), None] if args.check_every > 0 else []
        refs = {level: Renderer(ctx, path, cache_mb=4096) for level in levels}
        try:
            uploads = evictions = 0
            for frame in range(args.frames):
                cam = camera_at(frame, args.period)
                try:
                    res = r.render(cam, *size, settings)
                    check = args.check_every > 0 and frame % args.check_every == 0
                    if check:
                        alphas = {}
                        for level, ref in refs.items():
                            s = RenderSettings(max_level=level)
                            alphas[level] = ref.render_until_converged(cam, *size, s).rgba[..., 3]
                except Exception as exc:  # the soak reports any error with its frame
                    failure = f"frame {frame}: {type(exc).__name__}: {exc}"
                    break
                uploads += res.stats.uploads
                evictions += res.stats.evictions
                if not bool(np.isfinite(res.rgba).all()):
                    holes += 1
                elif check:
                    checked += 1
                    floor = np.min(list(alphas.values()), axis=0)
                    inside = alphas[None] > 0.5
                    holes += int(not (res.rgba[..., 3][inside] >= 0.5 * floor[inside]).all())
                if frame % args.every == 0 or frame == args.frames - 1:
                    sample = {
                        "frame": frame,
                        "rss_mb": rss_bytes() / 2**20,
                        "device_mb": device_bytes(r) / 2**20,
                        "uploads": uploads,
                        "evictions": evictions,
                        "seconds": time.perf_counter() - start,
                    }
                    samples.append(sample)
                    print(
                        f"frame {frame:6d}: RSS {sample['rss_mb']:8.1f} MB  device {sample['device_mb']:8.1f} MB  "
                        f"uploads {uploads:8d}  evictions {evictions:8d}  {sample['seconds']:8.1f} s",
                        flush=True,
                    )
        finally:
            r.close()
            for ref in refs.values():
                ref.close()
    after = [s for s in samples if s["frame"] >= 100]
    growth = {k: max(s[k] for s in after) / after[0][k] - 1 if after else 0.0 for k in ("rss_mb", "device_mb")}
    print(
        f"\n{len(samples) and samples[-1]['frame'] + 1} frames, pool {cap} bricks of {bricks} ({args.pool_share:.0%}), "
        f"{size[0]}x{size[1]}; after frame 100 RSS grew {100 * growth['rss_mb']:.2f} %, device memory "
        f"{100 * growth['device_mb']:.2f} %; frames with holes: {holes} of {checked} checked; "
        f"error: {failure or 'none'}"
    )
    print(f"device: {ctx.info.label}")
    if args.json:
        doc = {"bench": "soak_out_of_core", "device": ctx.info.label, "samples": samples, "holes": holes}
        Path(args.json).write_text(json.dumps(doc | {"growth": growth, "error": failure}, indent=1))
    ok = failure is None and holes == 0 and growth["rss_mb"] <= 0.05 and growth["device_mb"] <= 0.05
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
