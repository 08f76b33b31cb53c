"""Running gv's commands as a user does, and what a refusal must look like."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

# a device no machine has: a command that reaches device selection fails with exit 1, so
# exit 2 and the output's message show the output was refused before any device work
NO_DEVICE = ["--device", "no-such-opencl-device"]


def run_cli(module: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd)


def one_line_exit_2(res: subprocess.CompletedProcess, *fragments: str) -> None:
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1, res.stderr
    for fragment in fragments:
        assert fragment in res.stderr, res.stderr


def files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}
