"""``gv-bake``'s command line: the baking tools' commands (gv.tools.cli) with what needs this
layer handed down to them (the scene reader of ``hypertexture --for-scene``).

It lives here, above the tools, because a scene file is read with the runtime's settings:
the tools themselves import nothing of gv.runtime or gv.pipelines.
"""

from __future__ import annotations

from collections.abc import Sequence

from gv.cli_common import run
from gv.pipelines.bake_views import scene_views
from gv.tools.cli import build_parser as build_tools_parser


def build_parser():
    parser = build_tools_parser()
    parser.set_defaults(scene_views=scene_views)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run("gv-bake", build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
