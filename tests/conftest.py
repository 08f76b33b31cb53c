"""Shared fixtures: a real OpenCL context (PoCL unless GV_DEVICE says otherwise)."""

from __future__ import annotations

import pytest

from gv.cl.device import GvContext, get_context


@pytest.fixture(scope="session")
def ctx() -> GvContext:
    return get_context()
