"""``gv-bake hypertexture``: bake a noise-displaced shape (seed section 4) into a .gvo file.

Parameters come from ``--config FILE.toml`` (schema in tools/hypertexture.py), then from
the options given on the command line, which override the file. Depth: ``--max-depth``,
``--resolution R`` (voxels per side at the finest level), ``--for-view X,Y,Z,FOV,WIDTH``
(camera position, horizontal field of view in degrees, image width in pixels) or
``--for-scene SCENE.toml``; the last two refine each node only as deep as its nearest view
resolves it. ``--memory-mb`` bounds the bake's working memory (tools/bake_budget.py).
"""

from __future__ import annotations

import argparse
import json
import sys

from gv.atomic import check_output_path, refuse_inputs_as_outputs, write_text
from gv.cli_common import HelpFormatter
from gv.errors import EXIT_OK, GvInputError
from gv.params import from_dict, load_toml, to_dict
from gv.tools.bake_report import bake_report, report_lines


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def add_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "hypertexture",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="bake a fractal-noise hypertexture (sphere, torus, box, cylinder)",
        description=__doc__,
    )
    p.add_argument("-o", "--output", required=True, help="output .gvo file (written atomically)")
    p.add_argument("--config", help="TOML parameter file")
    p.add_argument("--json", help="also write the bake summary as JSON here (written atomically)")
    p.add_argument("--codec", default="zstd", choices=("zstd", "none"), help="brick codec")
    p.add_argument(
        "--memory-mb",
        type=int,
        default=None,
        help="working-memory budget of the bake in MiB (default 1024): bricks in flight, the "
        "compression queue and the node bounds; the node table comes on top",
    )
    p.add_argument("--workers", type=int, default=None, help="compression threads (default: one per core, at most 8)")
    g = p.add_argument_group("object (override the config file)")
    g.add_argument("--shape", choices=("sphere", "torus", "box", "cylinder"))
    g.add_argument("--dims", type=_floats, help="shape dims, e.g. 0.6,0.25 for a torus")
    g.add_argument("--amplitude", type=float, help="world displacement per unit of noise")
    g.add_argument("--frequency", type=float, help="noise cells per world unit at octave 0")
    g.add_argument("--shell", type=float, help="world width of the soft shell")
    g.add_argument("--colormap", help="colour map over the shell (fire, nebula, ice, grey)")
    g.add_argument("--color", type=_floats, help="constant colour r,g,b,a instead of a colour map")
    g.add_argument("--normals", action="store_true", default=None, help="store normals")
    g.add_argument("--brick", type=int, help="interior voxels per brick side (8 or 16)")
    n = p.add_argument_group("noise")
    n.add_argument("--seed", type=int)
    n.add_argument("--octaves", type=int)
    n.add_argument("--persistence", type=float, help="p in ]-1, 1[")
    n.add_argument("--no-check-outside", action="store_true", help="switch off early-termination check 1")
    n.add_argument("--no-check-inside", action="store_true", help="switch off early-termination check 2")
    d = p.add_argument_group("depth (at most one)").add_mutually_exclusive_group()
    d.add_argument("--max-depth", type=int, help="deepest level")
    d.add_argument("--resolution", type=int, help="voxels per side at the finest level")
    d.add_argument(
        "--for-view",
        type=_floats,
        metavar="X,Y,Z,FOV,WIDTH",
        help="refine each node only as deep as this view resolves it (its deepest: the nearest point)",
    )
    d.add_argument(
        "--for-scene",
        metavar="SCENE.toml",
        help="the same for every instance of this output in a gv-render scene file (its camera, "
        "render.height, settings.lod_bias)",
    )
    p.set_defaults(func=run_hypertexture)


def params_from_args(args: argparse.Namespace):
    """HypertextureParams from --config and the overriding options."""
    from gv.tools.hypertexture import HypertextureParams

    base = load_toml(HypertextureParams, args.config) if args.config else HypertextureParams()
    data = to_dict(base)
    if args.shape is not None:
        data["shape"] = {"kind": args.shape, "dims": list(args.dims) if args.dims else _default_dims(args.shape)}
    elif args.dims is not None:
        data["shape"]["dims"] = list(args.dims)
    for key in ("amplitude", "frequency", "shell", "colormap", "normals", "brick", "max_depth"):
        if getattr(args, key) is not None:
            data[key] = getattr(args, key)
    if args.color is not None:
        data["color"] = list(args.color)
    for key in ("seed", "octaves", "persistence"):
        if getattr(args, key) is not None:
            data["noise"][key] = getattr(args, key)
    if args.no_check_outside:
        data["noise"]["check_outside"] = False
    if args.no_check_inside:
        data["noise"]["check_inside"] = False
    source = f"{args.config} + command line" if args.config else "command line"
    return from_dict(HypertextureParams, data, source=source)


def _default_dims(shape: str) -> list[float]:
    return {"sphere": [0.8], "torus": [0.6, 0.25], "box": [0.6, 0.6, 0.6], "cylinder": [0.5, 0.7]}[shape]


def resolve_depth(args: argparse.Namespace, params) -> int:
    return resolve_views(args, params)[0]


def resolve_views(args: argparse.Namespace, params, output=None) -> tuple[int, tuple]:
    """(deepest level, views to refine for) from --max-depth / --resolution / --for-view /
    --for-scene; no views: a uniform bake to that depth."""
    from gv.tools import hypertexture as ht

    if args.resolution is not None:
        return ht.depth_for_resolution(args.resolution, params.brick), ()
    views: tuple = ()
    if args.for_view is not None:
        if len(args.for_view) != 5:
            raise GvInputError("--for-view takes X,Y,Z,FOV,WIDTH")
        x, y, z, fov, width = args.for_view
        if width != int(width):
            raise GvInputError(f"--for-view image width must be an integer, got {width}")
        views = (ht.View((x, y, z), fov, int(width)),)
    elif getattr(args, "for_scene", None) is not None:
        # scene files belong to the user layer: its gv-bake (gv.pipelines.cli_bake) hands the reader down
        read_views = getattr(args, "scene_views", None)
        if read_views is None:
            raise GvInputError("--for-scene needs the gv-bake command (gv.pipelines.cli_bake), which reads scene files")
        views = read_views(args.for_scene, output if output is not None else args.output)
    if not views:
        return params.max_depth, ()
    return ht.depth_for_views(params, views), views


class _Progress:
    """One line per level on stderr, redrawn as its bricks are computed."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.level = None

    def __call__(self, level: int, done: int, total: int) -> None:
        if self.quiet:
            return
        width = 30
        filled = width if total == 0 else width * done // total
        end = "\n" if done >= total else ""
        bar = "#" * filled + "." * (width - filled)
        print(f"\rlevel {level:2d} [{bar}] {done}/{total} shell nodes", end=end, file=sys.stderr, flush=True)


def format_summary(summary: dict) -> str:
    lines = [f"{'level':>5} {'empty':>8} {'terminal':>8} {'brick':>8} {'sampled e/t':>12} {'octaves/plain':>14}"]
    for d, s in enumerate(summary["levels"]):
        ratio = s["octaves"] / s["plain_octaves"] if s["plain_octaves"] else 0.0
        sampled = f"{s['empty_sampled']}/{s['terminal_sampled']}"
        lines.append(f"{d:>5} {s['empty']:>8} {s['terminal']:>8} {s['brick']:>8} {sampled:>12} {ratio:>14.3f}")
    plain = summary["plain_octaves"]
    lines.append(
        f"{summary['bricks']} bricks, {summary['bytes'] / 2**20:.2f} MiB, {summary['seconds']:.2f} s, "
        f"{summary['voxels_per_second'] / 1e6:.2f} Mvoxel/s, octaves evaluated {summary['octaves']} "
        f"vs plain sum {plain} ({summary['octaves'] / plain if plain else 0:.1%})"
    )
    if "against_dense" in summary:
        lines += report_lines(summary["against_dense"])
    for k in summary.get("kernels", []):
        lines.append(f"  device time {k['name']}: {k['launches']} launches, {k['seconds']:.2f} s")
    return "\n".join(lines)


def run_hypertexture(args: argparse.Namespace) -> int:
    from gv.cl.device import get_context
    from gv.tools.hypertexture import bake

    params = params_from_args(args)
    # both outputs are checked before the bake: a missing folder must not cost one
    out = check_output_path(args.output, f"-o {args.output}")
    depth, views = resolve_views(args, params, out)
    report_path = check_output_path(args.json, f"--json {args.json}") if args.json else None
    refuse_inputs_as_outputs([("-o", out), ("--json", report_path)], [args.config])
    from gv.format.writer import DEFAULT_WORKERS
    from gv.tools.bake_budget import DEFAULT_MEMORY_MB

    workers = DEFAULT_WORKERS if args.workers is None else args.workers
    if workers < 0:
        raise GvInputError(f"--workers must be >= 0, got {workers}")
    summary = bake(
        get_context(args.device),
        params,
        out,
        depth=depth,
        codec=args.codec,
        progress=_Progress(args.quiet),
        memory_mb=DEFAULT_MEMORY_MB if args.memory_mb is None else args.memory_mb,
        workers=workers,
        views=views,
    )
    # what the bake skipped against a dense bake of the same depth, from its own counts
    report = summary.as_dict() | {"against_dense": bake_report(summary, params)}
    if report_path is not None:
        write_text(report_path, json.dumps(report, indent=1))
    if not args.quiet:
        print(format_summary(report))
        print(f"wrote {summary.path}")
    return EXIT_OK
