"""Named kernel launches timed with OpenCL profiling events.

Every launch in gv goes through :meth:`KernelTimer.launch` with a name, so a frame or a
bake can report where its device time went (``report()``), like pbrt's per-kernel table.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import pyopencl as cl


@dataclass
class KernelStat:
    launches: int = 0
    seconds: float = 0.0


@dataclass
class KernelTimer:
    queue: cl.CommandQueue
    enabled: bool = True
    _pending: list[tuple[str, cl.Event]] = field(default_factory=list)
    stats: dict[str, KernelStat] = field(default_factory=lambda: defaultdict(KernelStat))

    def launch(
        self,
        name: str,
        kernel: cl.Kernel,
        global_size: tuple[int, ...],
        local_size: tuple[int, ...] | None,
        *args: Any,
        wait_for: list[cl.Event] | None = None,
    ) -> cl.Event:
        """Enqueue ``kernel`` under ``name``; its duration is collected on the next ``collect``."""
        kernel.set_args(*args)
        event = cl.enqueue_nd_range_kernel(self.queue, kernel, global_size, local_size, wait_for=wait_for)
        if self.enabled:
            self._pending.append((name, event))
        return event

    def record(self, name: str, event: cl.Event) -> None:
        """Time a non-kernel command (a copy, a fill) under ``name``."""
        if self.enabled:
            self._pending.append((name, event))

    def collect(self) -> None:
        """Wait for the recorded events and add their durations to ``stats``."""
        for name, event in self._pending:
            event.wait()
            stat = self.stats[name]
            stat.launches += 1
            stat.seconds += (event.profile.end - event.profile.start) * 1e-9
        self._pending.clear()

    def reset(self) -> None:
        self.collect()
        self.stats.clear()

    def report(self) -> list[tuple[str, int, float]]:
        """(name, launches, seconds), slowest first."""
        self.collect()
        rows = [(name, s.launches, s.seconds) for name, s in self.stats.items()]
        return sorted(rows, key=lambda r: -r[2])
