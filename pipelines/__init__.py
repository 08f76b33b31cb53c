"""User-facing layer: pipeline objects and scene files."""
