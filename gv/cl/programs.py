"""Building the OpenCL programs in ``gv.kernels``: once per context and option set.

Kernel sources are package data (``kernels/*.cl`` and shared ``*.h`` headers) found with
``importlib.resources``; headers are combined by ``#include`` through ``-I``. Every build
uses ``-cl-std=CL1.2``: both PoCL and NVIDIA's driver report OpenCL C 1.2, and building the
same way on PoCL (CI) catches what the GPU compiler would refuse. ``GV_CL_OPTIONS`` adds
options to every build (a driver's tuning flags); a build they break fails with its log.
"""

from __future__ import annotations

import importlib.resources
import os
import shlex
import tempfile
import threading
import weakref
from collections.abc import Mapping
from pathlib import Path

import pyopencl as cl

from gv.cl.device import UNKNOWN_CPU_HINT, GvContext
from gv.errors import GvDeviceError

CL_STD = "-cl-std=CL1.2"

_lock = threading.Lock()
# per context, held weakly: a context's id can be reused by a later one once it is freed,
# and a program of another context would fail at its first launch
_cache: weakref.WeakKeyDictionary[cl.Context, dict[tuple[str, tuple[tuple[str, str], ...]], cl.Program]] = (
    weakref.WeakKeyDictionary()
)
_kernel_dir_cm: tempfile.TemporaryDirectory[str] | None = None  # the copy of a zipped package's
_kernel_dir: Path | None = None


def kernel_dir() -> Path:
    """The folder holding the kernel sources (copied out once if the package is zipped)."""
    global _kernel_dir, _kernel_dir_cm
    if _kernel_dir is None:
        root = importlib.resources.files("gv.kernels")
        if isinstance(root, Path):
            _kernel_dir = root
        else:
            # a zipped package: the compiler's -I needs a real folder, and as_file() takes
            # whole folders out of a zip only from Python 3.12 on
            _kernel_dir_cm = tempfile.TemporaryDirectory(prefix="gv-kernels-")
            _kernel_dir = Path(_kernel_dir_cm.name)
            for entry in root.iterdir():
                if entry.is_file() and entry.name.endswith((".cl", ".h")):
                    (_kernel_dir / entry.name).write_bytes(entry.read_bytes())
    return _kernel_dir


def kernel_source(name: str) -> str:
    path = kernel_dir() / name
    if not path.is_file():
        raise GvDeviceError(f"kernel source {name!r} is not in {kernel_dir()}")
    return path.read_text(encoding="utf-8")


def extra_options() -> list[str]:
    """``GV_CL_OPTIONS``: more build options for every program, a tuning knob of one driver
    (e.g. ``-cl-nv-maxrregcount=64``, which NVIDIA's alone accepts)."""
    return shlex.split(os.environ.get("GV_CL_OPTIONS", ""))


def _options(defines: Mapping[str, object]) -> list[str]:
    opts = [CL_STD, *extra_options(), "-I", str(kernel_dir())]
    for key, value in sorted(defines.items()):
        opts.append(f"-D{key}={value}")
    return opts


def _hint(exc: Exception) -> str:
    return f" ({UNKNOWN_CPU_HINT})" if "unknown target CPU" in str(exc) else ""


def build(ctx: GvContext, name: str, defines: Mapping[str, object] | None = None) -> cl.Program:
    """The built program for ``kernels/<name>`` with ``-D`` defines, cached per context."""
    defines = defines or {}
    key = (name, tuple(sorted((k, str(v)) for k, v in defines.items())) + (("", " ".join(extra_options())),))
    with _lock:
        programs = _cache.setdefault(ctx.context, {})
        program = programs.get(key)
        if program is None:
            source = kernel_source(name)
            try:
                program = cl.Program(ctx.context, source).build(options=_options(defines))
            except cl.RuntimeError as exc:  # build log is in the message
                raise GvDeviceError(f"building {name} for {ctx.info.name} failed{_hint(exc)}:\n{exc}") from exc
            programs[key] = program
    return program


def build_source(ctx: GvContext, source: str, tag: str) -> cl.Program:
    """Build an inline source (struct layout probes, tests) with the same options."""
    key = ("<inline>" + tag + str(hash(source)), (("", " ".join(extra_options())),))
    with _lock:
        programs = _cache.setdefault(ctx.context, {})
        program = programs.get(key)
        if program is None:
            try:
                program = cl.Program(ctx.context, source).build(options=_options({}))
            except cl.RuntimeError as exc:
                raise GvDeviceError(f"building {tag} for {ctx.info.name} failed{_hint(exc)}:\n{exc}") from exc
            programs[key] = program
    return program
