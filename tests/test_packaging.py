"""Packaging: a real wheel of the project carries every kernel source, byte for byte, and an
installed copy finds and builds them; programs are built once per context and define set."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pyopencl as cl
import pytest

from gv.cl.device import GvContext
from gv.cl.programs import build

ROOT = Path(__file__).resolve().parent.parent
KERNELS = ROOT / "kernels"
# The folders pyproject's package-dir maps into `gv`.
PACKAGE_DIRS = ["gv", "tools", "runtime", "kernels", "pipelines"]


def kernel_sources() -> list[Path]:
    sources = sorted([*KERNELS.glob("*.cl"), *KERNELS.glob("*.h")])
    assert any(p.suffix == ".cl" for p in sources) and any(p.suffix == ".h" for p in sources)
    return sources


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """``pip wheel`` of a copy of the tree (the build writes build/ and *.egg-info into its source)."""
    src = tmp_path_factory.mktemp("src")
    for path in ROOT.iterdir():  # pyproject.toml, README.md, licence files
        if path.is_file():
            shutil.copy2(path, src / path.name)
    for name in PACKAGE_DIRS:
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    out = tmp_path_factory.mktemp("wheel")
    # The venv's setuptools builds it; pip checks it against pyproject's build-system.requires.
    cmd = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation"]
    cmd += ["--check-build-dependencies", "-w", str(out), str(src)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"pip wheel failed:\n{proc.stdout}\n{proc.stderr}"
    wheels = list(out.glob("gv-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def test_wheel_holds_every_kernel_source_unchanged(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as zf:
        packaged = {name: zf.read(name) for name in zf.namelist() if name.startswith("gv/kernels/")}
    for path in kernel_sources():
        name = f"gv/kernels/{path.name}"
        assert name in set(packaged), f"{path.name} is not in {wheel.name}"
        assert packaged[name] == path.read_bytes(), f"{name} differs from kernels/{path.name}"
    for name, data in packaged.items():  # nothing stale or foreign under gv/kernels/
        source = KERNELS / name.removeprefix("gv/kernels/")
        assert source.is_file() and source.read_bytes() == data, f"{name} is not kernels/{source.name}"


def test_installed_wheel_builds_its_own_kernels(wheel: Path, tmp_path: Path) -> None:
    """A wheel installed as files (not the editable tree) finds its kernels and their headers."""
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(site)
    code = (
        "import gv, gv.cl.programs as p\n"
        "from gv.cl.device import get_context\n"
        "print(gv.__file__)\n"
        "print(p.kernel_dir())\n"
        "p.build(get_context(), 'depth.cl')\n"  # includes depth.h through -I
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    module, kernel_dir = proc.stdout.splitlines()[-2:]
    assert Path(module) == site / "gv" / "__init__.py"
    assert Path(kernel_dir) == site / "gv" / "kernels"


def test_programs_are_built_once_per_context_and_define_set(ctx: GvContext) -> None:
    plain = build(ctx, "depth.cl")
    assert build(ctx, "depth.cl") is plain
    assert build(ctx, "depth.cl", {}) is plain
    defined = build(ctx, "depth.cl", {"GV_PROBE_A": 1, "GV_PROBE_B": "x"})
    assert defined is not plain
    # Order and spelling of the values do not make another program.
    assert build(ctx, "depth.cl", {"GV_PROBE_B": "x", "GV_PROBE_A": "1"}) is defined
    assert build(ctx, "depth.cl", {"GV_PROBE_A": 2, "GV_PROBE_B": "x"}) is not defined
    options = defined.get_build_info(ctx.device, cl.program_build_info.OPTIONS)
    assert "-DGV_PROBE_A=1" in options and "-DGV_PROBE_B=x" in options and "-cl-std=CL1.2" in options


def test_another_context_builds_its_own_program(ctx: GvContext) -> None:
    context = cl.Context([ctx.device])
    other = GvContext(ctx.info, ctx.device, context, cl.CommandQueue(context))
    mine, theirs = build(ctx, "depth.cl"), build(other, "depth.cl")
    assert theirs is not mine and build(other, "depth.cl") is theirs
    assert theirs.get_info(cl.program_info.CONTEXT) == context


def test_zipped_wheel_builds_its_own_kernels(wheel: Path, tmp_path: Path) -> None:
    """Imported straight from the wheel file (a zip on sys.path), gv copies its kernels out to a
    real folder for the compiler's -I, headers included."""
    code = (
        "import gv, gv.cl.programs as p\n"
        "from gv.cl.device import get_context\n"
        "print(gv.__file__)\n"
        "print(' '.join(sorted(f.name for f in p.kernel_dir().iterdir())))\n"  # the copy dies with the process
        "p.build(get_context(), 'depth.cl')\n"
    )
    env = {**os.environ, "PYTHONPATH": str(wheel)}
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    module, copied = proc.stdout.splitlines()[-2:]
    assert module.startswith(str(wheel))  # gv came from the zip, not from the tree
    assert copied.split() == sorted(f.name for f in kernel_sources())
