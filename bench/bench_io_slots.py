"""I/O slots (seed section 6.6, Fig. 25): cost of each storage kind, alone and with a rendered frame.

    python bench/bench_io_slots.py [--device pocl|nvidia|P:D] [--json OUT] [--quick]
                                   [--size 512] [--repeat 20] [--render-repeat 5]

For colour and depth, every storage kind of gv/pipelines/storage.py at size x size pixels:
host arrays (float32 and uint8 colour, RGBA and BGRA; float32 depth), OpenCL buffers (float32
and uint8 colour, float32 depth), OpenCL images (colour, float and unorm8), EXR files, and
OpenGL textures (moderngl over headless EGL; rows say why when no context can be made).
Depth storages hold OpenGL window depth (near 0.1, far 100) except EXR (camera-space Z).
Two directions: "read" moves the storage into the renderer's frame (an input slot, iColor /
iDepth), "write" moves the frame into the storage (an output slot, oColor / oDepth).
- alone: the transfer by itself, ``storage.read`` into a frame buffer or ``storage.write``
  from one, up to the end of the device queue (wall time, median of ``--repeat``);
- with rendering: one warm frame of the sample sphere (``Renderer.render``, ``download=False``)
  and the transfer, median of ``--render-repeat``: for "write", the frame's output written to
  the storage (depth: the renderer's ray distance first turned into eye depth, one conversion
  kernel); for "read", the storage read and then used as the frame's input (colour under the
  volume, or depth as the rays' limit, eye depth turned into ray distance by one conversion
  kernel). A depth limit stops rays early, so "depth read" frames can be cheaper than the
  frame alone. "in frame" is the transfer's own wall time inside those frames (the frame-to-
  frame noise of the render is larger than most transfers, so a difference of totals would
  not show them).
The "none" row is the frame alone.

Then the slots as ``Pipeline.render`` drives them (``--pipeline-only``: these rows alone), CL
buffers plugged into iColor, iDepth, oColor, oDepth and all four, one frame a call: "slots ms"
is the call's wall time outside ``Renderer.render`` (the slots' reads, conversions and writes;
a host depth limit, as older code made one, is uploaded inside the frame and not counted),
median of ``--render-repeat``. Run it with another checkout's package on ``PYTHONPATH`` to
compare the two.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyopencl as cl

try:  # an installed gv (or bench/gpu-env.sh's mirror) first; else this checkout
    import gv.runtime  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gv.cl.device import get_context  # noqa: E402
from gv.pipelines.storage import CLBuffer, CLImage, DepthFormat, ExrFile, Frame, GLTexture, HostArray  # noqa: E402
from gv.runtime.camera import orbit  # noqa: E402
from gv.runtime.renderer import Renderer  # noqa: E402
from gv.runtime.settings import RenderSettings  # noqa: E402
from gv.tools.sample import bake_sphere  # noqa: E402

GL_DEPTH = DepthFormat("gl", near=0.1, far=100.0)
RAY = DepthFormat("ray")


def gl_context():
    """(moderngl context, None) or (None, why not)."""
    try:
        import moderngl

        return moderngl.create_standalone_context(backend="egl"), None
    except Exception as exc:  # no moderngl, no EGL, no display driver: say why in the table
        return None, f"{type(exc).__name__}: {str(exc).strip().splitlines()[0][:80] if str(exc).strip() else ''}"


def storages(ctx, w: int, h: int, tmp: Path, gl) -> list[tuple[str, str, object]]:
    """(name, channel, storage or the reason it is missing) for every case of the table."""
    c, mf = ctx.context, cl.mem_flags
    out: list[tuple[str, str, object]] = []
    for dtype in (np.float32, np.uint8):
        for order in ("RGBA", "BGRA"):
            out.append(
                (f"host array {np.dtype(dtype).name} {order}", "color", HostArray(np.zeros((h, w, 4), dtype), order))
            )
    for dtype, size in (("float32", 16), ("uint8", 4)):
        out.append((f"CL buffer {dtype} RGBA", "color", CLBuffer(cl.Buffer(c, mf.READ_WRITE, size * w * h), dtype)))
    for name, ctype in (("float", cl.channel_type.FLOAT), ("unorm8", cl.channel_type.UNORM_INT8)):
        fmt = cl.ImageFormat(cl.channel_order.RGBA, ctype)
        image = cl.create_image(c, mf.READ_WRITE, fmt, shape=(w, h))
        out.append((f"CL image {name} RGBA", "color", CLImage(image)))
    out.append(("EXR file", "color", ExrFile(tmp / "color.exr")))
    if gl is None:
        out += [("GL texture f1 RGBA", "color", None), ("GL texture f4 RGBA", "color", None)]
    else:
        out.append(("GL texture f1 RGBA", "color", GLTexture(gl.texture((w, h), 4, dtype="f1"))))
        out.append(("GL texture f4 RGBA", "color", GLTexture(gl.texture((w, h), 4, dtype="f4"))))
    out.append(("host array float32 (GL depth)", "depth", HostArray(np.zeros((h, w), np.float32), depth=GL_DEPTH)))
    out.append(
        ("CL buffer float32 (GL depth)", "depth", CLBuffer(cl.Buffer(c, mf.READ_WRITE, 4 * w * h), depth=GL_DEPTH))
    )
    out.append(("CL image R float (GL depth)", "depth", CLImage.new_depth(ctx, w, h, depth=GL_DEPTH)))
    out.append(("EXR file (Z)", "depth", ExrFile(tmp / "depth.exr")))
    out.append(("GL depth texture", "depth", GLTexture(gl.depth_texture((w, h)), depth=GL_DEPTH) if gl else None))
    return out


def median_s(fn, repeat: int) -> tuple[float, float]:
    """Median wall time of ``fn()`` over ``repeat`` calls, and the median of what it returns
    (the transfer's own share of a rendered frame, where it times one)."""
    times, parts = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        part = fn()
        times.append(time.perf_counter() - t)
        parts.append(part if part is not None else 0.0)
    return statistics.median(times), statistics.median(parts)


def pipeline_rows(ctx, path: Path, cam, w: int, h: int, settings, repeat: int) -> list[dict]:
    """CL buffers in the slots of a Pipeline: the wall time of a render call outside its frame."""
    from gv.pipelines.io_slots import Slot
    from gv.pipelines.pipeline import Pipeline

    mf = cl.mem_flags
    rows = []
    with Pipeline(path, device=ctx, cache_mb=256, settings=settings) as gv:
        gv.render(cam, w, h)  # converged, then one frame a call
        colour, ray = (cl.Buffer(ctx.context, mf.READ_WRITE, n) for n in (16 * w * h, 4 * w * h))
        rgba_dev, ray_dev = gv.renderer.device_images()
        cl.enqueue_copy(ctx.queue, colour, rgba_dev)
        cl.enqueue_copy(ctx.queue, ray, ray_dev)
        out_colour, out_ray = (cl.Buffer(ctx.context, mf.READ_WRITE, n) for n in (16 * w * h, 4 * w * h))
        inputs = {Slot.I_COLOR: CLBuffer(colour), Slot.I_DEPTH: CLBuffer(ray, depth=RAY)}
        outputs = {Slot.O_COLOR: CLBuffer(out_colour), Slot.O_DEPTH: CLBuffer(out_ray, depth=RAY)}
        configs: dict[str, dict] = {"none": {}}
        configs |= {slot.name: {slot: store} for slot, store in (*inputs.items(), *outputs.items())}
        configs["all four"] = {**inputs, **outputs}
        inside = [0.0]
        frame = gv.renderer.render

        def timed_frame(*a, **k):
            t = time.perf_counter()
            out = frame(*a, **k)
            inside[0] += time.perf_counter() - t
            return out

        gv.renderer.render = timed_frame  # type: ignore[method-assign]
        for name, slots in configs.items():
            for slot in Slot:
                gv.reset_io(slot)
            for slot, store in slots.items():
                gv.set_io(slot, store)
            gv.render(cam, w, h, frames=1)  # builds the conversions
            outside, total = [], []
            for _ in range(repeat):
                inside[0] = 0.0
                t = time.perf_counter()
                gv.render(cam, w, h, frames=1)
                ctx.queue.finish()
                total.append(time.perf_counter() - t)
                outside.append(total[-1] - inside[0])
            row = {"case": f"pipeline {name}", "storage": "CL buffer", "channel": name, "direction": "pipeline"}
            row |= {"size": f"{w}x{h}", "slots_s": statistics.median(outside)}
            row["with_render_s"] = statistics.median(total)
            rows.append(row)
            print(f"  pipeline {name}: slots {1e3 * row['slots_s']:.3f} ms", flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--quick", action="store_true", help="a small frame and few repeats (a smoke run)")
    ap.add_argument("--size", type=int, default=512, help="frame side in pixels")
    ap.add_argument("--repeat", type=int, default=20, help="timed repeats of a transfer alone (median)")
    ap.add_argument("--render-repeat", type=int, default=5, help="timed repeats with rendering (median)")
    ap.add_argument("--depth", type=int, default=4, help="octree depth of the sample sphere")
    ap.add_argument("--pipeline-only", action="store_true", help="only the slots as Pipeline.render drives them")
    args = ap.parse_args(argv)
    if args.quick:
        args.size, args.repeat, args.render_repeat = 64, 5, 2
    ctx = get_context(args.device)
    q = ctx.queue
    w = h = args.size
    tmp = Path(tempfile.mkdtemp(prefix="gv-bench-io-"))
    gl, gl_why = gl_context()
    try:
        path = bake_sphere(tmp / "sphere.gvo", depth=args.depth)
        settings = RenderSettings(density_scale=20.0, light=(0.5, 0.8, 0.3))
        cam = orbit(4.0, 30.0, 25.0)
        _, fwd, _, _ = cam.basis(w, h)
        _, dirs = cam.rays(w, h)
        factor = (1.0 / np.abs(dirs @ fwd)).astype(np.float32)  # ‖v_e‖/|v_e3| for unit rays
        mf = cl.mem_flags
        frame = Frame(ctx, w, h, cl.Buffer(ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=factor))
        rows = pipeline_rows(ctx, path, cam, w, h, settings, args.render_repeat)
        with Renderer(ctx, path, cache_mb=256) as r:
            storages_alone = () if args.pipeline_only else storages(ctx, w, h, tmp, gl)
            r.render_until_converged(cam, w, h, settings, download=False)
            rgba_dev, ray_dev = r.device_images()
            # the frame's side: colour and eye depth of a real frame, and buffers to read into
            colour = frame.buffer("color")
            eye = frame.buffer("depth")
            cl.enqueue_copy(q, colour, rgba_dev)
            CLBuffer(ray_dev, depth=RAY).read(frame, "depth", eye)
            into = {"color": frame.buffer("color"), "depth": frame.buffer("depth")}
            limit = frame.buffer("depth")  # eye depth turned back into the renderer's ray distance
            q.finish()

            def render_only() -> None:
                r.render(cam, w, h, settings, download=False)

            render_s, _ = median_s(render_only, args.render_repeat)
            rows.append(
                {"case": "none (render only)", "storage": "none", "channel": "", "direction": "",
                 "size": f"{w}x{h}", "seconds": render_s, "with_render_s": render_s, "fps": 1 / render_s}
            )  # fmt: skip
            for name, channel, store in storages_alone:
                src = colour if channel == "color" else eye
                for direction in ("read", "write"):
                    row = {"case": f"{name} {channel} {direction}", "storage": name, "channel": channel,
                           "direction": direction, "size": f"{w}x{h}"}  # fmt: skip
                    if store is None or isinstance(store, str):
                        row["skipped"] = store or f"no OpenGL context ({gl_why})"
                        rows.append(row)
                        continue
                    store.write(frame, channel, src)  # gives readable storages content (files exist)
                    q.finish()
                    if direction == "write":

                        def alone(store=store, channel=channel, src=src) -> None:
                            store.write(frame, channel, src)
                            q.finish()

                        def with_render(store=store, channel=channel) -> float:
                            r.render(cam, w, h, settings, download=False)
                            t = time.perf_counter()
                            if channel == "color":
                                store.write(frame, channel, rgba_dev)
                            else:
                                CLBuffer(ray_dev, depth=RAY).read(frame, "depth", eye)
                                store.write(frame, channel, eye)
                            q.finish()
                            return time.perf_counter() - t

                    else:

                        def alone(store=store, channel=channel) -> None:
                            store.read(frame, channel, into[channel])
                            q.finish()

                        def with_render(store=store, channel=channel) -> float:
                            t = time.perf_counter()
                            store.read(frame, channel, into[channel])
                            if channel == "depth":
                                CLBuffer(limit, depth=RAY).write(frame, "depth", into["depth"])
                            q.finish()
                            transfer = time.perf_counter() - t
                            if channel == "color":
                                r.render(cam, w, h, settings, download=False, color_in=into["color"])
                            else:
                                r.render(cam, w, h, settings, download=False, depth_limit=limit)
                            return transfer

                    alone()  # first call builds the conversion program
                    row["seconds"], _ = median_s(alone, args.repeat)
                    row["fps"] = 1.0 / row["seconds"]
                    row["with_render_s"], row["in_frame_transfer_s"] = median_s(with_render, args.render_repeat)
                    rows.append(row)
                    print(f"  {row['case']}: {1e3 * row['seconds']:.3f} ms", flush=True)
        print(f"\ndevice: {ctx.info.label}\nframe {w}x{h}, sample sphere depth {args.depth}")
        print(f"median of {args.repeat} (alone), {args.render_repeat} (with rendering)\n")
        print(f"{'storage':<32}{'channel':<8}{'dir':<7}{'alone ms':>10}{'+render ms':>12}{'in frame':>10}")
        for row in rows:
            head = f"{row['storage']:<32}{row['channel']:<8}{row['direction']:<7}"
            if row["direction"] == "pipeline":
                print(f"{row['storage'] + ' ' + row['channel']:<47}{1e3 * row['with_render_s']:12.3f}"
                      f"{1e3 * row['slots_s']:10.3f}  (slots, outside the frame)")  # fmt: skip
            elif "skipped" in row:
                print(f"{head}  skipped: {row['skipped']}")
            elif row["storage"] == "none":
                print(f"{head}{'':>10}{1e3 * row['with_render_s']:12.3f}")
            else:
                print(
                    f"{head}{1e3 * row['seconds']:10.3f}{1e3 * row['with_render_s']:12.3f}"
                    f"{1e3 * row['in_frame_transfer_s']:10.3f}"
                )
        if args.json:
            doc = {"bench": "io_slots", "device": ctx.info.label, "gl": gl_why or "EGL", "rows": rows}
            Path(args.json).write_text(json.dumps(doc, indent=1))
    finally:
        if gl is not None:
            gl.release()
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
