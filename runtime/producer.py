"""The producer: reads requested bricks from the memory-mapped file, checksums verified.

A brick whose checksum or codec fails is reported once (logging, with the reader's
message) and marked bad for good: the renderer draws it as missing (its coarser fallback)
and never asks for it again, so a damaged file degrades an image instead of crashing it.
Commands that write images refuse to write one drawn so (Renderer.check_bricks_read).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from gv.errors import GvoFormatError
from gv.format.layout import NONE
from gv.format.reader import GvoFile

log = logging.getLogger("gv.runtime")


@dataclass
class Batch:
    nodes: list[int] = field(default_factory=list)  # nodes whose brick was read, in request order
    raw: list[bytes] = field(default_factory=list)  # their decoded bricks
    bad: list[int] = field(default_factory=list)  # nodes whose brick failed to read (first time only)
    bytes_read: int = 0  # stored (possibly compressed) bytes read from the file


class Producer:
    def __init__(self, gvo: GvoFile) -> None:
        self.gvo = gvo
        self._brick_of = np.asarray(gvo.nodes["brick"], dtype=np.int64)
        self.bad_nodes: set[int] = set()
        self.first_error: GvoFormatError | None = None  # the reader's message for the first bad brick

    def read(self, node_ids: np.ndarray) -> Batch:
        batch = Batch()
        for node in (int(n) for n in node_ids):
            brick = int(self._brick_of[node])
            if brick == NONE or node in self.bad_nodes:
                continue
            try:
                raw = self.gvo.raw_brick(brick)
            except GvoFormatError as exc:
                say = log.debug if self.bad_nodes else log.warning  # one line; the count comes at the end
                say("gv-render: brick %d (node %d) is unreadable, rendered as missing: %s", brick, node, exc)
                self.bad_nodes.add(node)
                self.first_error = self.first_error or exc
                batch.bad.append(node)
                continue
            batch.bytes_read += int(self.gvo.bricks["stored_size"][brick])
            batch.nodes.append(node)
            batch.raw.append(raw)
        return batch
