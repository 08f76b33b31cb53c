"""Device stream compaction of request counts into node ids (``kernels/render_compact.cl``).

pyopencl's own ``copy_if`` needs the Mako template engine at run time; these three small
kernels do the same on OpenCL 1.2 and keep the output in index order (deterministic).
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from gv.cl.device import GvContext
from gv.cl.programs import build
from gv.cl.timing import KernelTimer

WG = 256
ITEMS = 16
CHUNK = WG * ITEMS
MAX_GROUPS = 1 << 20  # the scan pass is one work group looping over the counts


class Compactor:
    """Compacts a ``uint`` count buffer of ``n`` entries into the ascending indices of the nonzero
    ones and their counts, clearing the counts."""

    def __init__(self, ctx: GvContext, n: int, timer: KernelTimer) -> None:
        self.ctx, self.n, self.timer = ctx, n, timer
        self.groups = max(1, -(-n // CHUNK))
        if self.groups > MAX_GROUPS:
            raise ValueError(f"{n} flags exceed the compactor's {MAX_GROUPS * CHUNK}")
        prog = build(ctx, "render_compact.cl", {"GV_WG": WG, "GV_ITEMS": ITEMS})
        self._count = cl.Kernel(prog, "compact_count")
        self._scan = cl.Kernel(prog, "compact_scan")
        self._write = cl.Kernel(prog, "compact_write")
        mf = cl.mem_flags
        self._group_counts = cl.Buffer(ctx.context, mf.READ_WRITE, 4 * self.groups)
        self._total = cl.Buffer(ctx.context, mf.READ_WRITE, 4)
        self.out = cl.Buffer(ctx.context, mf.READ_WRITE, 4 * max(n, 1))
        self.out_counts = cl.Buffer(ctx.context, mf.READ_WRITE, 4 * max(n, 1))

    def run(self, flags: cl.Buffer) -> tuple[np.ndarray, np.ndarray]:
        """The indices whose count is nonzero, ascending, and their counts (which are zero afterwards)."""
        n = np.uint32(self.n)
        g = (self.groups * WG,)
        self.timer.launch("compact_count", self._count, g, (WG,), flags, n, self._group_counts)
        self.timer.launch(
            "compact_scan", self._scan, (WG,), (WG,), self._group_counts, np.uint32(self.groups), self._total
        )
        # enqueued before the count is read back (no round trip in between); its work groups
        # with no flag leave at once, so a frame that asked for nothing costs little more
        self.timer.launch(
            "compact_write", self._write, g, (WG,), flags, n, np.uint32(self.groups), self._group_counts,
            self._total, self.out, self.out_counts,
        )  # fmt: skip
        total = np.zeros(1, dtype=np.uint32)
        self.timer.record("read_request_count", cl.enqueue_copy(self.ctx.queue, total, self._total))
        ids = np.zeros(int(total[0]), dtype=np.uint32)
        counts = np.zeros(int(total[0]), dtype=np.uint32)
        if len(ids):
            self.timer.record("read_requests", cl.enqueue_copy(self.ctx.queue, ids, self.out))
            self.timer.record("read_request_counts", cl.enqueue_copy(self.ctx.queue, counts, self.out_counts))
        return ids, counts
