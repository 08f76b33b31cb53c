"""Device stream compaction of request counts (runtime/compact.py) against NumPy."""

from __future__ import annotations

import numpy as np
import pyopencl as cl
import pytest

from gv.cl.timing import KernelTimer
from gv.runtime.compact import CHUNK, Compactor


@pytest.mark.parametrize(
    ("n", "density"),
    [(1, 1.0), (CHUNK, 0.0), (CHUNK, 1.0), (3 * CHUNK + 17, 0.001), (5 * CHUNK - 1, 0.3), (200_001, 0.02)],
)
def test_compaction_lists_the_counted_nodes_in_order_and_clears_them(ctx, n: int, density: float) -> None:
    rng = np.random.default_rng(n)
    flags = (rng.random(n) < density) * rng.integers(1, 70_000, n).astype(np.uint32)
    if density and n > 2 * CHUNK:
        flags[CHUNK : 2 * CHUNK] = 0  # a whole work group's chunk with nothing set
        flags[-1] = 1  # the last flag, in the last (partial) chunk
    mf = cl.mem_flags
    buf = cl.Buffer(ctx.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=flags)
    timer = KernelTimer(ctx.queue)
    compactor = Compactor(ctx, n, timer)
    ids, counts = compactor.run(buf)
    assert np.array_equal(ids, np.flatnonzero(flags))
    assert np.array_equal(counts, flags[ids])
    after = np.empty_like(flags)
    cl.enqueue_copy(ctx.queue, after, buf)
    assert not after.any()
    assert len(compactor.run(buf)[0]) == 0  # the flags were cleared: a second run finds none
