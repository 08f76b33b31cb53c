"""``gv-render scene.toml [-D key=value ...]``: render a scene file (see gv.pipelines.scene)."""

from __future__ import annotations

import argparse
from pathlib import Path

from gv.cli_common import HelpFormatter
from gv.errors import EXIT_OK
from gv.pipelines.scene import load_scene
from gv.pipelines.scene_render import render_scene


def add_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "scene",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="render a scene file: triangles (Embree) and voxel objects with instances (the default for .toml)",
    )
    p.add_argument("scene", help="scene .toml")
    p.add_argument(
        "-D",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one entry, e.g. -D render.width=256 (repeatable)",
    )
    p.add_argument(
        "--output-root",
        default=None,
        help="folder the scene's outputs must lie in (default: the scene file's own folder)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    scene, base = load_scene(args.scene, args.overrides)
    summary = render_scene(
        scene,
        base,
        device=args.device,
        progress=None if args.quiet else print,
        output_root=Path(args.output_root) if args.output_root else None,
        scene_file=Path(args.scene),
    )
    if not args.quiet:
        for path in summary["outputs"]:
            print(f"wrote {path}")
        print(f"{summary['seconds']:.2f} s")
    return EXIT_OK
