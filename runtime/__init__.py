"""Runtime: device cache, ray-guided producer and cone-tracing renderer (``gv-render``).

Modules, one job each:

- ``camera``: pinhole / orthographic cameras, per-pixel rays and cone footprint.
- ``settings``: ``RenderSettings``, every speed-for-accuracy knob, with its table.
- ``structs``: host twins of the device structs (``kernels/cache_types.h``, ``render_types.h``).
- ``cache``: node table, brick pool (3D images or a buffer), slot timestamps, uploads.
- ``replacement``: which slot holds which brick, the order requests are served and slots given up.
- ``producer``: reads requested bricks from the mapped file, checksums verified.
- ``compact``: device stream compaction of the request counts (``kernels/render_compact.cl``).
- ``renderer``: ``Renderer.render`` / ``render_until_converged``, ``FrameResult``, ``FrameStats``.
- ``subsample``: adaptive subsampling, one ray in N x N pixels first and fill passes
  (``kernels/render_fill.cl``) that trace only where neighbours disagree.
- ``image_io``: EXR (R, G, B, A, Z) and PNG output through OpenImageIO.
- ``cli``: the ``gv-render`` command.

Choices and conventions:

- The whole node table is resident on the device (32 bytes a node); only bricks stream.
- Levels 0 and 1 are uploaded before the first frame. A frame samples what is resident: a
  sample whose brick is missing falls back to the deepest resident ancestor's brick (else the
  node's mean value) and requests every missing brick of its path (a count per node, compacted
  on the device after the frame), so every frame is a whole image that refines.
- Requests are served coarse to fine (by level, then by the samples that asked), into free
  slots, then least-recently-used ones (deepest first among equals); a slot sampled in the
  frame just drawn, or whose children are resident, is never evicted, so an undersized pool
  settles at the finest image it holds instead of thrashing (runtime/replacement.py).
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
