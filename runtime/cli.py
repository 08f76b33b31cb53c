"""``gv-render``: render .gvo files by cone tracing on an OpenCL device."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from gv.cl.device import choose_device, list_devices
from gv.cli_common import make_parser, run
from gv.errors import EXIT_OK


def run_list_devices(args: argparse.Namespace) -> int:
    chosen, _ = choose_device(args.device)
    for info, _ in list_devices():
        mark = "*" if info == chosen else " "
        print(f"{mark} {info.label}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser, parent = make_parser("gv-render", "Cone-trace .gvo brick octrees on an OpenCL device.")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND")
    p = sub.add_parser("devices", parents=[parent], help="list OpenCL devices (* = the one gv would use)")
    p.set_defaults(func=run_list_devices)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run("gv-render", build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
