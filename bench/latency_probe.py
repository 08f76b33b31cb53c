"""The device's latency for one dependent load: global memory (plain and read-only) and 3D images.

    python bench/latency_probe.py [--device pocl|nvidia|P:D]

One work item follows a chain of indices (each load's address is the value the last one
read) through buffers of several sizes, so that the chain sits in the first-level cache, the
second-level cache or device memory; and through a 3D float image read with the nearest and
the linear filter, each read's coordinates taken from the last one's value. The time of a
hop is what a march step pays for each lookup that depends on the one before (a node's
child, the brick of a node): a small frame, whose rays run one after the other on idle
hardware, lasts about as many of these as its longest ray makes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import pyopencl as cl  # noqa: E402

from gv.cl.device import get_context  # noqa: E402

SOURCE = """
__kernel void chase(__global const uint *next, uint hops, __global uint *out)
{
    uint i = 0u;
    for (uint k = 0u; k < hops; ++k)
        i = next[i];
    out[0] = i;
}
__kernel void chase_ro(__global const uint *restrict next, uint hops, __global uint *restrict out)
{
    uint i = 0u;
    for (uint k = 0u; k < hops; ++k)
        i = next[i];
    out[0] = i;
}
__constant sampler_t nearest = CLK_NORMALIZED_COORDS_FALSE | CLK_ADDRESS_CLAMP_TO_EDGE | CLK_FILTER_NEAREST;
__constant sampler_t linear = CLK_NORMALIZED_COORDS_FALSE | CLK_ADDRESS_CLAMP_TO_EDGE | CLK_FILTER_LINEAR;
/* the image holds, at each voxel, the coordinates of the next voxel to read (x, y, z) */
#define CHASE_IMAGE(name, sampler)                                                             \
    __kernel void name(__read_only image3d_t img, uint hops, __global float4 *out)              \
    {                                                                                           \
        float4 p = (float4)(0.5f, 0.5f, 0.5f, 0.0f);                                            \
        for (uint k = 0u; k < hops; ++k) {                                                      \
            float4 v = read_imagef(img, sampler, p);                                            \
            p = (float4)(v.x + 0.5f, v.y + 0.5f, v.z + 0.5f, 0.0f);                             \
        }                                                                                       \
        out[0] = p;                                                                             \
    }
CHASE_IMAGE(chase_nearest, nearest)
CHASE_IMAGE(chase_linear, linear)
"""


def cycle(n: int, rng: np.random.Generator, stride: int) -> np.ndarray:
    """A random cycle through n slots spaced ``stride`` words apart (one per cache line)."""
    order = rng.permutation(n)
    nxt = np.zeros(n * stride, dtype=np.uint32)
    nxt[order * stride] = np.roll(order, -1) * stride
    return nxt


def timed(queue, kernel, args, reps: int = 5) -> float:
    best = float("inf")
    kernel.set_args(*args)
    for _ in range(reps):
        ev = cl.enqueue_nd_range_kernel(queue, kernel, (1,), (1,))
        ev.wait()
        best = min(best, (ev.profile.end - ev.profile.start) * 1e-9)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--hops", type=int, default=20000)
    args = ap.parse_args(argv)
    ctx = get_context(args.device)
    c, q = ctx.context, ctx.queue
    prog = cl.Program(c, SOURCE).build(options=["-cl-std=CL1.2"])
    names = ("chase", "chase_ro", "chase_nearest", "chase_linear")
    chase, chase_ro, chase_nearest, chase_linear = (cl.Kernel(prog, n) for n in names)
    rng = np.random.default_rng(1)
    mf = cl.mem_flags
    out = cl.Buffer(c, mf.READ_WRITE, 16)
    print(f"device: {ctx.info.label}")
    hops = np.uint32(args.hops)
    for kib in (16, 128, 1024, 8192, 65536, 524288):
        lines = kib * 1024 // 128  # one hop per 128-byte line
        buf = cl.Buffer(c, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=cycle(lines, rng, 32))
        plain = timed(q, chase, (buf, hops, out))
        ro = timed(q, chase_ro, (buf, hops, out))
        print(f"buffer {kib:>7} KiB: {1e9 * plain / args.hops:7.1f} ns a hop, restrict {1e9 * ro / args.hops:7.1f} ns")
        buf.release()
    for side in (16, 64, 256):
        n = side**3
        order = rng.permutation(n)
        coords = np.zeros((n, 4), dtype=np.float32)
        nxt = np.roll(order, -1)
        coords[order, 0], coords[order, 1], coords[order, 2] = nxt % side, (nxt // side) % side, nxt // side**2
        fmt = cl.ImageFormat(cl.channel_order.RGBA, cl.channel_type.FLOAT)
        host = coords.reshape(side, side, side, 4)
        img = cl.create_image(c, mf.READ_ONLY | mf.COPY_HOST_PTR, fmt, shape=(side,) * 3, hostbuf=host)
        near = timed(q, chase_nearest, (img, hops, out))
        lin = timed(q, chase_linear, (img, hops, out))
        print(f"image {side:>4}^3 float4: {1e9 * near / args.hops:7.1f} ns a read (nearest), "
              f"{1e9 * lin / args.hops:7.1f} ns (linear)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
