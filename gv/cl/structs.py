"""Structs shared between host and device: one definition each, checked on the device.

A device struct is written once in C, in a header under ``kernels/``, and once as a NumPy
dtype here or in the module that owns it, wrapped in :class:`DeviceStruct`. ``check(ctx)``
compiles a probe that writes ``sizeof`` and every ``offsetof`` on the device and compares
them with the dtype, so a padding difference (a ``float3`` is 16 bytes) is caught on the
very device that will read the bytes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from gv.cl.device import GvContext
from gv.cl.programs import build_source
from gv.errors import GvDeviceError
from gv.format.layout import field_offset

REGISTRY: list[DeviceStruct] = []


@dataclass(frozen=True)
class DeviceStruct:
    c_name: str  # e.g. "gv_node" (a typedef in the header)
    header: str  # header in kernels/ that defines it
    dtype: np.dtype

    def __post_init__(self) -> None:
        REGISTRY.append(self)  # so the tests check every struct that exists

    def probe_source(self) -> str:
        fields = list(self.dtype.names or ())
        # OpenCL C has no offsetof: measure member addresses inside a real buffer.
        lines = [
            f'#include "{self.header}"',
            f"__kernel void probe(__global ulong *out, __global {self.c_name} *s) {{",
            "    __global char *base = (__global char *)s;",
            f"    out[0] = sizeof({self.c_name});",
        ]
        for i, name in enumerate(fields, start=1):
            lines.append(f"    out[{i}] = (ulong)((__global char *)&s->{name} - base);")
        lines.append("}")
        return "\n".join(lines)

    def device_layout(self, ctx: GvContext) -> tuple[int, dict[str, int]]:
        """(sizeof, {field: offsetof}) as the device's compiler sees them."""
        fields = list(self.dtype.names or ())
        program = build_source(ctx, self.probe_source(), f"probe:{self.c_name}")
        out = np.zeros(1 + len(fields), dtype=np.uint64)
        buf = cl.Buffer(ctx.context, cl.mem_flags.WRITE_ONLY, out.nbytes)
        scratch = cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, max(self.dtype.itemsize, 16) * 2)
        cl.Kernel(program, "probe")(ctx.queue, (1,), None, buf, scratch)
        cl.enqueue_copy(ctx.queue, out, buf)
        ctx.queue.finish()
        return int(out[0]), {name: int(out[i + 1]) for i, name in enumerate(fields)}

    def check(self, ctx: GvContext) -> None:
        """Raise GvDeviceError if the dtype and the device disagree on any byte."""
        size, offsets = self.device_layout(ctx)
        problems = []
        if size != self.dtype.itemsize:
            problems.append(f"sizeof {size} on device vs itemsize {self.dtype.itemsize}")
        for name, offset in offsets.items():
            host = field_offset(self.dtype, name)
            if host != offset:
                problems.append(f"{name}: offset {offset} on device vs {host}")
        if problems:
            raise GvDeviceError(f"struct {self.c_name} layout mismatch: " + "; ".join(problems))
