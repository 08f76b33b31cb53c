"""Baking tools: sources (procedural noise, meshes, OpenVDB grids) to .gvo brick octrees."""
