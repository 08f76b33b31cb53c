"""One hypertexture bake split across Dask workers: subtrees below a level, merged into one file.

Every task runs tools/hypertexture.py's ``bake`` for one part: the levels above ``level``
as usual (a few nodes: cheap to repeat), then only a contiguous range of ``level``'s nodes
and everything under them (``bake(only=...)``), into a part file in a folder beside the
output. gv/format/merge.py then streams the parts into the output: the same bytes as a
single-process bake of the same parameters. The folder of the output must be shared by
the workers; each worker bakes on its own OpenCL device (``device`` picks it, as
``--device``). A worker that dies has its part baked again elsewhere.

    with dask_client(workers=2) as client:
        split_bake(client, params, "torus.gvo", level=3)
"""

from __future__ import annotations

import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gv.atomic import check_output_path
from gv.errors import GvInputError
from gv.format.merge import merge_parts, owned_range
from gv.tools.hypertexture import HypertextureParams

DEFAULT_LEVEL = 3  # up to 512 subtree roots: enough to balance a few dozen parts
PARTS_PER_WORKER = 4  # parts are uneven (some subtrees are empty): more of them balance the load


@dataclass(frozen=True)
class SubtreeRange:
    """``bake(only=...)`` for part ``part`` of ``parts``: at ``level``, the owned range of its
    nodes; every node elsewhere (the levels above, and below: the owned nodes' children)."""

    level: int
    part: int
    parts: int

    def __call__(self, level: int, coords: np.ndarray) -> np.ndarray:
        keep = np.ones(len(coords), dtype=bool)
        if level == self.level:
            start, stop = owned_range(len(coords), self.part, self.parts)
            keep[:start] = keep[stop:] = False
        return keep


@dataclass
class SplitSummary:
    path: str
    parts: int
    level: int
    seconds: float
    bake_seconds: float  # from the first part submitted to the last part done
    merge_seconds: float
    part_seconds: list[float]  # each part's bake, on its worker
    bytes: int
    bricks: int


def bake_part(
    params: HypertextureParams, depth: int, codec: str, only: SubtreeRange, path: str, device: str | None
) -> tuple[str, float]:
    """One part (run on a worker): the part's path and its bake's seconds."""
    from gv.cl.device import get_context
    from gv.tools.hypertexture import bake

    summary = bake(get_context(device), params, path, depth=depth, codec=codec, only=only)
    return path, summary.seconds


def split_bake(
    client,
    params: HypertextureParams,
    path,
    *,
    depth: int | None = None,
    level: int = DEFAULT_LEVEL,
    parts: int | None = None,
    codec: str = "zstd",
    device: str | None = None,
    retries: int = 2,
) -> SplitSummary:
    """Bake ``params`` to ``path`` as ``parts`` tasks of ``client``'s cluster (default: four
    per worker) split below ``level``, then merge them there (atomic, as a single bake)."""
    t0 = time.perf_counter()
    depth = params.max_depth if depth is None else depth
    if not 0 <= level <= depth:
        raise GvInputError(f"the split level must be in 0..{depth} (the depth), got {level}")
    if parts is None:
        parts = PARTS_PER_WORKER * max(1, len(client.nthreads()))
    if parts < 1:
        raise GvInputError(f"parts must be at least 1, got {parts}")
    out = check_output_path(path, "output")
    folder = Path(tempfile.mkdtemp(prefix=f".{out.name}.parts.", dir=out.parent))
    try:
        tasks = [
            client.submit(
                bake_part,
                params,
                depth,
                codec,
                SubtreeRange(level, i, parts),
                str(folder / f"part-{i:04d}.gvo"),
                device,
                key=f"bake-part-{out.name}-{i}-of-{parts}-{folder.name}",
                pure=False,
                retries=retries,
            )
            for i in range(parts)
        ]
        done = client.gather(tasks)
        t_baked = time.perf_counter()
        merged = merge_parts([p for p, _ in done], level, out, codec=codec)
        t_merged = time.perf_counter()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    from gv.format.reader import GvoFile

    with GvoFile(merged) as f:
        bricks = len(f.bricks)
    return SplitSummary(
        str(merged),
        parts,
        level,
        t_merged - t0,
        t_baked - t0,
        t_merged - t_baked,
        [t for _, t in done],
        merged.stat().st_size,
        bricks,
    )
