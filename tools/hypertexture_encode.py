"""Hypertexture bricks encoded on the device (kernels/hypertexture_encode.cl).

The field kernel leaves each brick's shell coordinates on the device; this kernel turns
them into the stored bytes (density f16, colour rgba8, normal s8) and the per-brick
statistics of the node table, so the host only compresses and writes. It must give what
the host reference gives, byte for byte: ``HypertextureBaker.brick_channels`` followed by
``BrickLayout.encode_many`` (tests/test_bake_pipeline.py holds them side by side).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gv.format.channels import COLOR, NORMAL, BrickLayout, EncodedBricks

GROUP = 64  # work-items per brick (GV_ENCODE_GROUP)
FIXED_SCALE = 2.0**-32  # the kernel's sums are in units of 2^-32
COLOUR_TABLE = 1024  # entries of the colour map (gv.tools.hypertexture._colour_table)


@dataclass
class EncodedBatch:
    """One batch as the device left it: every brick encoded, and what decides its fate."""

    bricks: EncodedBricks
    void: np.ndarray  # bool (n,): every stored voxel void (u >= 1)
    core: np.ndarray  # bool (n,): every stored voxel core (u <= 0)
    octaves: int  # octaves evaluated over the batch's voxels

    def select(self, keep: np.ndarray) -> EncodedBricks:
        b = self.bricks
        return EncodedBricks(b.raw[keep], b.mean[keep], b.min[keep], b.max[keep])


@dataclass
class PendingEncoded:
    """A launched batch; ``result()`` waits for its copies."""

    layout: BrickLayout
    raw: np.ndarray
    mins: np.ndarray
    maxs: np.ndarray
    sums: np.ndarray
    flags: np.ndarray
    octaves: np.ndarray
    events: list
    timer: object
    keep_alive: tuple  # device buffers must outlive the copies

    def result(self) -> EncodedBatch:
        for e in self.events:
            e.wait()
        self.timer.collect()  # type: ignore[attr-defined]
        mean = (self.sums.astype(np.float64) * FIXED_SCALE / self.layout.brick_res**3).astype(np.float32)
        bricks = EncodedBricks(self.raw, mean, self.mins, self.maxs)
        void, core = (self.flags & 1) != 0, (self.flags & 2) != 0
        return EncodedBatch(bricks, void, core, int(self.octaves.sum(dtype=np.int64)))


def colour_table_u8(table: np.ndarray) -> np.ndarray:
    """The colour map quantized as stored: (1024, 4) uint8."""
    return np.ascontiguousarray(COLOR.quantize(table))


class DeviceEncoder:
    """Encodes bricks of one layout (density, colour[, normal]) from shell coordinates."""

    def __init__(self, ctx, layout: BrickLayout, colours: np.ndarray, timer) -> None:
        import pyopencl as cl

        from gv.cl.programs import build

        self._cl, self.ctx, self.layout, self.timer = cl, ctx, layout, timer
        self.normals = any(c.name == NORMAL.name for c in layout.channels)
        if len(colours) != COLOUR_TABLE:
            raise ValueError(f"the colour table has {COLOUR_TABLE} entries, not {len(colours)}")
        program = build(ctx, "hypertexture_encode.cl", {"GV_ENCODE_GROUP": GROUP})
        self._kernel = cl.Kernel(program, "gv_hypertexture_encode")
        mf = cl.mem_flags
        u8 = COLOR.dequantize(np.arange(256, dtype=np.uint8))
        s8 = NORMAL.dequantize(np.arange(-128, 128, dtype=np.int8))
        self._tables = [
            cl.Buffer(ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a))
            for a in (colour_table_u8(colours), u8, s8)
        ]

    def launch(self, shell, octaves, count: int, pad: int, wait_for=None) -> PendingEncoded:
        """Enqueue the encoding of ``count`` bricks whose shell coordinates (grown by ``pad``)
        and octave counts are in the device buffers ``shell`` and ``octaves``."""
        cl, layout = self._cl, self.layout
        c = layout.components
        n = max(count, 1)
        mf = cl.mem_flags
        raw_buf = cl.Buffer(self.ctx.context, mf.WRITE_ONLY, n * layout.raw_size)
        stat_bufs = [cl.Buffer(self.ctx.context, mf.WRITE_ONLY, n * c * size) for size in (4, 4, 8)]
        flag_buf = cl.Buffer(self.ctx.context, mf.WRITE_ONLY, n * 4)
        oct_buf = cl.Buffer(self.ctx.context, mf.WRITE_ONLY, n * 8)
        raw = np.zeros((count, layout.raw_size), dtype=np.uint8)
        mins = np.zeros((count, c), dtype=np.float32)
        maxs = np.zeros((count, c), dtype=np.float32)
        sums = np.zeros((count, c), dtype=np.int64)
        flags = np.zeros(count, dtype=np.int32)
        octave_sums = np.zeros(count, dtype=np.int64)
        events = []
        if count:
            self.timer.launch(
                "hypertexture_encode", self._kernel, (GROUP, count), (GROUP, 1),
                shell, octaves, np.int32(layout.brick_res), np.int32(pad), np.int32(self.normals),
                *self._tables, np.int32(layout.raw_size), raw_buf, *stat_bufs, flag_buf, oct_buf,
                wait_for=wait_for,
            )  # fmt: skip
            q = self.ctx.queue
            events = [
                cl.enqueue_copy(q, host, buf, is_blocking=False)
                for host, buf in zip(
                    (raw, mins, maxs, sums, flags, octave_sums), (raw_buf, *stat_bufs, flag_buf, oct_buf), strict=True
                )
            ]
        bufs = (raw_buf, *stat_bufs, flag_buf, oct_buf)
        return PendingEncoded(layout, raw, mins, maxs, sums, flags, octave_sums, events, self.timer, bufs)
