"""How a bake shares its memory budget (``--memory-mb``) between the stages that hold bricks.

The budget bounds a bake's working memory: the brick batches in flight (two: one computing,
one being stored; their device buffers count too, since a CPU device's memory is host
memory), the raw bricks queued for compression, and the node-bound chunks being prepared.
What a bake must keep whatever its budget comes on top: the node table and the brick index
(a few dozen bytes per node) and the process itself (interpreter, OpenCL runtime). A file
larger than the budget is fine: bricks leave memory as they are written.

Shares: half for the batches, a quarter for the compression queue (raw bricks and their
packed copies), a quarter for the node bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gv.errors import GvInputError
from gv.format.channels import BrickLayout

DEFAULT_MEMORY_MB = 1024
MAX_BATCH_BRICKS = 2048  # bricks per launch: enough for a CPU device
MAX_BATCH_BRICKS_GPU = 8192  # ... and to keep a GPU busy between the host's turns
MAX_CLASSIFY_NODES = 16384
BYTES_PER_BOUND_NODE = 64 * 200  # SUB^3 boxes, ~25 float64 values each, in NumPy temporaries
MB = 1 << 20


@dataclass(frozen=True)
class MemoryPlan:
    budget_mb: int
    batch_bricks: int  # bricks per launch
    pending_bytes: int  # raw bricks queued for compression
    classify_nodes: int  # nodes per node-bound chunk

    @staticmethod
    def brick_bytes(layout: BrickLayout, pad: int, host_sdf: bool) -> int:
        """Bytes one brick holds while in flight: on the device its shell coordinates (f32),
        octave counts (u8), encoded bytes (and host distances for a Python shape), on the
        host the encoded bytes copied back and the copy handed to the writer."""
        grown = (layout.side + 2 * pad) ** 3
        return grown * (5 + (4 if host_sdf else 0)) + 3 * layout.raw_size + 256

    @classmethod
    def for_bake(
        cls,
        budget_mb: int,
        layout: BrickLayout,
        pad: int,
        workers: int,
        host_sdf: bool,
        max_batch: int = MAX_BATCH_BRICKS,
    ) -> MemoryPlan:
        """The plan for a budget; a budget too small for one brick per stage is refused,
        naming the smallest that works."""
        per_brick = 2 * cls.brick_bytes(layout, pad, host_sdf)  # two batches in flight
        bound_chunks = 2 * workers + 2  # prepared ahead, decided ahead, the one on the device
        needs = (2 * per_brick, 8 * layout.raw_size, 4 * bound_chunks * BYTES_PER_BOUND_NODE)
        smallest = max(1, math.ceil(max(needs) / MB))
        if isinstance(budget_mb, bool) or budget_mb < smallest:
            raise GvInputError(
                f"--memory-mb {budget_mb} is too small for one batch of {layout.brick_res}^3 bricks: "
                f"the smallest that works is --memory-mb {smallest}"
            )
        budget = budget_mb * MB
        return cls(
            budget_mb=budget_mb,
            batch_bricks=min(max_batch, budget // 2 // per_brick),
            pending_bytes=budget // 8,  # its packed copies take up to as much again
            classify_nodes=min(MAX_CLASSIFY_NODES, budget // 4 // (bound_chunks * BYTES_PER_BOUND_NODE)),
        )
