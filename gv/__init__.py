"""gv: hypertexture baking toolchain and streaming cone-tracing runtime.

Sub-packages: ``gv.format`` (the ``.gvo`` brick-octree file), ``gv.cl`` (OpenCL device
selection, program cache, device structs), ``gv.tools`` (baking), ``gv.runtime`` (device
cache, producer, renderer), ``gv.kernels`` (OpenCL sources), ``gv.pipelines`` (user API).
"""

from gv.version import __version__

__all__ = ["__version__"]
