"""``gv-bake batch MANIFEST.toml``: bake many assets, skipping the unchanged ones."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gv.cli_common import HelpFormatter
from gv.errors import EXIT_FAILURE, EXIT_OK, GvInputError
from gv.tools.batch import SUMMARY_NAME, AssetResult, check_summary, load_manifest, run_batch, write_summary


def add_parser(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "batch",
        parents=[parent],
        formatter_class=HelpFormatter,
        help="bake every asset of a manifest (TOML)",
        description="Bake the assets of a manifest in parallel; outputs are named by a content hash, so "
        "unchanged assets are skipped and an interrupted batch resumes. Exit 1 if any asset failed.",
    )
    p.add_argument("manifest", help="manifest .toml")
    p.add_argument("--jobs", type=int, default=None, help="parallel bakes (default: the manifest's batch.jobs)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the bakes as tasks of the Dask scheduler at ADDRESS (tcp://host:8786), or of an embedded "
        "local cluster with 'local'; the output folder must be shared by every worker",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes of the embedded local Dask cluster (default: the CPU count); implies --scheduler local",
    )
    p.add_argument("--summary", default=None, help=f"JSON summary path (default: OUTPUT/{SUMMARY_NAME})")
    p.add_argument(
        "--output-root",
        default=None,
        help="folder the manifest's batch.output must lie in (default: the manifest's own folder)",
    )
    p.set_defaults(func=run)


def _printer(quiet: bool):
    tty = sys.stderr.isatty()

    def show(result: AssetResult, done: int, total: int) -> None:
        if quiet:
            return
        mark = {"baked": "baked", "cached": "unchanged", "failed": "FAILED"}[result.status]
        detail = f" ({result.error})" if result.error else (f" {result.seconds:.1f} s" if result.seconds else "")
        line = f"[{done}/{total}] {result.name}: {mark}{detail}"
        print(("\r\033[K" if tty else "") + line, file=sys.stderr, end="\n")

    return show


def run(args: argparse.Namespace) -> int:
    manifest = load_manifest(args.manifest, output_root=args.output_root)
    if args.jobs is not None and args.jobs < 1:
        raise GvInputError(f"--jobs must be at least 1, not {args.jobs}")
    summary = Path(args.summary) if args.summary else manifest.output / SUMMARY_NAME
    if args.summary:  # the default folder is made by the batch itself
        check_summary(summary, manifest)  # before any bake: a bad path wastes no work
    if args.workers is not None and args.workers < 1:
        raise GvInputError(f"--workers must be at least 1, not {args.workers}")
    if args.scheduler is not None or args.workers is not None:
        if args.jobs is not None:
            raise GvInputError("--jobs is for local processes; with --scheduler or --workers give --workers")
        if args.workers is not None and args.scheduler not in (None, "local"):
            raise GvInputError("--workers is for the embedded cluster; a scheduler at an address has its own")
        from gv.tools.batch_dask import dask_client, run_batch_on_cluster

        address = None if args.scheduler in (None, "local") else args.scheduler
        with dask_client(address, args.workers) as client:
            results = run_batch_on_cluster(manifest, client, device=args.device, progress=_printer(args.quiet))
    else:
        results = run_batch(manifest, jobs=args.jobs, device=args.device, progress=_printer(args.quiet))
    write_summary(results, summary)
    failed = [r for r in results if r.status == "failed"]
    if not args.quiet:
        counts = {s: sum(r.status == s for r in results) for s in ("baked", "cached", "failed")}
        print(f"{counts['baked']} baked, {counts['cached']} unchanged, {counts['failed']} failed; summary: {summary}")
    return EXIT_FAILURE if failed else EXIT_OK
