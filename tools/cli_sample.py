"""``gv-bake sample``: bake a small analytic sphere (a file to try the other tools on)."""

from __future__ import annotations

import argparse
import time

from gv.cli_common import HelpFormatter
from gv.errors import EXIT_OK
from gv.tools.sample import bake_sphere


def add_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "sample",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="bake an analytic soft sphere",
    )
    p.add_argument("-o", "--output", required=True, help="output .gvo file")
    g = p.add_argument_group("sphere")
    g.add_argument("--depth", type=int, default=3, help="deepest level")
    g.add_argument("--brick-res", type=int, default=8, choices=(8, 16), help="interior voxels per brick side")
    g.add_argument("--radius", type=float, default=0.8, help="radius in the [-1, 1]^3 cube")
    g.add_argument("--shell", type=float, default=0.1, help="width of the soft shell")
    g.add_argument("--codec", default="zstd", choices=("zstd", "none"), help="brick codec")
    p.set_defaults(func=run_sample)


def run_sample(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    path = bake_sphere(
        args.output,
        depth=args.depth,
        brick_res=args.brick_res,
        radius=args.radius,
        shell=args.shell,
        codec=args.codec,
    )
    if not args.quiet:
        print(f"wrote {path} in {time.perf_counter() - t0:.2f} s")
    return EXIT_OK
