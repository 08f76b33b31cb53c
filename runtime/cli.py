"""``gv-render``: render .gvo files by cone tracing on an OpenCL device.

    gv-render FILE.gvo -o out.exr [options]      (shorthand for `gv-render render FILE.gvo ...`)
    gv-render devices                             list OpenCL devices

The ``render`` and ``devices`` commands; the command line itself, which adds the trade-off
sweep and scene files of the user layer, is gv.pipelines.cli_render.
Cameras: ``--camera orbit:DIST,AZIMUTH,ELEVATION`` (degrees, around the volume's centre) or
``--camera EX,EY,EZ:TX,TY,TZ`` (eye and target, model units); ``--fov`` or ``--ortho HEIGHT``.
"""

from __future__ import annotations

import argparse
import math
import sys

from gv.atomic import refuse_inputs_as_outputs
from gv.cl.device import choose_device, get_context, list_devices
from gv.errors import EXIT_FAILURE, EXIT_OK, GvInputError
from gv.runtime.camera import Camera
from gv.runtime.presets import PRESETS, pool_for, settings_for
from gv.runtime.renderer import MAX_PIXELS, MAX_SIDE, FrameResult, FrameStats, Renderer, check_image_size
from gv.runtime.settings import FILTERS, LEVEL_FILTERS, SUBSAMPLE_PASSES, SUBSAMPLES, RenderSettings
from gv.runtime.view_report import view_report, view_rows

# a brick that fails to read is drawn as missing: a job refuses to write such an image
BAD_BRICKS_HINT = "; nothing written (--allow-bad-bricks writes the image with such bricks drawn as missing)"


def run_list_devices(args: argparse.Namespace) -> int:
    chosen, _ = choose_device(args.device)
    for info, _ in list_devices():
        mark = "*" if info == chosen else " "
        print(f"{mark} {info.label}")
    return EXIT_OK


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise GvInputError(f"{what} {text!r}: expected {n} comma-separated numbers") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise GvInputError(f"{what} {text!r}: expected {n} finite comma-separated numbers")
    return vals


def parse_camera(spec: str, centre: tuple[float, ...], args: argparse.Namespace) -> Camera:
    up = _floats(args.up, 3, "--up")
    if spec.startswith("orbit:"):
        vals = spec[len("orbit:") :].split(",")
        if not 1 <= len(vals) <= 3:
            raise GvInputError(f"--camera {spec!r}: expected orbit:DIST[,AZIMUTH[,ELEVATION]]")
        dist, az, el = (*_floats(",".join(vals), len(vals), "--camera orbit"), 30.0, 20.0)[:3]
        a, e = math.radians(az), math.radians(el)
        offset = (math.cos(e) * math.sin(a), math.sin(e), math.cos(e) * math.cos(a))
        eye = tuple(c + dist * o for c, o in zip(centre, offset, strict=True))
        target = tuple(centre)
    elif ":" in spec:
        eye_s, target_s = spec.split(":", 1)
        eye, target = _floats(eye_s, 3, "--camera eye"), _floats(target_s, 3, "--camera target")
    else:
        raise GvInputError(f"--camera {spec!r}: expected orbit:DIST,AZ,EL or EX,EY,EZ:TX,TY,TZ")
    return Camera(eye, target, up, args.fov, args.ortho)  # type: ignore[arg-type]


# the options that set RenderSettings fields: their defaults are None, so that an option given
# (even at the default's value) is told from one left out, which takes the preset's value
SETTING_OPTIONS = (
    "step_factor",
    "lod_bias",
    "level_filter",
    "opacity_cutoff",
    "density_scale",
    "depth_threshold",
    "subsample",
    "subsample_tolerance",
    "subsample_depth_tolerance",
    "subsample_fit",
    "subsample_passes",
    "ray_segments",
    "max_level",
    "max_uploads",
)


def given_settings(args: argparse.Namespace) -> dict:
    """The RenderSettings fields given on the command line."""
    given = {k: getattr(args, k) for k in SETTING_OPTIONS if getattr(args, k) is not None}
    if args.light:
        given["light"] = _floats(args.light, 3, "--light")
    if args.max_upload_mb is not None:
        given["max_upload_bytes"] = _upload_bytes(args.max_upload_mb)
    return given


def settings_from(args: argparse.Namespace) -> RenderSettings:
    """The preset's settings (the defaults without ``--preset``), the options given overriding them."""
    return settings_for(args.preset, **given_settings(args))


def _upload_bytes(mb: float) -> int:
    if not (math.isfinite(mb) and mb > 0):
        raise GvInputError(f"--max-upload-mb {mb}: must be a positive number")
    return max(1, int(mb * (1 << 20)))


def detail_warning(last: FrameStats, capacity: int, pool_mb: float) -> str | None:
    """The one line said when the pool settled short of the detail asked, else None."""
    if last.converged or not last.settled:
        return None
    complete = f"level {last.complete_level}" if last.complete_level >= 0 else "no level"
    return (
        f"gv-render: warning: the pool ({capacity:,} bricks, {pool_mb:.1f} MB) is too small for this view at "
        f"full detail: {complete} of 0..{last.wanted_level} complete, {100 * last.rays_at_level:.1f}% of rays "
        f"at the level they asked for, {last.requests:,} bricks missing (a larger --cache-mb sharpens it)"
    )


def stats_table(history: list[FrameStats], view: dict | None = None) -> str:
    """The frames' totals; with ``view`` (runtime/view_report.py), what they loaded of the file."""
    total = FrameStats(frame=len(history))
    kernels: dict[str, list[float]] = {}
    for s in history:
        for name in ("requests", "uploads", "evictions", "bad_bricks", "hits", "misses", "bytes_read"):
            setattr(total, name, getattr(total, name) + getattr(s, name))
        for name, (n, sec) in s.kernels.items():
            k = kernels.setdefault(name, [0, 0.0])
            k[0] += n
            k[1] += sec
    last = history[-1]
    if last.converged:
        converged = "yes"
    elif last.settled:
        converged = f"to the pool's finest ({last.requests} requests unmet: the pool is full)"
    else:
        converged = f"no ({last.requests} requests unmet)"
    complete = f"{last.complete_level} of 0..{last.wanted_level}" if last.complete_level >= 0 else "none"
    rows = [
        ("frames", f"{len(history)}"),
        ("converged", converged),
        ("deepest complete level", complete),
        ("rays at their level", f"{100 * last.rays_at_level:.2f}%"),
        ("requests", f"{total.requests}"),
        ("uploads", f"{total.uploads}"),
        ("evictions", f"{total.evictions}"),
        ("bad bricks", f"{total.bad_bricks}"),
        ("hit rate (last frame)", f"{100 * last.hit_rate:.2f}%"),
        *(view_rows(view) if view else [("bytes read", f"{total.bytes_read:,}")]),
        ("render (last frame)", f"{1e3 * last.render_s:.3f} ms"),
        ("rays (last frame)", f"{last.rays:,}" + (f" (subsampled {last.subsample})" if last.subsample > 1 else "")),
    ]
    lines = ["", "stat                     value"] + [f"{k:<24} {v}" for k, v in rows]
    lines += ["", "kernel / copy            launches   total ms"]
    for name, (n, sec) in sorted(kernels.items(), key=lambda kv: -kv[1][1]):
        lines.append(f"{name:<24} {int(n):8d} {1e3 * sec:10.3f}")
    return "\n".join(lines)


def print_trace(result: FrameResult, pixel: tuple[int, int]) -> None:
    events = {0: "sample", 1: "empty", 2: "terminal"}
    print(f"pixel {pixel[0]},{pixel[1]}: {0 if result.trace is None else len(result.trace)} steps")
    print(
        f"{'#':>5} {'event':<8} {'t':>10} {'lod':>6} {'level':>5} {'x':>9} {'y':>9} {'z':>9} "
        f"{'sample':>9} {'dt':>9} {'opacity':>8}"
    )
    for i, r in enumerate(result.trace if result.trace is not None else []):
        print(
            f"{i:5d} {events.get(int(r['event']), '?'):<8} {r['t']:10.5f} {r['lod']:6.2f} {int(r['level']):5d} "
            f"{r['x']:9.5f} {r['y']:9.5f} {r['z']:9.5f} {r['density']:9.5f} {r['dt']:9.6f} {r['opacity']:8.5f}"
        )
    rgba = tuple(round(float(v), 5) for v in result.rgba[pixel[1], pixel[0]])
    print(f"rgba {rgba}  depth {result.depth[pixel[1], pixel[0]]}")


def run_render(args: argparse.Namespace) -> int:
    from gv.runtime.image_io import check_image_output, write_image

    if args.output is not None:  # before the render: a missing folder must not cost one
        check_image_output(args.output, f"-o {args.output}")
        refuse_inputs_as_outputs([(f"-o {args.output}", args.output)], [args.file])  # gv/atomic.py
    if args.frames is not None and args.frames < 1:
        raise GvInputError(f"--frames {args.frames}: must be at least 1")
    if args.max_frames < 1:
        raise GvInputError(f"--max-frames {args.max_frames}: must be at least 1")
    pixel = None
    if args.pixel:
        px = _floats(args.pixel, 2, "--pixel")
        pixel = (int(px[0]), int(px[1]))
        if not (0 <= pixel[0] < args.width and 0 <= pixel[1] < args.height):
            raise GvInputError(f"--pixel {args.pixel} is outside the {args.width}x{args.height} image")
    check_image_size(args.width, args.height)
    settings = settings_from(args)
    ctx = get_context(args.device)
    pool = pool_for(args.preset, filter=args.filter)
    with Renderer(ctx, args.file, cache_mb=args.cache_mb, cache_bricks=args.cache_bricks, **pool) as r:
        size = r.gvo.size
        centre = tuple(o + size / 2 for o in r.gvo.origin)
        camera = parse_camera(args.camera or f"orbit:{2.2 * size}", centre, args)

        def progress(s: FrameStats) -> None:
            if not args.quiet:
                print(s.line(), file=sys.stderr)

        result = r.render_frames(
            camera, args.width, args.height, settings, frames=args.frames, max_frames=args.max_frames, progress=progress
        )
        history = result.history
        view = view_report(r, history)  # before the trace frame, which may load more
        if not args.allow_bad_bricks:
            r.check_bricks_read(BAD_BRICKS_HINT)
        if pixel is not None:  # trace on the final cache state
            traced = r.render(camera, args.width, args.height, settings, pixel=pixel)
            print_trace(traced, pixel)
        if args.output is not None:
            write_image(args.output, result.rgba, result.depth)
        if not args.quiet:
            print(stats_table(history, view))
        warning = detail_warning(history[-1], r.cache.capacity, r.cache.capacity * r.cache.brick_device_bytes() / 2**20)
    if warning is not None:  # said under -q too: the image is coarser than asked
        print(warning, file=sys.stderr)
        if args.strict_detail:
            return EXIT_FAILURE
    return EXIT_OK


def add_render_parser(sub, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser("render", parents=[parent], help="render a .gvo file (the default command)")
    p.add_argument("file", help="the .gvo file")
    p.add_argument("-o", "--output", help="image to write: .exr (R,G,B,A,Z float) or .png (8-bit sRGB)")
    p.add_argument("--width", type=int, default=512, help=f"image width, 1..{MAX_SIDE}")
    p.add_argument("--height", type=int, default=512, help=f"image height, 1..{MAX_SIDE} ({MAX_PIXELS} pixels at most)")
    p.add_argument("--camera", help="orbit:DIST,AZ,EL or EX,EY,EZ:TX,TY,TZ (default: orbit at 2.2 × the volume size)")
    p.add_argument("--up", default="0,1,0", help="camera up vector")
    p.add_argument("--fov", type=float, default=40.0, help="vertical field of view, degrees")
    p.add_argument("--ortho", type=float, default=None, metavar="HEIGHT", help="orthographic, image HEIGHT units tall")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--frames", type=int, default=None, help="render exactly N frames")
    g.add_argument("--until-converged", action="store_true", help="render until nothing is missing (the default)")
    p.add_argument("--max-frames", type=int, default=100, help="give up converging after this many frames")
    d = RenderSettings()  # the defaults shown; the options' own default is None (SETTING_OPTIONS)
    p.add_argument(
        "--step-factor", type=float, default=None, help=f"step / voxel size of the level (default {d.step_factor})"
    )
    p.add_argument(
        "--lod-bias", type=float, default=None, help=f"voxel size sought / cone diameter (default {d.lod_bias})"
    )
    p.add_argument(
        "--level-filter",
        choices=LEVEL_FILTERS,
        default=None,
        help=f"blend two levels, or take the nearest (default {d.level_filter})",
    )
    p.add_argument(
        "--opacity-cutoff", type=float, default=None, help=f"early ray termination (default {d.opacity_cutoff})"
    )
    p.add_argument(
        "--density-scale",
        type=float,
        default=None,
        help=f"extinction per unit density, 1/units (default {d.density_scale})",
    )
    p.add_argument(
        "--depth-threshold", type=float, default=None, help=f"opacity that defines depth (default {d.depth_threshold})"
    )
    p.add_argument("--light", default=None, help="direction towards a directional light, x,y,z (default: unlit)")
    p.add_argument(
        "--subsample",
        type=int,
        default=None,
        help=f"trace one pixel in N x N first, fill the rest where neighbours agree (N in {SUBSAMPLES}; 1: all)"
        f" (default {d.subsample})",
    )
    p.add_argument(
        "--subsample-tolerance",
        type=float,
        default=None,
        help=f"largest difference of neighbours' RGBA for a pixel to be filled (default {d.subsample_tolerance})",
    )
    p.add_argument(
        "--subsample-depth-tolerance",
        type=float,
        default=None,
        help=f"largest difference of neighbours' depths, relative to the nearest, for a pixel to be filled"
        f" (default {d.subsample_depth_tolerance})",
    )
    p.add_argument(
        "--subsample-fit",
        action=argparse.BooleanOptionalAction,
        default=None,
        help=f"on a GPU, no subsampling for a frame too small to fill the device (runtime/subsample.py)"
        f" (default {d.subsample_fit})",
    )
    p.add_argument(
        "--subsample-passes",
        choices=SUBSAMPLE_PASSES,
        default=None,
        help=f"trace each level's listed pixels before the next (levels), or all in one pass (single; auto: on GPUs)"
        f" (default {d.subsample_passes})",
    )
    p.add_argument(
        "--ray-segments",
        type=int,
        default=None,
        help=f"trace each ray of a pass too small to fill a GPU as up to N segments side by side "
        f"(1: whole rays; 0: auto, 8 on GPUs; runtime/segments.py) (default {d.ray_segments})",
    )
    p.add_argument("--max-level", type=int, default=None, help="deepest level used")
    p.add_argument("--max-uploads", type=int, default=None, help="bricks uploaded per frame at most")
    p.add_argument(
        "--max-upload-mb", type=float, default=None, help="brick MB uploaded per frame at most (one brick at least)"
    )
    p.add_argument(
        "--strict-detail",
        action="store_true",
        help="exit 1 (image written) when the pool was too small for full detail; default: warn, exit 0",
    )
    p.add_argument(
        "--filter",
        choices=FILTERS,
        default=None,
        help="3D-image trilinear filtering, software, or auto: images on GPUs, software on CPUs",
    )
    p.add_argument("--cache-mb", type=float, default=256.0, help="brick pool size in MB")
    p.add_argument("--cache-bricks", type=int, default=None, help="brick pool size in bricks (overrides --cache-mb)")
    p.add_argument(
        "--allow-bad-bricks",
        action="store_true",
        help="write the image even if bricks of the file fail to read (drawn as missing); default: exit 2",
    )
    p.add_argument("--pixel", default=None, metavar="X,Y", help="print the cone's steps for this pixel")
    p.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default=None,
        help="measured settings and filter (runtime/presets.py); options given override it, in any order",
    )
    p.set_defaults(func=run_render)


def add_devices_parser(sub, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser("devices", parents=[parent], help="list OpenCL devices (* = the one gv would use)")
    p.set_defaults(func=run_list_devices)
