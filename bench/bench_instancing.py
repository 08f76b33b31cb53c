"""Instancing (seed section 3): one baked object drawn 1, 27 and 10,000 times, BVH against the loop.

    python bench/bench_instancing.py [--device pocl|nvidia|P:D] [--json OUT] [--quick]
                                     [--sizes 1920x1080] [--counts 1,27,10000] [--frames 10]
                                     [--object sphere|torus] [--depth N] [--loop-max 27] [--empty-runs on|off]
                                     [--preset fast|balanced|accurate]

One object is baked once (the sample sphere, or the torus hypertexture with ``--object
torus``), by default at the shallowest depth that clamps no instance at its finest level
(``matched_depth``: 7 at 1080p, 5 at 480x270), and drawn through ``Renderer.set_instances``,
all instances sharing one cache:
- 1 instance: the object alone, the camera framing its root cube;
- 27 instances: the seed's Fig. 7b, a 3x3x3 grid (2012: 103 -> 74 fps, a 1.39x slowdown),
  each instance rotated and coloured on its own, the camera framing the grid the same way
  (same direction, distance scaled to the grid's bounding sphere);
- 10,000 instances: a "forest", a 100x100 grid on the plane y = 0 with random rotations
  about y, small tilts and scales 0.7-1.3, seen from above one corner looking across it.
Model matrices are rotation . uniform scale . translation (4x4, column vectors).
Every case renders with the default settings (step factor 0.5, LOD bias 1, levels blended),
or with a named preset (``--preset``, runtime/presets.py, its brick filter included).
Each count is drawn with the BVH over instance bounds (``bvh=True``) and with the seed's
reference loop over every instance per ray (``bvh=False``, only up to ``--loop-max``
instances: each ray scans the whole list once per instance it marches, far too slow at
10,000 on a CPU).
Every case has its own renderer and cache, warmed first (``render_until_converged``); then
``--frames`` rounds are timed, one warm frame of every case per round (round-robin, so that a
slow spell of a shared machine weighs on all cases alike):
the render kernel's device time (median, from profiling events) and the whole frame's wall
time with the image left on the device (``download=False``; this includes rebuilding the
camera-relative instance records and BVH boxes on the host). ``ratio`` is render time over
the one-instance time of the same path; ``ns/px`` is the render time per covered pixel (opacity
above 0.05) and ``px ratio`` that over the one-instance figure: the cost of instancing itself,
with the pixels each case covers divided out; ``Msteps`` counts the march steps of all rays
of a frame (FrameStats.steps: the work, which timing noise does not blur) and ``st ratio``
that over the one-instance count. Goals: 27 instances <= 1.2x one instance,
10,000 at >= 60 fps at 1920x1080 on one H100/H200.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gv.cl.device import get_context  # noqa: E402
from gv.runtime.camera import Camera  # noqa: E402
from gv.runtime.instances import Instance, InstanceArray  # noqa: E402
from gv.runtime.presets import PRESETS, pool_for, settings_for  # noqa: E402
from gv.runtime.renderer import Renderer  # noqa: E402

VIEW_DIR = np.array([0.35, 0.3, 0.89])  # from the scene's centre towards the camera (1 and 27)
FOV = 40.0
PALETTE = [(1.0, 0.55, 0.2), (0.3, 0.8, 1.0), (0.6, 1.0, 0.4), (1.0, 0.35, 0.6)]


def model_matrix(rotation: np.ndarray, scale: float, translation) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation * scale
    m[:3, 3] = translation
    return m


def rotation(axis, angle: float) -> np.ndarray:
    """Rodrigues: the rotation by ``angle`` radians about ``axis``."""
    return rotations(np.asarray(axis, dtype=np.float64)[None], np.array([angle]))[0]


def rotations(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues for (N, 3) axes and (N,) angles: (N, 3, 3)."""
    k = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    kx = np.zeros((len(k), 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx[:, 1, 0], kx[:, 2, 0], kx[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    sin, cos = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + sin * kx + (1 - cos) * kx @ kx


def framing_camera(centre, radius: float) -> Camera:
    """A camera along VIEW_DIR whose view cone just holds the sphere (centre, radius)."""
    d = radius / math.sin(math.radians(FOV) / 2) * 1.05
    pos = np.asarray(centre) + d * VIEW_DIR / np.linalg.norm(VIEW_DIR)
    return Camera(tuple(pos), tuple(centre), (0.0, 1.0, 0.0), FOV)


def scene(count: int, centre: np.ndarray, half: float, seed: int = 1) -> tuple[list[Instance] | InstanceArray, Camera]:
    """The instances of one case and the camera looking at them (object root cube: centre ± half)."""
    rng = np.random.default_rng(seed)
    shading = ("lit", "emissive")
    if count == 1:
        inst = [Instance(model_matrix(np.eye(3), 1.0, -centre), color=PALETTE[0], shading="lit")]
        return inst, framing_camera((0.0, 0.0, 0.0), math.sqrt(3) * half)
    if count == 27:
        spacing = 2.4 * half
        offsets = (np.arange(3) - 1) * spacing
        inst = []
        for k, (x, y, z) in enumerate(np.array(np.meshgrid(offsets, offsets, offsets)).reshape(3, -1).T):
            r = rotation(rng.normal(size=3), rng.uniform(0, math.pi))
            t = np.array([x, y, z]) - r @ centre
            inst.append(Instance(model_matrix(r, 1.0, t), color=PALETTE[k % 4], shading=shading[k % 2]))
        return inst, framing_camera((0.0, 0.0, 0.0), math.sqrt(3) * half + math.sqrt(3) * spacing)
    side = math.ceil(math.sqrt(count))  # the forest: side x side trees on y = 0, as arrays
    spacing = 3.0 * half
    i, j = np.divmod(np.arange(count), side)
    s = rng.uniform(0.7, 1.3, count)
    spin = rotations(np.tile([0.0, 1.0, 0.0], (count, 1)), rng.uniform(0, 2 * math.pi, count))
    r = spin @ rotations(rng.normal(size=(count, 3)), rng.uniform(0, 0.2, count))
    jitter = rng.uniform(-0.3, 0.3, (count, 2))
    ground = np.stack([(i + jitter[:, 0]) * spacing, s * half, (j + jitter[:, 1]) * spacing], axis=1)
    matrices = np.tile(np.eye(4), (count, 1, 1))
    matrices[:, :3, :3] = r * s[:, None, None]
    matrices[:, :3, 3] = ground - s[:, None] * (r @ centre)
    k = np.arange(count)
    inst = InstanceArray.from_matrices(matrices, color=np.asarray(PALETTE)[k % 4], shading=[shading[x] for x in k % 2])
    extent = (side - 1) * spacing
    eye = (-0.08 * extent, 0.12 * extent + 4 * half, -0.08 * extent)
    target = (0.45 * extent, 0.0, 0.45 * extent)
    return inst, Camera(eye, target, (0.0, 1.0, 0.0), 50.0)


def matched_depth(height: int, brick_res: int = 8) -> int:
    """The shallowest depth whose finest voxel is no larger than the single instance's pixels.

    The one-instance camera fits the root cube's bounding sphere (radius sqrt(3) half-edges)
    to the image height, so the cube's edge spans height / (sqrt(3) * 1.05) pixels. A bake
    shallower than that clamps every instance at its finest level however small it is on
    screen, and the cost then follows the pixels covered (1.8x more for the 3x3x3 grid) rather
    than the level of detail each instance needs, which is what instancing is about. One level
    short is not enough: the large instance is then clamped where its cone asks for a little
    finer, and reads one level where the small ones blend two (480x270, the torus on PoCL:
    27 tori 1.46x one at depth 4, 0.94x at depth 5, 0.71x at depth 6; depths 5-7 make the
    same image of one torus, to 116 dB, and depth 4 another, 60 dB from them)."""
    edge_px = height / (math.sqrt(3) * 1.05)
    return max(1, math.ceil(math.log2(edge_px / brick_res)))


def bake(ctx, kind: str, tmp: Path, depth: int) -> tuple[Path, str]:
    if kind == "torus":
        from gv.pipelines import bake_hypertexture

        path = tmp / "torus.gvo"
        bake_hypertexture(path, {"shape": {"kind": "torus"}}, depth=depth, device=ctx)
        return path, f"torus hypertexture, depth {depth}"
    from gv.tools.sample import bake_sphere

    return bake_sphere(tmp / "sphere.gvo", depth=depth), f"sample sphere, depth {depth}"


class Case:
    """One count drawn one way: its renderer (own cache), warmed up, and its timed frames."""

    def __init__(self, ctx, path: Path, count: int, bvh: bool, w: int, h: int, args) -> None:
        self.count, self.bvh, self.w, self.h = count, bvh, w, h
        filter = str(pool_for(args.preset)["filter"])
        self.settings = settings_for(args.preset, density_scale=args.density_scale, light=(0.5, 0.8, 0.3))
        self.renderer = Renderer(ctx, path, cache_mb=args.cache_mb, filter=filter, empty_runs=args.empty_runs == "on")
        r = self.renderer
        centre = np.asarray(r.gvo.origin, dtype=np.float64) + r.gvo.size / 2
        t = time.perf_counter()
        instances, self.cam = scene(count, centre, r.gvo.size / 2)
        r.set_instances(instances, bvh=bvh)
        self.setup_s = time.perf_counter() - t
        t = time.perf_counter()
        self.cold = r.render_until_converged(self.cam, w, h, self.settings, max_frames=60)
        self.cold_s = time.perf_counter() - t
        self.render_s: list[float] = []
        self.wall_s: list[float] = []
        self.steps = 0  # march steps of a warm frame (the same every frame: the work, without noise)

    def frame(self) -> None:
        t = time.perf_counter()
        res = self.renderer.render(self.cam, self.w, self.h, self.settings, download=False)
        self.wall_s.append(time.perf_counter() - t)
        self.render_s.append(res.stats.render_s)
        self.steps = res.stats.steps

    def row(self) -> dict:
        self.renderer.close()
        seconds = statistics.median(self.render_s)
        return {
            "case": f"{self.count} {'bvh' if self.bvh else 'loop'}",
            "instances": self.count,
            "path": "bvh" if self.bvh else "loop",
            "size": f"{self.w}x{self.h}",
            "seconds": seconds,
            "fps": 1.0 / seconds,
            "render_ms_median": 1e3 * seconds,
            "render_ms_min": 1e3 * min(self.render_s),
            "render_ms_max": 1e3 * max(self.render_s),
            "frame_wall_ms_median": 1e3 * statistics.median(self.wall_s),
            "wall_fps": 1.0 / statistics.median(self.wall_s),
            "setup_s": self.setup_s,
            "cold_frames": len(self.cold.history),
            "cold_converged": self.cold.stats.converged,
            "cold_wall_s": self.cold_s,
            "coverage": float((self.cold.rgba[..., 3] > 0.05).mean()),
            "steps": self.steps,
        }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--quick", action="store_true", help="a small image and few frames (a smoke run)")
    ap.add_argument("--sizes", default="1920x1080")
    ap.add_argument("--counts", default="1,27,10000", help="instance counts (1, 27 and others: a forest)")
    ap.add_argument("--frames", type=int, default=10, help="warm frames timed per case")
    ap.add_argument("--object", choices=("sphere", "torus"), default="sphere")
    ap.add_argument(
        "--depth", type=int, default=None, help="octree depth of the baked object (default: matched to the image)"
    )
    ap.add_argument("--loop-max", type=int, default=27, help="largest count also drawn with the reference loop")
    ap.add_argument("--density-scale", type=float, default=20.0)
    ap.add_argument("--cache-mb", type=float, default=256.0)
    ap.add_argument(
        "--empty-runs", choices=("on", "off"), default="on", help="empty nodes a cube at a time, or one by one"
    )
    ap.add_argument(
        "--preset", choices=tuple(PRESETS), default=None, help="render with a named preset (default: the defaults)"
    )
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.frames = "96x54", 2
    ctx = get_context(args.device)
    counts = [int(c) for c in args.counts.split(",")]
    if args.depth is None:
        args.depth = matched_depth(max(int(size.split("x")[1]) for size in args.sizes.split(",")))
    tmp = Path(tempfile.mkdtemp(prefix="gv-bench-instancing-"))
    try:
        t = time.perf_counter()
        path, object_name = bake(ctx, args.object, tmp, args.depth)
        print(f"baked {object_name} in {time.perf_counter() - t:.1f} s")
        rows = []
        for size in args.sizes.split(","):
            w, h = (int(v) for v in size.split("x"))
            # every case is warmed first, then timed round-robin (one frame of each per round),
            # so a slow spell of the machine weighs on all cases alike and the ratios hold
            cases = [
                Case(ctx, path, count, bvh, w, h, args)
                for bvh in (True, False)
                for count in counts
                if bvh or count <= args.loop_max
            ]
            for _ in range(args.frames):
                for case in cases:
                    case.frame()
            base: dict[bool, float] = {}
            base_steps: dict[bool, int] = {}
            base_px: dict[bool, float | None] = {}
            for case in cases:
                row = case.row()
                row["scene"] = object_name
                if case.count == 1:
                    base[case.bvh] = row["seconds"]
                    base_steps[case.bvh] = row["steps"]
                row["ratio"] = row["seconds"] / base[case.bvh] if case.bvh in base else None
                row["steps_ratio"] = row["steps"] / base_steps[case.bvh] if base_steps.get(case.bvh) else None
                covered = row["coverage"] * w * h
                row["ns_per_covered_pixel"] = 1e9 * row["seconds"] / covered if covered else None
                if case.count == 1:
                    base_px[case.bvh] = row["ns_per_covered_pixel"]
                per, one = row["ns_per_covered_pixel"], base_px.get(case.bvh)
                row["ratio_per_covered_pixel"] = per / one if per and one else None
                rows.append(row)
                print(f"  {row['case']:>11} {size}: {row['render_ms_median']:.2f} ms", flush=True)
        print(f"\ndevice: {ctx.info.label}\nobject: {object_name}\n")
        print(
            f"{'instances':>9} {'path':>5} {'size':>10} {'render ms':>10} {'fps':>8} {'ratio':>6} "
            f"{'frame ms':>9} {'wall fps':>8} {'cold fr':>7} {'coverage':>8} {'ns/px':>7} {'px ratio':>8} "
            f"{'Msteps':>8} {'st ratio':>8}"
        )
        for r in rows:
            ratio = f"{r['ratio']:.2f}x" if r["ratio"] is not None else ""
            px_ratio = f"{r['ratio_per_covered_pixel']:.2f}x" if r["ratio_per_covered_pixel"] else ""
            steps_ratio = f"{r['steps_ratio']:.2f}x" if r["steps_ratio"] else ""
            print(
                f"{r['instances']:>9} {r['path']:>5} {r['size']:>10} {r['render_ms_median']:10.2f} {r['fps']:8.2f} "
                f"{ratio:>6} {r['frame_wall_ms_median']:9.1f} {r['wall_fps']:8.2f} {r['cold_frames']:7d} "
                f"{r['coverage']:8.3f} {r['ns_per_covered_pixel'] or 0:7.2f} {px_ratio:>8} "
                f"{r['steps'] / 1e6:8.3f} {steps_ratio:>8}"
            )
        if args.json:
            doc = {"bench": "instancing", "device": ctx.info.label, "scene": object_name, "rows": rows}
            Path(args.json).write_text(json.dumps(doc, indent=1))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
