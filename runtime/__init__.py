"""Runtime: device cache, ray-guided producer and cone-tracing renderer (``gv-render``).

Modules, one job each:

- ``camera``: pinhole / orthographic cameras, per-pixel rays and cone footprint.
- ``settings``: ``RenderSettings``, every speed-for-accuracy knob, with its table.
- ``structs``: host twins of the device structs (``kernels/cache_types.h``, ``render_types.h``).
- ``cache``: node table, brick pool (3D images or a buffer), slot timestamps, LRU replacement.
- ``producer``: reads requested bricks from the mapped file, checksums verified.
- ``compact``: device stream compaction of the request flags (``kernels/render_compact.cl``).
- ``renderer``: ``Renderer.render`` / ``render_until_converged``, ``FrameResult``, ``FrameStats``.
- ``subsample``: adaptive subsampling, one ray in N x N pixels first and fill passes
  (``kernels/render_fill.cl``) that trace only where neighbours disagree.
- ``image_io``: EXR (R, G, B, A, Z) and PNG output through OpenImageIO.
- ``cli``: the ``gv-render`` command.

Choices and conventions:

- The whole node table is resident on the device (32 bytes a node); only bricks stream.
- A frame samples what is resident. A missing brick is requested (flag per node, compacted on
  the device after the frame) and the sample falls back to the deepest resident ancestor's
  brick, else the node's mean value, so every frame is a whole image that refines.
- Requests are served coarse levels first (ascending node id, the file being breadth-first),
  into free slots, then least-recently-used ones; a slot sampled in the frame just drawn is
  never evicted, so an undersized pool settles at a coarser image instead of thrashing.
- A brick that fails its checksum is logged once and drawn as missing for good.
- Colour is premultiplied linear RGBA; alpha is 1 − transmittance, not renormalised after
  early termination (at ``opacity_cutoff`` 0.995 it is within 0.005 of the full value).
- Depth is the ray distance in model units (Embree's t) where the opacity first reaches
  ``depth_threshold``, +inf where it never does. Other conventions come with compositing.
- Image size limit: 1..16384 pixels a side and 2^26 pixels in all.
- Hardware filtering (``filter="hw"``) uses the device's 3D-image trilinear filter: exact on
  PoCL, 8-bit weights on NVIDIA (see docs/ENV notes); ``filter="sw"`` filters in the kernel
  with float weights and needs no image support; ``filter="auto"`` (the default) is hw on
  GPUs and sw on CPUs, the quicker on each.
"""
