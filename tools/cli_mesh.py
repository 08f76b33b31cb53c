"""``gv-bake mesh`` (a triangle mesh file) and ``gv-bake csg`` (a TOML recipe of solids).

The mesh libraries and pyopenvdb are imported only when one of these commands runs.
"""

from __future__ import annotations

import argparse
import hashlib
import resource
import time
from pathlib import Path

from gv.atomic import refuse_inputs_as_outputs
from gv.cli_common import HelpFormatter
from gv.errors import EXIT_OK, GvInputError
from gv.tools import csg_recipe  # light: the recipe's documentation is the command's help
from gv.version import __version__


def _rgba(text: str) -> tuple[float, float, float, float]:
    try:
        parts = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not R,G,B or R,G,B,A") from None
    if len(parts) not in (3, 4) or not all(0.0 <= p <= 1.0 for p in parts):
        raise argparse.ArgumentTypeError(f"{text!r}: give 3 or 4 values in [0, 1]")
    r, g, b, *a = parts
    return (r, g, b, a[0] if a else 1.0)


def _bake_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", required=True, help="output .gvo file")
    g = p.add_argument_group("bake")
    g.add_argument(
        "--depth",
        type=int,
        default=None,
        help="deepest level: level d has brick_res*2^d voxels per side (None: 5 for a solid, the max_depth "
        "of the --hypertexture parameters)",
    )
    g.add_argument("--brick-res", type=int, default=8, choices=(8, 16), help="interior voxels per brick side")
    g.add_argument(
        "--color", type=_rgba, default=(0.8, 0.8, 0.8, 1.0), help="linear R,G,B[,A] where the mesh has no colour"
    )
    g.add_argument("--codec", default="zstd", choices=("zstd", "none"), help="brick codec")
    r = p.add_argument_group("repair")
    r.add_argument("--max-hole", type=int, default=100, help="close holes of at most this many edges")
    r.add_argument(
        "--merge-tolerance",
        type=float,
        default=1e-5,
        help="merge vertices closer than this fraction of the bounding-box diagonal",
    )


def add_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "mesh",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="bake a closed triangle mesh (OBJ, PLY, STL, OFF, glTF)",
        description="Repair the mesh (pymeshlab), then bake its signed distance level by level "
        "with density clamp(1/2 - phi/h, 0, 1) (h: the level's voxel size) and its colour.",
    )
    p.add_argument("input", help="mesh file")
    _bake_options(p)
    p.add_argument(
        "--hypertexture",
        metavar="PARAMS.toml",
        default=None,
        help="bake a hypertexture on the mesh's signed distance instead of the plain solid: gv.tools.hypertexture "
        "parameters, whose [shape] the mesh replaces and which set brick size, colour and depth (--depth "
        "overrides max_depth); needs an OpenCL device",
    )
    p.set_defaults(func=run_mesh)

    p = sub.add_parser(
        "csg",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="bake a CSG recipe (TOML) of meshes and primitives",
        description="Combine meshes and primitives by union, difference and intersection with manifold3d, "
        "then bake the result as 'gv-bake mesh' does, in the constant --color.\n\n" + (csg_recipe.__doc__ or ""),
    )
    p.add_argument("recipe", help="recipe .toml file")
    _bake_options(p)
    p.set_defaults(func=run_csg)


def _say(args: argparse.Namespace, text: str) -> None:
    if not args.quiet:
        print(text)


def _digest(path: str) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as exc:
        raise GvInputError(f"{path}: {exc.strerror}") from None


def _bake(args: argparse.Namespace, vertices, faces, colour_mesh, tool: str, source: dict, t0: float) -> int:
    from gv.tools.mesh_bake import bake_mesh

    depth = 5 if args.depth is None else args.depth
    check_scale(vertices, faces, args.brick_res, depth)
    params = {
        **source,
        "depth": depth,
        "brick_res": args.brick_res,
        "color": list(args.color),
        "max_hole": args.max_hole,
        "merge_tolerance": args.merge_tolerance,
        "codec": args.codec,
    }
    prov = {"tool": tool, "version": __version__, "parameters": params}
    rep = bake_mesh(
        args.output,
        vertices,
        faces,
        colour_mesh=colour_mesh,
        depth=depth,
        brick_res=args.brick_res,
        codec=args.codec,
        colour=args.color,
        provenance=prov,
        progress=(lambda s: _say(args, "  " + s)) if args.verbose else None,
    )
    peak = _peak_mib()
    bricks = sum(c["brick"] for c in rep.per_level)
    _say(
        args,
        f"wrote {rep.path}: {len(rep.per_level)} levels, {bricks} bricks, cube origin "
        f"{tuple(round(float(x), 6) for x in rep.origin)} size {rep.size:.6g}, "
        f"in {time.perf_counter() - t0:.2f} s, peak memory {peak:.0f} MiB",
    )
    return EXIT_OK


# OpenVDB (10.0) refuses a linear transform whose determinant is below 3e-15: voxels under
# 1.44e-5 units (measured), which the distance field of every level needs.
MIN_VOXEL = 1.5e-5


def check_scale(vertices, faces, brick_res: int, depth: int) -> None:
    """Refuse, before baking, a mesh too small for its finest voxels, too large to draw, or
    enclosing less than one finest voxel (an open surface closed flat, such as a quad)."""
    from gv.format.verify import MAX_DRAWN_EXTENT
    from gv.tools.mesh_bake import bounding_cube
    from gv.tools.mesh_repair import signed_volume
    from gv.tools.mesh_sdf import level_voxel_size

    origin, size = bounding_cube(vertices, brick_res)
    finest = level_voxel_size(size, brick_res, depth)
    if finest < MIN_VOXEL:
        raise GvInputError(
            f"the mesh is {size:.3g} across: at depth {depth} its voxels would be {finest:.3g}, below OpenVDB's "
            f"smallest ({MIN_VOXEL:g}); scale the mesh up or lower --depth"
        )
    if float(abs(origin).max()) + size > MAX_DRAWN_EXTENT:
        raise GvInputError(f"the mesh reaches {float(abs(origin).max()) + size:.3g} from 0, too far to draw in float32")
    volume = abs(signed_volume(vertices, faces))
    if volume < finest**3:
        raise GvInputError(
            f"the mesh encloses a volume of {volume:.3g}, less than one voxel ({finest:.3g} across) at depth "
            f"{depth}: an open or flat surface has no inside to fill"
        )


def _peak_mib() -> float:
    """Peak resident memory of this process so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_mesh(args: argparse.Namespace) -> int:
    from gv.tools.mesh_io import load_mesh
    from gv.tools.mesh_repair import repair

    t0 = time.perf_counter()
    inputs = [args.input, *([args.hypertexture] if args.hypertexture else [])]
    refuse_inputs_as_outputs([(f"-o {args.output}", args.output)], inputs)
    mesh = load_mesh(args.input)
    fixed = repair(mesh.vertices, mesh.faces, merge_tolerance=args.merge_tolerance, max_hole=args.max_hole)
    _say(args, f"{args.input}: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, colour: {mesh.colour_kind}")
    for change in fixed.changes or ["nothing to repair"]:
        _say(args, f"  repair: {change}")
    if args.hypertexture is not None:
        return _bake_hypertexture(args, fixed.vertices, fixed.faces, t0)
    source = {"input": Path(args.input).name, "input_sha256": _digest(args.input)}
    # Colour stays a function of the faces as loaded; the geometry is the repaired mesh.
    return _bake(args, fixed.vertices, fixed.faces, mesh if mesh.has_colour else None, "gv-bake mesh", source, t0)


def _bake_hypertexture(args: argparse.Namespace, vertices, faces, t0: float) -> int:
    from gv.cl.device import get_context
    from gv.params import load_toml
    from gv.tools.hypertexture import HypertextureParams, bake
    from gv.tools.mesh_hypertexture import mesh_shape

    params = load_toml(HypertextureParams, args.hypertexture)
    shape, offset = mesh_shape(vertices, faces, params, args.depth)
    extra = {"mesh": Path(args.input).name, "mesh_offset": [float(c) for c in offset]}
    summary = bake(
        get_context(args.device), params, args.output, shape=shape, depth=args.depth, codec=args.codec, provenance=extra
    )
    peak = _peak_mib()
    moved = tuple(round(-float(c), 6) for c in offset)
    _say(
        args,
        f"wrote {summary.path}: hypertexture on the mesh (centred: moved by {moved}), "
        f"{summary.depth + 1} levels, {summary.bricks} bricks, in {time.perf_counter() - t0:.2f} s, "
        f"peak memory {peak:.0f} MiB",
    )
    return EXIT_OK


def run_csg(args: argparse.Namespace) -> int:
    from gv.tools.csg_build import build, colour_mesh, manifold_arrays

    t0 = time.perf_counter()
    recipe = csg_recipe.load_recipe(args.recipe)
    meshes = [s.path for s in recipe.solids.values() if isinstance(s, csg_recipe.MeshSolid)]
    refuse_inputs_as_outputs([(f"-o {args.output}", args.output)], [args.recipe, *meshes])
    colours: dict[int, tuple] = {}
    solid, log = build(recipe, merge_tolerance=args.merge_tolerance, max_hole=args.max_hole, colours=colours)
    vertices, faces = manifold_arrays(solid)
    coloured = colour_mesh(solid, vertices, faces, colours, args.color)  # faces of solids without a colour take --color
    _say(
        args,
        f"{args.recipe}: {len(recipe.solids)} solids, result {recipe.result!r}: "
        f"{len(faces)} faces, volume {solid.volume():.6g}",
    )
    for line in log:
        _say(args, f"  {line}")
    source = {"recipe": Path(args.recipe).name, "recipe_sha256": _digest(args.recipe), "volume": solid.volume()}
    return _bake(args, vertices, faces, coloured, "gv-bake csg", source, t0)
