"""Peak memory and exit codes of `gv-bake info`, `gv-bake verify` and `gv-render` on hostile
.gvo files (zstd bombs, deep provenance) against a legitimate one.

    .venv/bin/python bench/hostile_files.py [--old-tree DIR] [--render]

Each command runs in its own process; its peak resident memory is that process's
ru_maxrss. ``--old-tree DIR``: also run every command on the gv source tree in DIR (a
folder holding ``gv/`` with ``tools``, ``runtime``, ``kernels``, ``pipelines`` inside it, as
the package installs them), side by side, for a before/after comparison. ``--render`` adds
gv-render (PoCL, 16x16 pixels; slower).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_hardening_reader import RLE_BLOCK_MAX, declared_bomb, rebuild, zstd_rle_frame  # noqa: E402

from gv.format.reader import GvoFile  # noqa: E402
from gv.tools.sample import bake_sphere  # noqa: E402

# Runs a module of another source tree: the editable install's finder is taken off first.
OLD_RUNNER = """
import runpy, sys
tree, module = sys.argv[1], sys.argv[2]
sys.meta_path = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
sys.path.insert(0, tree)
sys.argv = [module, *sys.argv[3:]]
runpy.run_module(module, run_name="__main__", alter_sys=True)
"""


def make_files(folder: Path) -> dict[str, Path]:
    good = bake_sphere(folder / "good.gvo", depth=3, brick_res=8)
    with GvoFile(good) as f:
        n = len(f.bricks)
    gib = (1 << 30) // RLE_BLOCK_MAX  # RLE blocks of 1 GiB
    bombs = range(min(8, n))
    return {
        "legitimate (depth 3, 8^3 bricks)": good,
        "one frame claiming 2^62 bytes": rebuild(good, folder / "claims.gvo", stored={0: declared_bomb()}),
        "8 bricks of 1 GiB, size declared": rebuild(
            good, folder / "declared.gvo", stored={b: zstd_rle_frame(gib, declared=gib * RLE_BLOCK_MAX) for b in bombs}
        ),
        "8 bricks of 1 GiB, size undeclared": rebuild(
            good, folder / "undeclared.gvo", stored={b: zstd_rle_frame(gib, declared=None) for b in bombs}
        ),
        "provenance of 1,500 nested [": rebuild(good, folder / "nested.gvo", provenance=b"[" * 1500 + b"]" * 1500),
    }


CLI_MODULES = {  # command: (its module now, its module before the command lines moved to gv.pipelines)
    "gv-bake": ("cli_bake", "gv.tools.cli"),
    "gv-render": ("cli_render", "gv.runtime.cli"),
}


def cli_module(command: str, tree: str | None) -> str:
    """A command's module in a tree: gv.pipelines.cli_*, or where it was before it moved."""
    if command not in CLI_MODULES:
        return command
    name, before = CLI_MODULES[command]
    moved = Path(tree or Path(__file__).resolve().parent.parent, "pipelines", f"{name}.py").is_file()
    return f"gv.pipelines.{name}" if moved else before


def run(argv: list[str], tree: str | None) -> tuple[int, float, str]:
    """(exit code, peak RSS in MiB, first stderr line) of one command."""
    argv = [cli_module(argv[0], tree), *argv[1:]]
    cmd = [sys.executable, "-c", OLD_RUNNER, tree, *argv] if tree else [sys.executable, "-m", *argv]
    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        lines = [line.strip() for line in err.read().splitlines() if line.strip()]
    return proc.returncode, usage.ru_maxrss / 1024.0, (lines[0] if lines else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old-tree", help="also run the gv tree in this folder, for comparison")
    ap.add_argument("--render", action="store_true", help="also run gv-render (PoCL, 16x16)")
    args = ap.parse_args()
    commands = {"info": ["gv-bake", "info"], "verify": ["gv-bake", "verify"]}
    if args.render:
        commands["render"] = ["gv-render", "render", "--width", "16", "--height", "16", "--max-frames", "4", "-q"]
    trees = {"this tree": None} | ({"old tree": args.old_tree} if args.old_tree else {})
    with tempfile.TemporaryDirectory() as tmp:
        files = make_files(Path(tmp))
        print(f"{'file':36} {'bytes':>8} {'command':7} {'tree':9} {'exit':>4} {'peak MiB':>8}  first line")
        for label, path in files.items():
            for name, argv in commands.items():
                for tree_name, tree in trees.items():
                    code, peak, line = run([*argv, str(path)], tree)
                    line = line.replace(str(path), "FILE")[:90]
                    size = path.stat().st_size
                    print(f"{label:36} {size:>8} {name:7} {tree_name:9} {code:>4} {peak:>8.0f}  {line}", flush=True)


if __name__ == "__main__":
    main()
