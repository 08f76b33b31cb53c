"""``gv-bake info FILE`` and ``gv-bake verify FILE`` (like vdb_print and nanovdb_validate)."""

from __future__ import annotations

import argparse
import json
import sys

from gv.cli_common import HelpFormatter
from gv.errors import EXIT_BAD_INPUT, EXIT_OK
from gv.format.reader import GvoFile
from gv.format.verify import verify


def add_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser("info", parents=[parent], formatter_class=HelpFormatter, help="print what a .gvo file holds")
    p.add_argument("file", help=".gvo file")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run_info)
    p = sub.add_parser(
        "verify",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="check every checksum and invariant",
    )
    p.add_argument("file", help=".gvo file")
    p.set_defaults(func=run_verify)


def file_summary(f: GvoFile) -> dict:
    """Everything `info` prints, as a dict."""
    stored = int(f.bricks["stored_size"].sum()) if len(f.bricks) else 0
    raw = int(f.bricks["raw_size"].astype("int64").sum()) if len(f.bricks) else 0
    return {
        "file": str(f.path),
        "version": ".".join(map(str, f.version)),
        "bytes": f.file_size,
        "bounds": {"origin": list(f.origin), "size": f.size},
        "tile_res": int(f.header["tile_res"]),
        "brick_res": f.layout.brick_res,
        "border": f.layout.border,
        "channels": [{"name": c.name, "type": c.type, "components": c.components} for c in f.layout.channels],
        "max_depth": f.max_depth,
        "nodes": len(f.nodes),
        "bricks": len(f.bricks),
        "levels": {str(k): v for k, v in f.kind_counts_per_level().items()},
        "brick_bytes_raw": raw,
        "brick_bytes_stored": stored,
        "compression_ratio": (raw / stored) if stored else 1.0,
        "provenance": f.provenance,
    }


def run_info(args: argparse.Namespace) -> int:
    with GvoFile(args.file) as f:
        s = file_summary(f)
    if args.json:
        json.dump(s, sys.stdout, indent=2, sort_keys=True)
        print()
        return EXIT_OK
    ch = ", ".join(f"{c['name']} {c['type']}x{c['components']}" for c in s["channels"])
    print(f"{s['file']}: gvo {s['version']}, {s['bytes']} bytes")
    print(f"  bounds     origin {tuple(s['bounds']['origin'])}, size {s['bounds']['size']}")
    print(
        f"  tree       {s['tile_res']}^3 node tiles, {s['brick_res']}^3 bricks + border {s['border']}, "
        f"max depth {s['max_depth']}"
    )
    print(f"  channels   {ch}")
    print(f"  nodes      {s['nodes']}, bricks {s['bricks']}")
    print(
        f"  bricks     {s['brick_bytes_raw']} bytes raw, {s['brick_bytes_stored']} stored "
        f"(ratio {s['compression_ratio']:.2f})"
    )
    print("  level  voxels/side       empty    terminal       brick")
    for level, counts in s["levels"].items():
        side = s["brick_res"] << int(level)
        print(f"  {level:>5}  {side:>11}  {counts['empty']:>10}  {counts['terminal']:>10}  {counts['brick']:>10}")
    if s["provenance"]:
        print(f"  provenance {json.dumps(s['provenance'], sort_keys=True)}")
    return EXIT_OK


def run_verify(args: argparse.Namespace) -> int:
    report = verify(args.file)
    if report.ok:
        if not args.quiet:
            print(f"{args.file}: ok ({report.bricks_checked} bricks checked)")
        return EXIT_OK
    if args.verbose:
        for problem in report.problems:
            print(f"{args.file}: {problem}", file=sys.stderr)
        if report.count > len(report.problems):
            print(f"{args.file}: ... and {report.count - len(report.problems)} more not listed", file=sys.stderr)
    else:
        print(f"{args.file}: {report.summary()}" + ("; -v lists them all" if report.count > 1 else ""), file=sys.stderr)
    return EXIT_BAD_INPUT
