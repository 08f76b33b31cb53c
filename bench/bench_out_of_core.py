"""Out of core: a pool at a share of a view's working set, against full detail and --max-level.

    python bench/bench_out_of_core.py [--device pocl|nvidia|P:D] [--size 512x512] [--depths 5,7]
                                      [--shares 0.01,0.05,0.25,1] [--file X.gvo ...] [--json OUT]
                                      [--quick]

Bakes the torus hypertexture at each depth (or takes the files given), renders one view (orbit
3.2, 20, 35) until it converges with a pool that holds the whole file: the full-detail image
and its working set (the bricks its last frame sampled and their ancestors). Then, for each
level L, the same view with ``max_level=L`` (its PSNR against full detail and its working set),
and, for each share, a pool of that share of the working set from a cold cache until it settles:
the frames it took, its PSNR against full detail, the PSNR of the deepest ``max_level`` render
whose working set fits in that pool, the deepest complete level, the share of rays at the level
they asked for, the render time of its settled frame, and the uploads and evictions of one more
frame (0 and 0 when nothing thrashes). PSNR is over premultiplied RGBA, peak 1.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gv.cl.device import get_context  # noqa: E402
from gv.pipelines import bake_hypertexture  # noqa: E402
from gv.runtime.camera import orbit  # noqa: E402
from gv.runtime.renderer import Renderer  # noqa: E402
from gv.runtime.settings import RenderSettings  # noqa: E402

CAMERA = (3.2, 20.0, 35.0)
BIG_POOL_MB = 4096.0  # the file's bricks at most (BrickCache caps it)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b) ** 2))
    return 10 * np.log10(1 / mse) if mse else float("inf")


def converge(ctx, path: Path, size: tuple[int, int], settings: RenderSettings, **pool) -> dict:
    with Renderer(ctx, path, **pool) as r:
        cam = orbit(*CAMERA)
        res = r.render_until_converged(cam, *size, settings, max_frames=40)
        working = len(r.cache.working_set(r.frame))
        after = r.render(cam, *size, settings).stats
        return {
            "rgba": res.rgba,
            "frames": len(res.history),
            "working_set": working,
            "capacity": r.cache.capacity,
            "complete": res.stats.complete_level,
            "at_level": res.stats.rays_at_level,
            "ms": 1e3 * after.render_s,
            "after": (after.uploads, after.evictions),
            "converged": res.stats.converged,
            "depth": r.gvo.max_depth,
        }


def bench_file(ctx, path: Path, size: tuple[int, int], shares: list[float]) -> list[dict]:
    s = RenderSettings()
    full = converge(ctx, path, size, s, cache_mb=BIG_POOL_MB)
    levels = {}
    for level in range(full["depth"] + 1):
        res = converge(ctx, path, size, RenderSettings(max_level=level), cache_mb=BIG_POOL_MB)
        levels[level] = (psnr(res["rgba"], full["rgba"]), res["working_set"])
    ws = full["working_set"]
    print(f"\n{path.name}: depth {full['depth']}, {size[0]}x{size[1]}, working set {ws} bricks at full detail")
    print("  --max-level: " + ", ".join(f"{lv}: {p:.2f} dB / {n} bricks" for lv, (p, n) in levels.items()))
    print(
        f"  {'share':>6} {'bricks':>7} {'frames':>6} {'PSNR':>7} {'max-level':>10} {'fit L':>5} {'complete':>8} "
        f"{'at level':>8} {'ms/frame':>9} {'after':>7}"
    )
    rows = []
    for share in shares:
        cap = max(1, int(round(ws * share)))
        res = converge(ctx, path, size, s, cache_bricks=cap)
        fit = max((lv for lv, (_, n) in levels.items() if n <= res["capacity"]), default=None)
        row = {
            "file": path.name,
            "depth": full["depth"],
            "size": f"{size[0]}x{size[1]}",
            "share": share,
            "bricks": res["capacity"],
            "frames": res["frames"],
            "psnr": psnr(res["rgba"], full["rgba"]),
            "fit_level": fit,
            "psnr_max_level": levels[fit][0] if fit is not None else None,
            "complete_level": res["complete"],
            "rays_at_level": res["at_level"],
            "ms": res["ms"],
            "after": res["after"],
        }
        rows.append(row)
        ml = f"{row['psnr_max_level']:.2f}" if fit is not None else "-"
        after = f"{res['after'][0]}/{res['after'][1]}"
        print(
            f"  {share:6.2f} {row['bricks']:7d} {row['frames']:6d} {row['psnr']:7.2f} {ml:>10} "
            f"{'-' if fit is None else fit:>5} {row['complete_level']:8d} {100 * row['rays_at_level']:7.1f}% "
            f"{row['ms']:9.1f} {after:>7}",
            flush=True,
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--size", default="512x512", help="WxH (or one side)")
    ap.add_argument("--depths", default="5,7", help="torus bakes to make (ignored with --file)")
    ap.add_argument("--shares", default="0.01,0.05,0.25,1", help="pool sizes, shares of the view's working set")
    ap.add_argument("--file", action="append", default=[], help="a .gvo file instead of the bakes")
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--quick", action="store_true", help="depth 4 at 64x64 (a smoke run)")
    args = ap.parse_args(argv)
    w, _, h = args.size.partition("x")
    size = (int(w), int(h or w))
    depths = [int(d) for d in args.depths.split(",")]
    if args.quick:
        size, depths = (64, 64), [4]
    shares = [float(v) for v in args.shares.split(",")]
    ctx = get_context(args.device)
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="gv-bench-ooc-") as tmp:
        files = [Path(f) for f in args.file]
        if not files:
            for depth in depths:
                files.append(Path(tmp) / f"torus{depth}.gvo")
                bake_hypertexture(files[-1], {"shape": {"kind": "torus"}}, depth=depth, device=ctx)
        for path in files:
            rows += bench_file(ctx, path, size, shares)
    print(f"\ndevice: {ctx.info.label}")
    if args.json:
        Path(args.json).write_text(
            json.dumps({"bench": "out_of_core", "device": ctx.info.label, "rows": rows}, indent=1)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
