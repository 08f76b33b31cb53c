"""Brick uploads from a cold cache: one scatter launch per batch against one copy per brick.

    python bench/bench_upload.py [--device pocl|nvidia|P:D] [--json OUT] [--quick]
                                 [--depth 6] [--size 256] [--repeat 3]

Bakes the torus hypertexture (depth 6: about 26,000 bricks), then renders one view from a cold
cache until it converges, for each pool (3D images, ``hw``; a buffer, ``sw``) and each upload
method: ``scatter`` (kernels/upload.cl, one launch per batch of staged bricks; images need
cl_khr_3d_image_writes) and ``copy`` (one copy command per brick and channel). The time is
the device time of every upload command (the staging copy, the scatter or the copies, the
node-slot update) summed over the frames, best of ``--repeat``; throughput is the bytes placed
in the pool over that time. Which method the renderer uses where is said in
runtime/cache.py (``BrickCache``, ``upload="auto"``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gv.cl.device import get_context  # noqa: E402
from gv.pipelines import bake_hypertexture  # noqa: E402
from gv.runtime.camera import orbit  # noqa: E402
from gv.runtime.renderer import Renderer  # noqa: E402
from gv.runtime.settings import RenderSettings  # noqa: E402

UPLOAD_KERNELS = ("upload_bricks", "pool_copy", "pool_scatter", "set_slots")


def cold_upload(ctx, path: Path, filter: str, scatter: bool, size: int) -> dict:
    # "scatter" forces it on any device with image writes, where "auto" would copy
    with Renderer(ctx, path, cache_mb=2048, filter=filter, upload="scatter" if scatter else "copy") as r:
        if scatter and not r.cache.scatter:
            return {"skipped": "no cl_khr_3d_image_writes"}
        res = r.render_until_converged(orbit(3.0, 30.0, 35.0), size, size, RenderSettings(), max_frames=30)
        seconds = sum(h.kernels.get(k, (0, 0.0))[1] for h in res.history for k in UPLOAD_KERNELS)
        return {
            "seconds": seconds,
            "bricks": sum(h.uploads for h in res.history),
            "bytes": sum(h.bytes_uploaded for h in res.history),
            "frames": len(res.history),
        }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--quick", action="store_true", help="a shallow bake and one repeat (a smoke run)")
    ap.add_argument("--depth", type=int, default=6)
    ap.add_argument("--size", type=int, default=256, help="image side: the view decides which bricks load")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    if args.quick:
        args.depth, args.size, args.repeat = 4, 64, 1
    ctx = get_context(args.device)
    rows = []
    with tempfile.TemporaryDirectory(prefix="gv-bench-upload-") as tmp:
        path = Path(tmp) / "torus.gvo"
        bake_hypertexture(path, {"shape": {"kind": "torus"}}, depth=args.depth, device=ctx)
        for filter in ("hw", "sw"):
            if filter == "hw" and not ctx.supports_images:
                continue
            for method in ("scatter", "copy"):
                runs = [cold_upload(ctx, path, filter, method == "scatter", args.size) for _ in range(args.repeat)]
                if "skipped" in runs[0]:
                    print(f"{filter} {method}: skipped ({runs[0]['skipped']})")
                    continue
                best = min(runs, key=lambda r: r["seconds"])
                row = {"case": f"{filter} {method}", "size": f"{best['bricks']} bricks", **best}
                row |= {"throughput": best["bytes"] / best["seconds"] / 1e9, "unit": "GB/s"}
                rows.append(row)
                print(
                    f"{filter} {method:>7}: {best['bricks']} bricks, {best['bytes'] / 1e6:.1f} MB in "
                    f"{best['seconds'] * 1e3:.2f} ms ({row['throughput']:.2f} GB/s), {best['frames']} frames",
                    flush=True,
                )
    print(f"\ndevice: {ctx.info.label}, torus depth {args.depth}, {args.size}x{args.size} view")
    if args.json:
        Path(args.json).write_text(json.dumps({"bench": "upload", "device": ctx.info.label, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
