"""What ``gv-bake`` and ``gv-render`` share: common options, logging, exit codes.

Exit codes: 0 ok; 1 the job failed; 2 bad usage or bad input (argparse's own errors are 2
too). Errors are one line on stderr, ``PROG: error: MESSAGE``; ``-v`` adds the traceback.
"""

from __future__ import annotations

import argparse
import logging
import sys
import traceback
from collections.abc import Callable, Sequence

from gv.errors import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, GvError
from gv.version import __version__

EPILOG = "exit codes: 0 ok, 1 the job failed, 2 bad usage or bad input file"


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    pass


def common_options() -> argparse.ArgumentParser:
    """A parent parser with the options every subcommand takes."""
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("common options")
    g.add_argument(
        "--device",
        default=None,
        help="OpenCL device: pocl, cpu, gpu, nvidia, a name substring or P:D (default: $GV_DEVICE, else PoCL)",
    )
    g.add_argument("-v", "--verbose", action="count", default=0, help="more output (-vv: debug)")
    g.add_argument("-q", "--quiet", action="store_true", help="only errors")
    return p


def make_parser(prog: str, description: str) -> tuple[argparse.ArgumentParser, argparse.ArgumentParser]:
    """(top-level parser, parent of common options for the subcommands)."""
    parent = common_options()
    # Common options go on each subcommand only: argparse lets a subparser's defaults
    # overwrite values given before the command name.
    parser = argparse.ArgumentParser(prog=prog, description=description, epilog=EPILOG, formatter_class=HelpFormatter)
    parser.add_argument("--version", action="version", version=f"{prog} {__version__}")
    return parser, parent


def setup_logging(args: argparse.Namespace) -> None:
    level = logging.ERROR if args.quiet else (logging.INFO if args.verbose == 0 else logging.DEBUG)
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr, force=True)


def run(prog: str, parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse, dispatch to ``args.func(args) -> int``, and map errors to exit codes."""
    args = parser.parse_args(argv)
    for name, default in (("verbose", 0), ("quiet", False), ("device", None)):
        if not hasattr(args, name):
            setattr(args, name, default)
    setup_logging(args)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    try:
        return int(func(args) or EXIT_OK)
    except GvError as exc:
        if args.verbose:
            traceback.print_exc()
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"{prog}: error: {first_line}", file=sys.stderr)
        if args.verbose and len(str(exc).splitlines()) > 1:
            print(str(exc), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK
    except Exception as exc:  # a bug: say so in one line, the traceback with -v
        if args.verbose:
            traceback.print_exc()
        print(f"{prog}: error: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILURE
