"""``gv-render``'s command line: the runtime's ``render`` and ``devices`` commands
(gv.runtime.cli) and this layer's ``tradeoff`` sweep and ``scene`` files.

    gv-render FILE.gvo -o out.exr [options]      (shorthand for `gv-render render FILE.gvo ...`)
    gv-render SCENE.toml [options]               (shorthand for `gv-render scene SCENE.toml ...`)
    gv-render tradeoff CONFIG.toml --out DIR     the speed/accuracy sweep
    gv-render compare A B [--fail T ...]         compare an image with a reference (idiff's exit codes)
    gv-render export-usd SCENE.toml -o OUT.usda  the scene as USD (gv.pipelines.cli_usd)
    gv-render devices                            list OpenCL devices

It lives here, above the runtime, because the sweep and the scenes bake and render: the
runtime itself imports nothing of gv.tools or gv.pipelines.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from gv.cli_common import make_parser, run
from gv.pipelines.cli_scene import add_parser as add_scene_parser
from gv.pipelines.cli_tradeoff import add_tradeoff_parser
from gv.pipelines.cli_usd import add_parser as add_usd_parser
from gv.pipelines.compare import add_compare_parser
from gv.runtime.cli import add_devices_parser, add_render_parser

COMMANDS = ("render", "devices", "tradeoff", "scene", "compare", "export-usd")


def build_parser() -> argparse.ArgumentParser:
    parser, parent = make_parser("gv-render", "Cone-trace .gvo brick octrees on an OpenCL device.")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND")
    add_render_parser(sub, parent)
    add_tradeoff_parser(sub, parent)
    add_scene_parser(sub, parent)
    add_compare_parser(sub, parent)
    add_usd_parser(sub, parent)
    add_devices_parser(sub, parent)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args and not args[0].startswith("-") and args[0] not in COMMANDS:
        args.insert(0, "scene" if args[0].lower().endswith(".toml") else "render")
    return run("gv-render", build_parser(), args)


if __name__ == "__main__":
    raise SystemExit(main())
