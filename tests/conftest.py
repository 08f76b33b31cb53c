"""Shared fixtures: a real OpenCL context (PoCL unless GV_DEVICE says otherwise); the order
of the run: fast tests first."""

from __future__ import annotations

import os
from fnmatch import fnmatch

import pytest

from gv.cl.device import GvContext, get_context

# The order of the run, by test file name (fnmatch patterns; a file goes to the first
# that matches): device, format and packaging tests, then known-answer renders (a slab's
# transmittance is e^(-σd)), then golden images; "*" is every file not listed, in collection
# (alphabetical) order; then the slowest files (mesh repair, every sample script end to end);
# last, every test marked `slow`.
RUN_ORDER = [
    "test_device.py",
    "test_format_*.py",
    "test_packaging.py",
    "test_render_known.py",
    "test_render_golden.py",
    "*",
    "test_mesh_bake.py",
    "test_samples.py",
]


def run_rank(file_name: str, slow: bool) -> int:
    """The place of a test in the run: its file's index in RUN_ORDER."""
    if slow:
        return len(RUN_ORDER)
    for i, pattern in enumerate(RUN_ORDER):
        if pattern != "*" and fnmatch(file_name, pattern):
            return i
    return RUN_ORDER.index("*")


# What the GPU machine runs (`pytest --gpu-selection`, from every bench/gpu-*.sh): the files
# whose tests need an OpenCL device and nothing that machine lacks (OpenVDB, Embree, mesh
# libraries), less the tests that check the CPU machine's own set-up. gv is not installed
# there, so its pytest plugin (gv.testing, for the golden images) is named with
# `-p gv.testing`. GL texture slots need the GL loaders that bench/gpu-env.sh unpacks (it
# sets GV_GL_LOADERS then).
GPU_FILES = [
    "test_device.py",
    "test_depth.py",
    "test_noise.py",
    "test_hypertexture.py",
    "test_render_known.py",
    "test_render_reference.py",
    "test_render_cache.py",
    "test_zero_blocks.py",
    "test_compact.py",
    "test_empty_runs.py",
    "test_refinement.py",
    "test_instances.py",
    "test_io_slots.py",
    "test_io_slots_depth.py",
    "test_render_input.py",
    "test_io_timing.py",
    "test_subsample.py",
    "test_gpu_build.py",
    "test_specialize.py",
    "test_segments.py",
    "test_out_of_core.py",
    "test_render_golden.py",  # the tolerance between devices that gv.testing states
    "test_bake_pipeline.py",  # the bake's device encoding, bit for bit the host's
]
# (run_after, run_order: checks of the CPU suite's own order, which collect every file)
GPU_DESELECT = ["default_is_pocl", "cli_reports_missing", "no_platform", "run_after", "run_order"]


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--gpu-selection", action="store_true", help="only the tests the GPU machine runs (GPU_FILES)")


def pytest_ignore_collect(collection_path, config: pytest.Config) -> bool | None:
    # not even imported: the GPU machine lacks the libraries of the other files
    if config.getoption("--gpu-selection") and collection_path.suffix == ".py":
        return collection_path.name.startswith("test_") and collection_path.name not in GPU_FILES
    return None


def gpu_selected(item: pytest.Item) -> bool:
    deselect = GPU_DESELECT + ([] if os.environ.get("GV_GL_LOADERS") else ["gl_texture"])
    return item.path.name in GPU_FILES and not any(word in item.name for word in deselect)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--gpu-selection"):
        dropped = [item for item in items if not gpu_selected(item)]
        if dropped:
            config.hook.pytest_deselected(items=dropped)
            items[:] = [item for item in items if gpu_selected(item)]
    # A stable sort: tests of one rank keep their collection order.
    items.sort(key=lambda item: run_rank(item.path.name, item.get_closest_marker("slow") is not None))


@pytest.fixture(scope="session")
def ctx() -> GvContext:
    return get_context()


# the fixtures several test files draw with (a test file's own fixture of the name wins)
from helpers.views import blob_file, slab_file, sphere  # noqa: E402, F401
