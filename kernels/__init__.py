"""OpenCL C 1.2 sources, shipped as package data (see gv.cl.programs)."""
