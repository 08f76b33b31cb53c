"""``gv-bake export-usd``: a ``.gvo`` as USD (a UsdVol Volume and the OpenVDB file beside it).

A scene file is exported by ``gv-render export-usd`` (gv.pipelines.cli_usd), from the layer
that reads scene files; both commands share the options and the report defined here. pxr
(usd-core) and pyopenvdb are imported only when the command runs, so ``gv-bake`` works
without them.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from gv.cli_common import HelpFormatter
from gv.errors import EXIT_OK, GvInputError

DESCRIPTION = (
    "Write a UsdVol Volume with OpenVDBAsset fields (density, Cd, and a 'surface' level set where the source "
    "is solid) referencing a .vdb written next to the USD file."
)


def add_usd_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser, inputs: str, description: str):
    p = sub.add_parser(
        "export-usd",
        parents=[parent],
        formatter_class=HelpFormatter,
        help=f"write {inputs} as USD, its volumes as OpenVDB files beside it",
        description=description,
    )
    p.add_argument("input", help=inputs)
    p.add_argument("-o", "--output", required=True, help="output .usda (text) or .usdc (binary) file")
    p.add_argument("--level", type=int, default=None, help="octree level to export (default: the deepest)")
    return p


def add_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    p = add_usd_parser(sub, parent, "a .gvo file", DESCRIPTION + " For a scene file, use gv-render export-usd.")
    p.set_defaults(func=run_export_usd)


def usd_export_module():
    try:
        from gv.tools import usd_export
    except ImportError as exc:
        raise GvInputError(f"export-usd needs usd-core (pip install 'gv[usd]'): {exc}") from None
    return usd_export


def report(args: argparse.Namespace, summary: dict, t0: float) -> None:
    if args.quiet:
        return
    for path in summary["vdb"]:
        print(f"wrote {path}")
    print(
        f"wrote {summary['output']}: {len(summary['vdb'])} volume(s), {summary['instances']} instance(s), "
        f"{summary['meshes']} mesh(es), in {time.perf_counter() - t0:.2f} s"
    )


def run_export_usd(args: argparse.Namespace) -> int:
    if Path(args.input).suffix.lower() == ".toml":
        raise GvInputError(f"{args.input}: a scene file is exported by 'gv-render export-usd', not gv-bake")
    t0 = time.perf_counter()
    report(args, usd_export_module().export_gvo_usd(args.input, args.output, level=args.level), t0)
    return EXIT_OK
