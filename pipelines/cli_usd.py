"""``gv-render export-usd``: a scene file (or a ``.gvo``) as USD: the volume instances as a
PointInstancer, the meshes, the camera. The options and the report are ``gv-bake
export-usd``'s (gv.tools.cli_usd)."""

from __future__ import annotations

import argparse
import time

from gv.errors import EXIT_OK
from gv.tools.cli_usd import DESCRIPTION, add_usd_parser, report, usd_export_module


def add_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    p = add_usd_parser(
        sub,
        parent,
        "a scene .toml or a .gvo file",
        DESCRIPTION + " For a scene, its volume instances as a PointInstancer, its meshes as UsdGeom meshes "
        "and its camera as a UsdGeom camera.",
    )
    p.set_defaults(func=run_export_usd)


def run_export_usd(args: argparse.Namespace) -> int:
    from gv.pipelines.export import export_usd

    usd_export_module()  # a clear error if usd-core is missing
    t0 = time.perf_counter()
    report(args, export_usd(args.input, args.output, level=args.level), t0)
    return EXIT_OK
