"""``gv-bake vdb`` (OpenVDB grid → .gvo) and ``gv-bake export-vdb`` (.gvo level → OpenVDB).

pyopenvdb is imported only when one of these commands runs, so ``gv-bake`` works without it.
"""

from __future__ import annotations

import argparse
import time

from gv.atomic import refuse_inputs_as_outputs
from gv.cli_common import HelpFormatter
from gv.errors import EXIT_OK


def add_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "vdb",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="bake an OpenVDB fog volume or level set (and its colour)",
        description="Bake a float grid: a fog volume as density, a level set through the density transfer "
        "clamp(1/2 - phi/h, 0, 1). The finest level is the grid's own voxel lattice; coarser levels are "
        "2x box-filtered from it.",
    )
    p.add_argument("input", help=".vdb file")
    p.add_argument(
        "--grid",
        default=None,
        help="float grid to bake (default: 'density', else 'surface', else the first float grid)",
    )
    p.add_argument(
        "--color-grid",
        default=None,
        help="vec3 grid baked into the colour channel (default: 'Cd', else 'color', if any)",
    )
    p.add_argument("-o", "--output", required=True, help="output .gvo file")
    p.add_argument("--brick-res", type=int, default=8, choices=(8, 16), help="interior voxels per brick side")
    p.add_argument("--codec", default="zstd", choices=("zstd", "none"), help="brick codec")
    p.set_defaults(func=run_vdb)

    p = sub.add_parser(
        "export-vdb",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="write one level of a .gvo as OpenVDB grids (density, Cd, surface, N)",
        description="Write a level as a 'density' fog volume, its colour as a vec3 'Cd' grid, with --surface a "
        "'surface' level set (the signed distance to the density's 1/2 isosurface over a narrow band), with "
        "--normals unit normals 'N'.",
    )
    p.add_argument("input", help=".gvo file")
    p.add_argument("--level", type=int, default=None, help="level to export (default: the deepest)")
    p.add_argument("--surface", action="store_true", help="also write a 'surface' level set (for solids)")
    p.add_argument("--band", type=float, default=3.0, help="half-width of the level set's narrow band, in voxels")
    p.add_argument("--normals", action="store_true", help="also write unit normals 'N' (stored, else -grad density)")
    p.add_argument("-o", "--output", required=True, help="output .vdb file")
    p.set_defaults(func=run_export)


def run_vdb(args: argparse.Namespace) -> int:
    from gv.tools.vdb_bake import bake_vdb

    t0 = time.perf_counter()
    refuse_inputs_as_outputs([(f"-o {args.output}", args.output)], [args.input])
    path, pyr = bake_vdb(
        args.input, args.output, grid=args.grid, colour_grid=args.color_grid, brick_res=args.brick_res, codec=args.codec
    )
    if not args.quiet:
        kind = "level set" if pyr.src.level_set else "fog volume"
        bricks = sum(len(level) for level in pyr.bricks)
        taken = ", the first float grid (no 'density' or 'surface')" if pyr.src.fallback else ""
        colour = f", colour from {pyr.colour.grid.name!r}" if pyr.colour is not None else ""
        print(
            f"{args.input}: grid {pyr.src.name!r} ({kind}{taken}){colour}, voxel size {pyr.src.voxel_size:g}, "
            f"{pyr.depth + 1} levels, {bricks} bricks"
        )
        print(f"wrote {path} in {time.perf_counter() - t0:.2f} s")
    return EXIT_OK


def run_export(args: argparse.Namespace) -> int:
    from gv.tools.vdb_export import export_level

    t0 = time.perf_counter()
    refuse_inputs_as_outputs([(f"-o {args.output}", args.output)], [args.input])
    s = export_level(args.input, args.output, args.level, surface=args.surface, normals=args.normals, band=args.band)
    if not args.quiet:
        print(
            f"wrote {s['output']}: grids {', '.join(s['grids'])}, level {s['level']}, voxel size {s['voxel_size']:g}, "
            f"{s['active_voxels']} active voxels, in {time.perf_counter() - t0:.2f} s"
        )
    return EXIT_OK
