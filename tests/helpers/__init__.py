"""Helpers the tests share: scenes, damaged files, frames, fixtures (import from here, not
from another test file)."""
