"""Channels of a brick and how one brick's voxels become bytes and back.

A brick holds S³ voxels, S = brick_res + 2·border. Its raw bytes are channel-planar in
header order; within a channel voxels are in z, y, x order (x fastest) with the channel's
components interleaved (RGBA together). Values are exchanged as float32 arrays of shape
(S, S, S, components) indexed [z, y, x, c]; normalized integer types map [0, 1] (u8) or
[-1, 1] (s8) with round-to-nearest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gv.errors import GvInputError
from gv.format.layout import (
    CHANNEL_NAME_BYTES,
    CHANNEL_TYPES_BY_NAME,
    MAX_CHANNELS,
    SUPPORTED_BORDER,
    SUPPORTED_BRICK_RES,
    ChannelType,
)


@dataclass(frozen=True)
class Channel:
    name: str
    type: str  # "u8", "s8", "f16", "f32"
    components: int = 1

    def __post_init__(self) -> None:
        if not self.name or not self.name.isascii() or len(self.name) > CHANNEL_NAME_BYTES:
            raise GvInputError(f"channel name {self.name!r} must be 1..{CHANNEL_NAME_BYTES} ASCII characters")
        if self.type not in CHANNEL_TYPES_BY_NAME:
            raise GvInputError(f"channel {self.name}: type {self.type!r} is not one of {sorted(CHANNEL_TYPES_BY_NAME)}")
        if not 1 <= self.components <= 4:
            raise GvInputError(f"channel {self.name}: components must be 1..4, not {self.components}")

    @property
    def ctype(self) -> ChannelType:
        return CHANNEL_TYPES_BY_NAME[self.type]

    def quantize(self, values: np.ndarray) -> np.ndarray:
        """float values → storage values (what the file holds)."""
        t = self.ctype
        v = np.asarray(values, dtype=np.float32)
        if t.name == "u8":
            return np.rint(np.clip(v, 0.0, 1.0) * 255.0).astype(np.uint8)
        if t.name == "s8":
            return np.rint(np.clip(v, -1.0, 1.0) * 127.0).astype(np.int8)
        return v.astype(t.dtype)

    def dequantize(self, stored: np.ndarray) -> np.ndarray:
        """storage values → float32."""
        t = self.ctype
        if t.name == "u8":
            return stored.astype(np.float32) / np.float32(255.0)
        if t.name == "s8":
            return np.maximum(stored.astype(np.float32) / np.float32(127.0), np.float32(-1.0))
        return stored.astype(np.float32)


# Channels gv writes by default: density for the opacity, colour for emission.
DENSITY = Channel("density", "f16", 1)
COLOR = Channel("color", "u8", 4)
NORMAL = Channel("normal", "s8", 3)


@dataclass(frozen=True)
class EncodedBricks:
    """n bricks as stored: their raw bytes, and per component their mean over the interior
    and their min and max over every voxel (border included), as a reader decodes them."""

    raw: np.ndarray  # uint8 (n, raw_size)
    mean: np.ndarray  # float32 (n, components)
    min: np.ndarray
    max: np.ndarray


@dataclass(frozen=True)
class BrickLayout:
    brick_res: int
    border: int
    channels: tuple[Channel, ...]

    def __post_init__(self) -> None:
        if self.brick_res not in SUPPORTED_BRICK_RES:
            raise GvInputError(f"brick resolution {self.brick_res} is not one of {SUPPORTED_BRICK_RES}")
        if self.border not in SUPPORTED_BORDER:
            raise GvInputError(f"brick border {self.border} is not one of {SUPPORTED_BORDER}")
        if not 1 <= len(self.channels) <= MAX_CHANNELS:
            raise GvInputError(f"a file holds 1..{MAX_CHANNELS} channels, not {len(self.channels)}")
        names = [c.name for c in self.channels]
        if len(set(names)) != len(names):
            raise GvInputError(f"channel names must be unique: {names}")

    @property
    def side(self) -> int:
        """Voxels per side of a stored brick, border included."""
        return self.brick_res + 2 * self.border

    @property
    def components(self) -> int:
        return sum(c.components for c in self.channels)

    def channel_bytes(self, channel: Channel) -> int:
        return self.side**3 * channel.components * channel.ctype.dtype.itemsize

    @property
    def raw_size(self) -> int:
        return sum(self.channel_bytes(c) for c in self.channels)

    def channel(self, name: str) -> Channel:
        for c in self.channels:
            if c.name == name:
                return c
        raise KeyError(name)

    def component_slices(self) -> dict[str, slice]:
        """Where each channel's components sit in a node's value/min/max vectors."""
        out, start = {}, 0
        for c in self.channels:
            out[c.name] = slice(start, start + c.components)
            start += c.components
        return out

    def _shape(self, channel: Channel) -> tuple[int, int, int, int]:
        return (self.side, self.side, self.side, channel.components)

    def encode(self, voxels: dict[str, np.ndarray]) -> bytes:
        """Quantize and serialise one brick; ``voxels[name]`` has shape (S,S,S) or (S,S,S,C)."""
        return self.encode_many({k: np.asarray(v)[None] for k, v in voxels.items()}).raw[0].tobytes()

    def encode_many(self, voxels: dict[str, np.ndarray]) -> EncodedBricks:
        """Quantize and serialise n bricks at once; ``voxels[name]`` has shape (n,S,S,S) or
        (n,S,S,S,C). Also gives each brick's (interior mean, min, max) per component for the
        node table, computed on the values as stored, so min/max bound what a reader samples."""
        missing = [c.name for c in self.channels if c.name not in voxels]
        extra = sorted(set(voxels) - {c.name for c in self.channels})
        if missing or extra:
            raise GvInputError(f"brick channels: missing {missing}, unexpected {extra}")
        arrays = [np.asarray(voxels[c.name]) for c in self.channels]
        n = len(arrays[0]) if arrays[0].ndim else 0
        parts, means, mins, maxs = [], [], [], []
        b, r = self.border, self.brick_res
        for c, v in zip(self.channels, arrays, strict=True):
            if v.ndim == 4 and c.components == 1:
                v = v[..., None]
            if v.shape[1:] != self._shape(c) or len(v) != n:
                raise GvInputError(f"brick channel {c.name}: shape {v.shape[1:]}, expected {self._shape(c)}")
            if not np.all(np.isfinite(v)):
                raise GvInputError(f"brick channel {c.name}: non-finite voxel values")
            stored = np.ascontiguousarray(c.quantize(v))
            voxel_count = self.side**3  # explicit shapes: n may be 0
            parts.append(stored.reshape(n, voxel_count * c.components).view(np.uint8))
            # components first: the reductions then run over contiguous voxels (10x quicker)
            q = np.ascontiguousarray(np.moveaxis(c.dequantize(stored), -1, 1))
            interior = q[:, :, b : b + r, b : b + r, b : b + r]
            means.append(interior.sum(axis=(2, 3, 4), dtype=np.float64) / r**3)
            flat = q.reshape(n, c.components, voxel_count)
            mins.append(flat.min(axis=2))
            maxs.append(flat.max(axis=2))
        return EncodedBricks(
            np.concatenate(parts, axis=1),
            np.concatenate(means, axis=1).astype(np.float32),
            np.concatenate(mins, axis=1).astype(np.float32),
            np.concatenate(maxs, axis=1).astype(np.float32),
        )

    def decode(self, raw: bytes | memoryview) -> dict[str, np.ndarray]:
        """Raw brick bytes → {name: float32 (S,S,S,C)}; ``len(raw)`` must be raw_size."""
        out, start = {}, 0
        for c in self.channels:
            n = self.channel_bytes(c)
            stored = np.frombuffer(raw, dtype=c.ctype.dtype, count=n // c.ctype.dtype.itemsize, offset=start)
            out[c.name] = c.dequantize(stored).reshape(self._shape(c))
            start += n
        return out
