"""Shared fixtures: a real OpenCL context (PoCL unless GV_DEVICE says otherwise); the order
of the run: fast tests first."""

from __future__ import annotations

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


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # A stable sort: tests of one rank keep their collection order.
    items.sort(key=lambda item: run_rank(item.path.name, item.get_closest_marker("slow") is not None))


@pytest.fixture(scope="session")
def ctx() -> GvContext:
    return get_context()
