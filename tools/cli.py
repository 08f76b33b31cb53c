"""``gv-bake``: turn sources into ``.gvo`` brick octrees, and inspect or check them.

Each subcommand lives in its own module with ``add_parser(subparsers, parent)``.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence

from gv.cli_common import make_parser, run

SUBCOMMANDS = (
    "gv.tools.cli_inspect",  # info, verify
    "gv.tools.cli_sample",  # sample
    "gv.tools.cli_hypertexture",  # hypertexture
    "gv.tools.cli_mesh",  # mesh, csg
    "gv.tools.cli_vdb",  # vdb, export-vdb
    "gv.tools.cli_usd",  # export-usd
    "gv.tools.cli_batch",  # batch
)


def build_parser():
    parser, parent = make_parser("gv-bake", "Bake sources into .gvo sparse brick octrees, and inspect them.")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(name).add_parser(sub, parent)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run("gv-bake", build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
