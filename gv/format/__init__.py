"""The .gvo brick-octree file: layout, writer, reader, in-memory builder."""
