"""The device side of the cache: node table, brick pool, slot timestamps and LRU replacement.

What lives on the device:
- the whole node table as compact ``gv_rnode`` records (32 bytes per node), each with the
  pool slot of its brick or NONE. Node tiles are not streamed: at 32 bytes a node, ten
  million nodes take 320 MB, and files of that size are beyond what one object needs;
- the brick pool, ``capacity`` slots of S³ voxels: either two 3D images (density R and colour
  RGBA in the channels' own storage formats, so the hardware filters trilinearly and the
  1-voxel borders make that seamless) or, with ``filter="sw"``, one byte buffer of raw bricks
  the kernel filters itself (exact weights; no image support needed);
- per slot, the zero-block mask of its brick (runtime/zero_blocks.py), computed on the host
  from the brick's density as it is staged (where rays use them: CPUs by default);
- one timestamp per slot (the last frame that sampled it) and one request count per node.

Replacement (runtime/replacement.py): before the first frame, the coarsest whole levels that
fit in ``PRELOAD_SHARE`` of the pool (at most ``PRELOAD_BRICKS``; the coarsest level always)
are uploaded, so that frame already draws the whole object. After a frame, the requested nodes
(compacted on the device with their counts) are served coarse to fine into free slots, then
into the least recently used ones that no resident brick falls back to. A slot sampled in the
frame just drawn is never evicted, so a pool smaller than one frame's working set settles
(requests stay unmet, uploads and evictions stop) at the finest image it can hold.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict

import numpy as np
import pyopencl as cl

from gv.cl.device import GvContext
from gv.cl.programs import build, build_source
from gv.cl.timing import KernelTimer
from gv.errors import GvInputError
from gv.format.layout import BRICK, NONE, TERMINAL
from gv.format.reader import GvoFile
from gv.runtime.empty_runs import octant_runs, pack_runs
from gv.runtime.producer import Producer
from gv.runtime.replacement import Replacement, coarse_levels, parents_of, smallest_pool
from gv.runtime.settings import FILTERS
from gv.runtime.structs import RNODE_DTYPE, SLOT_BAD
from gv.runtime.zero_blocks import zero_block_masks

TYPE_CODES = {"u8": 1, "s8": 2, "f16": 3, "f32": 4}
_IMAGE_TYPES = {
    "u8": cl.channel_type.UNORM_INT8,
    "s8": cl.channel_type.SNORM_INT8,
    "f16": cl.channel_type.HALF_FLOAT,
    "f32": cl.channel_type.FLOAT,
}
UPLOAD_BATCH_BYTES = 16 << 20  # staging buffer: one host-to-device copy per batch
PRELOAD_SHARE = 1 / 8  # of the pool, for the coarse levels uploaded before the first frame
# at most: levels 0 and 1 of a full tree, a whole image at once; a distant view's frames then
# ask for no finer level than they need, and read nothing more
PRELOAD_BRICKS = 9


_PROBE = """
__constant sampler_t gv_probe_s = CLK_NORMALIZED_COORDS_FALSE | CLK_ADDRESS_CLAMP_TO_EDGE | CLK_FILTER_LINEAR;
__kernel void probe(__read_only image3d_t im, __global float *out)
{
    out[0] = read_imagef(im, gv_probe_s, (float4)(1.0f, 0.5f, 0.5f, 0.0f)).x;
}
"""
_filter_ok: dict[tuple[int, int], bool] = {}


def image_filters_correctly(ctx: GvContext, channel_type: int) -> bool:
    """Whether a 1-channel 3D image of this type filters right (PoCL 6 returns garbage for R HALF_FLOAT)."""
    key = (id(ctx.context), int(channel_type))
    if key not in _filter_ok:
        dtypes: dict[int, type[np.generic]] = {
            cl.channel_type.HALF_FLOAT: np.float16,
            cl.channel_type.FLOAT: np.float32,
        }
        dtype = dtypes.get(int(channel_type), np.uint8)
        host = np.zeros((1, 1, 2), dtype=dtype)
        host[0, 0, 1] = 1
        fmt = cl.ImageFormat(cl.channel_order.R, channel_type)
        mf = cl.mem_flags
        image = cl.create_image(ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, fmt, shape=(2, 1, 1), hostbuf=host)
        out = np.zeros(1, dtype=np.float32)
        buf = cl.Buffer(ctx.context, mf.WRITE_ONLY, 4)
        prog = build_source(ctx, _PROBE, "image-filter-probe")
        cl.Kernel(prog, "probe")(ctx.queue, (1,), None, image, buf)
        cl.enqueue_copy(ctx.queue, out, buf)
        scale = 1.0 if dtype != np.uint8 else 1 / 255
        _filter_ok[key] = abs(float(out[0]) - 0.5 * scale) < 1e-3
    return _filter_ok[key]


def resolve_filter(ctx: GvContext, filter: str) -> str:
    """The brick filter a pool uses: "auto" is the 3D-image filter on GPUs and the software one
    on CPUs, the quicker of the two on each (1920x1080 torus on an H200: 1.39 ms with images,
    1.89 ms without; on PoCL images are 29-53 % slower, docs/GUIDE.md, and filter alike)."""
    if filter not in FILTERS:
        raise GvInputError(f"filter {filter!r} is not one of {FILTERS}")
    if filter != "auto":
        return filter
    return "hw" if ctx.info.kind == "gpu" and ctx.supports_images else "sw"


# Records kept for node tables seen before (a sweep or a scene opens one file many times),
# the least recently used dropped first: at 32 bytes a node, 64 MiB holds two million nodes.
RECORDS_KEPT_BYTES = 64 << 20
_records_by_table: OrderedDict[tuple, np.ndarray] = OrderedDict()


def node_records(gvo: GvoFile, runs: bool = True) -> np.ndarray:
    """The file's node table as gv_rnode records, every slot NONE; empty and terminal nodes with
    their runs (runtime/empty_runs.py), or none when ``runs`` is off.

    The empty runs take most of a renderer's set-up (0.1 s for a depth-6 torus on two CPU
    cores), so the records of recent node tables are kept (up to ``RECORDS_KEPT_BYTES``),
    keyed by a hash of the table and the layout; each caller gets its own copy (its slots
    change)."""
    nodes = np.ascontiguousarray(gvo.nodes)
    sl = gvo.layout.component_slices()
    key = (
        hashlib.blake2b(nodes.data, digest_size=16).digest(),
        str(nodes.dtype),
        tuple(sorted((name, s.start, s.stop) for name, s in sl.items())),
        runs,
    )
    kept = _records_by_table.pop(key, None)
    if kept is None:
        kept = _records_of(nodes, sl, runs)
    if kept.nbytes <= RECORDS_KEPT_BYTES:
        _records_by_table[key] = kept  # the most recent last
        while sum(r.nbytes for r in _records_by_table.values()) > RECORDS_KEPT_BYTES:
            _records_by_table.popitem(last=False)
    return kept.copy()


def _records_of(nodes: np.ndarray, sl: dict[str, slice], runs: bool) -> np.ndarray:
    out = np.zeros(len(nodes), dtype=RNODE_DTYPE)
    out["density"] = nodes["value"][:, sl["density"].start]
    if "color" in sl and sl["color"].stop - sl["color"].start == 4:
        out["color"] = nodes["value"][:, sl["color"]]
    else:
        out["color"] = 1.0
    kinds = nodes["kind"].astype(np.uint32)
    out["kind_level"] = kinds | (nodes["level"].astype(np.uint32) << 8)
    out["child"] = nodes["child"]
    out["slot"] = NONE
    # an empty node holds nothing whatever its record says (the format makes it zero; a
    # damaged file that the reader's range checks let through must not change that)
    empty = (kinds != BRICK) & (kinds != TERMINAL)
    out["density"][empty] = 0.0
    out["color"][empty] = 0.0
    # the child field of an empty or terminal node holds its runs (0: crossed one node at a time)
    terminal = kinds == TERMINAL
    leaf = empty | terminal
    if runs:
        # terminal nodes of one value, bit for bit, share a class
        value = np.ascontiguousarray(np.concatenate([out["color"], out["density"][:, None]], axis=1)[terminal])
        value_class = np.zeros(len(nodes), dtype=np.int64)
        value_class[terminal] = np.unique(value.view(np.dtype((np.void, 20))), return_inverse=True)[1].reshape(-1)
        runs_of = octant_runs(kinds, nodes["child"], value_class=value_class)
        out["child"][leaf] = pack_runs(runs_of[leaf])
    else:
        out["child"][leaf] = 0
    return out


UPLOADS = ("auto", "scatter", "copy")


class BrickCache:
    def __init__(
        self,
        ctx: GvContext,
        gvo: GvoFile,
        timer: KernelTimer,
        *,
        cache_mb: float | None = 256.0,
        cache_bricks: int | None = None,
        filter: str = "auto",
        upload: str = "auto",
        zero_blocks: bool | None = None,
        empty_runs: bool = True,
    ) -> None:
        """``empty_runs``: rays cross the empty cube ahead of an empty node in one step, and the
        cube of one value ahead of a terminal node (runtime/empty_runs.py); off, one node at a
        time (the same image up to where steps start, more steps).

        ``zero_blocks``: rays jump across the zero blocks of bricks (runtime/zero_blocks.py);
        None: on CPUs only. On an H100 the test costs more than the samples it saves (the
        torus at 1920x1080, step 2: 5.25 ms without, 6.71 ms with; a warp's rays jump and
        sample by turns), on PoCL it saves them (the sweep's views at step 2: 138.7 ms
        without, 108.4 ms with; docs/GUIDE.md).

        ``upload``: "scatter" places each batch of bricks into its slots with one kernel
        launch (image pools need cl_khr_3d_image_writes), "copy" with one copy command per
        brick and channel, "auto" scatters buffer pools everywhere and image pools on GPUs
        only: PoCL writes images texel by texel in software, 2.7x slower than its copies
        (bench/bench_upload.py), while its buffer scatter is 1.4x faster."""
        filter = resolve_filter(ctx, filter)
        if upload not in UPLOADS:
            raise GvInputError(f"upload {upload!r} is not one of {UPLOADS}")
        if filter == "hw" and not ctx.supports_images:
            raise GvInputError(f"{ctx.info.name} has no image support: use filter 'sw'")
        layout = gvo.layout
        names = [c.name for c in layout.channels]
        if "density" not in names:
            raise GvInputError(f"{gvo.path}: no 'density' channel (channels: {names})")
        self.ctx, self.gvo, self.timer, self.filter = ctx, gvo, timer, filter
        self.zero_blocks = ctx.info.kind == "cpu" if zero_blocks is None else bool(zero_blocks)
        self.side = layout.side
        self.density = layout.channel("density")
        self.color = layout.channel("color") if "color" in names and layout.channel("color").components == 4 else None
        offsets, start = {}, 0
        for c in layout.channels:
            offsets[c.name] = start
            start += layout.channel_bytes(c)
        self.density_offset = offsets["density"]
        self.color_offset = offsets.get("color", 0)
        self.raw_size = layout.raw_size
        # Image pools hold density as stored, unless the device filters that type wrongly:
        # then as float, converted when staged.
        self.density_image_type = _IMAGE_TYPES[self.density.type]
        if filter == "hw" and not image_filters_correctly(ctx, self.density_image_type):
            self.density_image_type = cl.channel_type.FLOAT
        self.convert_density = filter == "hw" and self.density_image_type != _IMAGE_TYPES[self.density.type]
        self.staged_size = self.raw_size
        if self.convert_density:
            texels = self.side**3
            self.staged_size = texels * 4 + self.raw_size - layout.channel_bytes(self.density)
            self.color_offset += texels * (4 - self.density.ctype.dtype.itemsize)
        self.stride = -(-self.staged_size // 16) * 16
        has_brick = gvo.nodes["brick"] != NONE
        self.brick_levels = np.where(has_brick, gvo.nodes["level"].astype(np.int64), -1)
        self.capacity = self._capacity(cache_mb, cache_bricks)
        self.n_nodes = len(gvo.nodes)
        mf = cl.mem_flags
        context = ctx.context
        self.host_nodes = node_records(gvo, empty_runs)
        self.nodes = cl.Buffer(context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=self.host_nodes)
        zeros = np.zeros(self.n_nodes, np.uint32)  # per node, the samples that asked for its brick
        self.requests = cl.Buffer(context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=zeros)
        zeros = np.zeros(self.capacity, np.uint32)
        self.slot_time = cl.Buffer(context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=zeros)
        zeros = np.zeros((self.capacity, 2), np.uint32)
        self.zero_masks = cl.Buffer(context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=zeros)
        levels = gvo.nodes["level"].astype(np.int64)
        self.replacement = Replacement(self.capacity, levels, parents_of(gvo.nodes))
        self.slot_owner = self.replacement.slot_owner  # node held by each slot
        self.resident = self.replacement.resident  # node -> slot
        self.preloaded = False
        image_writes = "cl_khr_3d_image_writes" in ctx.device.extensions
        if upload == "auto":
            self.scatter = filter == "sw" or (image_writes and ctx.info.kind == "gpu")
        else:
            self.scatter = upload == "scatter" and (filter == "sw" or image_writes)
        self._make_pool()
        self._batch = max(1, min(self.capacity, UPLOAD_BATCH_BYTES // self.stride))
        # Staging in pinned (page-locked) host memory: NVIDIA's copies from pageable memory
        # run at a fraction of the bus speed. Mapped once, written in place per batch.
        n_staging = self._batch * self.stride
        self._pinned = cl.Buffer(context, mf.READ_ONLY | mf.ALLOC_HOST_PTR, n_staging)
        mapped, _ = cl.enqueue_map_buffer(
            ctx.queue, self._pinned, cl.map_flags.WRITE, 0, (n_staging,), np.dtype(np.uint8)
        )
        self._staging_host = mapped
        self._staging_host[:] = 0
        self._staging = cl.Buffer(context, mf.READ_ONLY, n_staging)
        program = build(ctx, "cache.cl")  # the node table's kernels, nothing of the tracer
        self.set_slots_kernel = cl.Kernel(program, "set_slots")
        self.set_zero_masks_kernel = cl.Kernel(program, "set_zero_masks")
        if self.scatter or self.zero_blocks:  # one batch's slots, read by both kernels
            self._slot_ids = cl.Buffer(context, mf.READ_ONLY, 4 * self._batch)
        if self.zero_blocks:
            self._mask_values = cl.Buffer(context, mf.READ_ONLY, 8 * self._batch)
        if self.scatter:
            name = "scatter_buffer" if filter == "sw" else "scatter_images"
            self.scatter_kernel = cl.Kernel(build(ctx, "upload.cl", self.upload_defines()), name)

    # -- sizing -------------------------------------------------------------------------------
    def brick_device_bytes(self) -> int:
        if self.filter == "sw":
            return self.stride
        texels = self.side**3
        dens = 4 if self.convert_density else self.density.ctype.dtype.itemsize
        return texels * (dens + (4 * self.color.ctype.dtype.itemsize if self.color else 0))

    def _capacity(self, cache_mb: float | None, cache_bricks: int | None) -> int:
        if cache_bricks is not None:
            cap = int(cache_bricks)
        elif cache_mb is not None:
            if not (math.isfinite(cache_mb) and cache_mb > 0):
                raise GvInputError(f"cache size {cache_mb} MB must be positive")
            cap = int(cache_mb * (1 << 20) // self.brick_device_bytes())
        else:
            raise GvInputError("give a cache size in MB or in bricks")
        need, level = smallest_pool(self.brick_levels)
        if cap < max(need, 1):
            need = max(need, 1)
            mb = math.ceil(need * self.brick_device_bytes() / (1 << 20) * 1000) / 1000
            given = f"--cache-bricks {cache_bricks}" if cache_bricks is not None else f"--cache-mb {cache_mb:g}"
            coarsest = f"the {need} brick(s) of level {level}, its coarsest" if level >= 0 else "one brick"
            raise GvInputError(
                f"{given} holds {max(cap, 0)} bricks of {self.brick_device_bytes()} bytes; the smallest pool that "
                f"draws {self.gvo.path} holds {coarsest}: --cache-bricks {need} or --cache-mb {mb:g}"
            )
        # never more slots than bricks in the file (one spare avoids a zero-sized pool)
        cap = min(cap, max(1, len(self.gvo.bricks)))
        limit = self.ctx.device.max_mem_alloc_size // self.brick_device_bytes()
        if cap > limit:
            raise GvInputError(f"a cache of {cap} bricks exceeds the device's largest allocation ({limit} bricks)")
        return cap

    def _make_pool(self) -> None:
        c, mf = self.ctx.context, cl.mem_flags
        if self.filter == "sw":
            self.pool = cl.Buffer(c, mf.READ_ONLY, self.capacity * self.stride)
            self.gx = self.gy = self.gz = 0
            return
        dev = self.ctx.device
        per = [int(dev.image3d_max_width) // self.side, int(dev.image3d_max_height) // self.side]
        per.append(int(dev.image3d_max_depth) // self.side)
        g = max(1, math.ceil(self.capacity ** (1 / 3)))
        gx = min(g, per[0], self.capacity)
        gy = min(max(1, math.ceil(self.capacity / gx)), per[1], g)
        gz = math.ceil(self.capacity / (gx * gy))
        if gz > per[2]:
            raise GvInputError(f"a cache of {self.capacity} bricks does not fit in this device's 3D images")
        self.gx, self.gy, self.gz = gx, gy, gz
        shape = (gx * self.side, gy * self.side, gz * self.side)
        fmt_d = cl.ImageFormat(cl.channel_order.R, self.density_image_type)
        # kernels write the pool when uploads are scattered; the renderer only reads it
        access = mf.READ_WRITE if self.scatter else mf.READ_ONLY
        self.density_image = cl.create_image(c, access, fmt_d, shape=shape)
        if self.color is not None:
            fmt_c = cl.ImageFormat(cl.channel_order.RGBA, _IMAGE_TYPES[self.color.type])
            self.color_image = cl.create_image(c, access, fmt_c, shape=shape)
        else:
            self.color_image = self.density_image  # never read (GV_COLOR_TYPE 0)

    def defines(self) -> dict[str, object]:
        d: dict[str, object] = {
            "GV_RES": self.gvo.layout.brick_res,
            "GV_SIDE": self.side,
            "GV_DENSITY_TYPE": TYPE_CODES[self.density.type],
            "GV_COLOR_TYPE": TYPE_CODES[self.color.type] if self.color else 0,
            "GV_PATH_LEVELS": self.gvo.max_depth + 1,  # a ray's node path, levels 0..deepest (render.cl)
        }
        if self.zero_blocks:
            d["GV_ZERO_BLOCKS"] = 1
        if self.filter == "sw":
            d.update(GV_FILTER_SW=1, GV_SLOT_STRIDE=self.stride, GV_COLOR_OFFSET=self.color_offset)
        else:
            d.update(GV_POOL_GX=self.gx, GV_POOL_GY=self.gy)
        # the kernel reads density at offset 0 of a brick: true of every file gv writes
        if self.density_offset != 0:
            raise GvInputError(f"{self.gvo.path}: 'density' must be the first channel")
        return d

    def upload_defines(self) -> dict[str, object]:
        """Defines of kernels/upload.cl for this pool."""
        d: dict[str, object] = {"GV_SIDE": self.side, "GV_STRIDE": self.stride}
        if self.filter == "hw":
            staged = 4 if self.convert_density else TYPE_CODES[self.density.type]
            d.update(GV_IMAGES=1, GV_POOL_GX=self.gx, GV_POOL_GY=self.gy, GV_STAGED_DENSITY_TYPE=staged)
            d.update(GV_COLOR_TYPE=TYPE_CODES[self.color.type] if self.color else 0, GV_COLOR_OFFSET=self.color_offset)
        return d

    def pool_args(self) -> tuple[cl.MemoryObject, ...]:
        return (self.pool,) if self.filter == "sw" else (self.density_image, self.color_image)

    # -- replacement ----------------------------------------------------------------------------
    def slot_times(self) -> np.ndarray:
        """The last frame that sampled each slot (0: never), from the device."""
        times = np.zeros(self.capacity, dtype=np.uint32)
        self.timer.record("read_slot_times", cl.enqueue_copy(self.ctx.queue, times, self.slot_time))
        return times

    def working_set(self, frame: int) -> np.ndarray:
        """The brick nodes sampled in ``frame`` and all their ancestors (those the tree keeps
        for them): the pool a view needs, read after its frames have converged."""
        times = self.slot_times()
        nodes = set(int(n) for n in self.slot_owner[(times == frame) & (self.slot_owner >= 0)])
        parent = self.replacement.parent
        for n in list(nodes):
            p = int(parent[n])
            while p >= 0 and p not in nodes:
                nodes.add(p)
                p = int(parent[p])
        return np.array(sorted(nodes), dtype=np.int64)

    def preload(self, frame: int, producer: Producer) -> tuple[int, int, int]:
        """Upload the coarse levels (once, before the first frame): (uploads, bytes read, bad bricks)."""
        if self.preloaded:
            return 0, 0, 0
        self.preloaded = True
        budget = min(PRELOAD_BRICKS, int(self.capacity * PRELOAD_SHARE))
        nodes = coarse_levels(self.brick_levels, budget)
        nodes = nodes[: self.capacity]
        uploads, _, bytes_read, bad = self._serve(nodes, np.arange(len(nodes)), frame, producer)
        return uploads, bytes_read, bad

    def update(
        self,
        requested: np.ndarray,
        counts: np.ndarray,
        frame: int,
        producer: Producer,
        max_uploads: int | None = None,
        max_upload_bytes: int | None = None,
    ) -> tuple[int, int, int, int]:
        """Serve a frame's requests (node ids and the samples that asked for each), coarse to
        fine, within the per-frame budgets: (uploads, evictions, bytes read, newly bad bricks)."""
        if not len(requested):
            return 0, 0, 0, 0
        order = self.replacement.serve_order(requested, counts)
        want = order[~self.replacement.is_resident[order]]
        if max_uploads is not None:
            want = want[:max_uploads]
        if max_upload_bytes is not None:  # at least one brick a frame, or nothing would refine
            want = want[: max(1, max_upload_bytes // self.raw_size)]
        slots = self.replacement.victims(len(want), frame, self.slot_times(), want)
        return self._serve(want[: len(slots)], slots, frame, producer)

    def _serve(self, want: np.ndarray, slots: np.ndarray, frame: int, producer: Producer) -> tuple[int, int, int, int]:
        batch = producer.read(np.asarray(want, dtype=np.int64))
        # a bad brick takes no slot: the slots go to the bricks read, in order
        slots = np.asarray(slots)[: len(batch.nodes)]
        changed_nodes: list[int] = []
        changed_slots: list[int] = []
        evictions = 0
        for node, slot in zip(batch.nodes, slots, strict=True):
            owner = self.replacement.place(node, int(slot), frame)
            if owner >= 0:
                changed_nodes.append(owner)
                changed_slots.append(NONE)
                evictions += 1
            changed_nodes.append(node)
            changed_slots.append(int(slot))
        for node in batch.bad:
            changed_nodes.append(node)
            changed_slots.append(SLOT_BAD)
        if len(batch.nodes):
            self._upload(batch.raw, slots)
        self._set_slots(changed_nodes, changed_slots)
        return len(batch.nodes), evictions, batch.bytes_read, len(batch.bad)

    # -- transfers --------------------------------------------------------------------------
    def _upload(self, raws: list[bytes], slots: np.ndarray) -> None:
        q, S = self.ctx.queue, self.side
        for start in range(0, len(raws), self._batch):
            chunk = raws[start : start + self._batch]
            for i, raw in enumerate(chunk):
                self._stage(i * self.stride, raw)
            n_bytes = len(chunk) * self.stride
            ev = cl.enqueue_copy(q, self._staging, self._staging_host[:n_bytes], is_blocking=True)
            self.timer.record("upload_bricks", ev)
            batch_slots = slots[start : start + len(chunk)]
            if self.scatter or self.zero_blocks:
                cl.enqueue_copy(q, self._slot_ids, batch_slots.astype(np.uint32), is_blocking=True)
            if self.zero_blocks:
                self._set_zero_masks(chunk)
            if self.scatter:
                self._scatter(len(chunk))
                continue
            for i, slot in enumerate(slots[start : start + len(chunk)]):
                slot = int(slot)
                src = i * self.stride
                if self.filter == "sw":
                    ev = cl.enqueue_copy(
                        q,
                        self.pool,
                        self._staging,
                        byte_count=self.raw_size,
                        src_offset=src,
                        dst_offset=slot * self.stride,
                    )
                    self.timer.record("pool_copy", ev)
                    continue
                origin = (slot % self.gx * S, slot // self.gx % self.gy * S, slot // (self.gx * self.gy) * S)
                # buffer-to-image copies take a source offset (pyopencl's stubs omit it)
                ev = cl.enqueue_copy(  # type: ignore[call-overload]
                    q, self.density_image, self._staging, offset=src, origin=origin, region=(S, S, S)
                )
                self.timer.record("pool_copy", ev)
                if self.color is not None:
                    ev = cl.enqueue_copy(  # type: ignore[call-overload]
                        q,
                        self.color_image,
                        self._staging,
                        offset=src + self.color_offset,
                        origin=origin,
                        region=(S, S, S),
                    )
                    self.timer.record("pool_copy", ev)

    def _scatter(self, n: int) -> None:
        """The n staged bricks into the slots in ``_slot_ids``, one launch: a work item per 16 bytes (buffer pool)
        or per voxel (image pool) along dimension 0, per brick along dimension 1."""
        items = self.stride // 16 if self.filter == "sw" else self.side**3
        size = (-(-items // 64) * 64, n)
        args = (self._staging, self._slot_ids, np.uint32(n), *self.pool_args())
        self.timer.launch("pool_scatter", self.scatter_kernel, size, (64, 1), *args)

    def _set_zero_masks(self, raws: list[bytes]) -> None:
        """The masks of the staged bricks into the slots in ``_slot_ids``."""
        n_dens = self.gvo.layout.channel_bytes(self.density)
        dtype = self.density.ctype.dtype
        dens = self.density.dequantize(np.stack([np.frombuffer(raw, np.uint8, n_dens).view(dtype) for raw in raws]))
        masks = zero_block_masks(dens.reshape(len(raws), self.side, self.side, self.side), self.gvo.layout.brick_res)
        n = len(raws)
        cl.enqueue_copy(self.ctx.queue, self._mask_values, masks, is_blocking=True)
        args = (self.zero_masks, self._slot_ids, self._mask_values, np.uint32(n))
        self.timer.launch("set_zero_masks", self.set_zero_masks_kernel, (-(-n // 64) * 64,), (64,), *args)

    def _stage(self, at: int, raw: bytes) -> None:
        data = np.frombuffer(raw, np.uint8)
        if not self.convert_density:
            self._staging_host[at : at + self.raw_size] = data
            return
        n = self.gvo.layout.channel_bytes(self.density)
        dens = self.density.dequantize(data[:n].view(self.density.ctype.dtype)).astype(np.float32)
        self._staging_host[at : at + dens.nbytes] = dens.view(np.uint8)
        self._staging_host[at + dens.nbytes : at + dens.nbytes + len(data) - n] = data[n:]

    def _set_slots(self, nodes: list[int], slots: list[int]) -> None:
        if not nodes:
            return
        self.host_nodes["slot"][nodes] = slots
        c, mf = self.ctx.context, cl.mem_flags
        ids = cl.Buffer(c, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.asarray(nodes, dtype=np.uint32))
        vals = cl.Buffer(c, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.asarray(slots, dtype=np.uint32))
        n = len(nodes)
        self.timer.launch(
            "set_slots", self.set_slots_kernel, (-(-n // 64) * 64,), (64,), self.nodes, ids, vals, np.uint32(n)
        )
