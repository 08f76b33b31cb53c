"""``gv-bake export-usd``: a ``.gvo`` or a scene file as USD (UsdVol Volume + OpenVDB files).

pxr (usd-core) and pyopenvdb are imported only when the command runs, so ``gv-bake`` works
without them.
"""

from __future__ import annotations

import argparse
import time

from gv.cli_common import HelpFormatter
from gv.errors import EXIT_OK


def add_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "export-usd",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="write a .gvo or a scene file as USD, its volumes as OpenVDB files beside it",
        description="Write a UsdVol Volume with OpenVDBAsset fields (density, Cd, and a 'surface' level set "
        "where the source is solid) referencing a .vdb written next to the USD file; for a scene TOML, its "
        "volume instances as a PointInstancer and its meshes as UsdGeom meshes.",
    )
    p.add_argument("input", help=".gvo file or scene .toml")
    p.add_argument("-o", "--output", required=True, help="output .usda (text) or .usdc (binary) file")
    p.add_argument("--level", type=int, default=None, help="octree level to export (default: the deepest)")
    p.set_defaults(func=run_export_usd)


def run_export_usd(args: argparse.Namespace) -> int:
    try:
        from gv.tools.usd_export import export_usd
    except ImportError as exc:
        from gv.errors import GvInputError

        raise GvInputError(f"export-usd needs usd-core (pip install 'gv[usd]'): {exc}") from None

    t0 = time.perf_counter()
    s = export_usd(args.input, args.output, level=args.level)
    if not args.quiet:
        for path in s["vdb"]:
            print(f"wrote {path}")
        print(
            f"wrote {s['output']}: {len(s['vdb'])} volume(s), {s['instances']} instance(s), {s['meshes']} mesh(es), "
            f"in {time.perf_counter() - t0:.2f} s"
        )
    return EXIT_OK
