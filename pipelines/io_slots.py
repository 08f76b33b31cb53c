"""I/O slots (seed §6): where the renderer reads colour and depth from and writes them to.

Each channel (colour, depth) has three slots: input (iColor, iDepth), output (oColor,
oDepth), and input-and-output (ioColor, ioDepth). A storage (a host array, an OpenCL buffer
or image, an EXR file, an OpenGL texture: gv.pipelines.storage) is plugged into a slot.
All collisions between slots are settled here, once, by :meth:`SlotTable.reset`, exactly as
the seed's ``resetIO`` (Fig. 21):

- resetting an input slot (iColor) unplugs it, and a storage plugged as ioColor stays as
  output only (oColor);
- resetting an output slot (oColor) unplugs it, and an ioColor storage stays as input only;
- resetting an io slot unplugs the io storage and any input or output of that channel.

Plugging a storage into a slot resets the slot first. A new storage kind implements only
``plug(slot)`` and ``unplug(slot)`` (plus its data transfers); it never deals with the
other slots.
"""

from __future__ import annotations

import enum
from typing import Protocol


class Slot(enum.Enum):
    """Where a storage is plugged (``Pipeline.set_io(slot, storage)``): a channel, colour or
    depth, and whether the renderer reads it, writes it, or both.

    ``I_COLOR``: the colour behind the volume; ``I_DEPTH``: the depth that stops the rays;
    ``O_COLOR`` / ``O_DEPTH``: the composited colour and the depth, written after each render;
    ``IO_COLOR`` / ``IO_DEPTH``: read, then overwritten with the result. The value is
    ``(channel, is_input, is_output)``.
    """

    I_COLOR = ("color", True, False)
    O_COLOR = ("color", False, True)
    IO_COLOR = ("color", True, True)
    I_DEPTH = ("depth", True, False)
    O_DEPTH = ("depth", False, True)
    IO_DEPTH = ("depth", True, True)

    @property
    def channel(self) -> str:
        return self.value[0]

    @property
    def is_input(self) -> bool:
        return self.value[1]

    @property
    def is_output(self) -> bool:
        return self.value[2]

    @property
    def is_io(self) -> bool:
        return self.is_input and self.is_output

    @property
    def is_input_only(self) -> bool:
        return self.is_input and not self.is_output

    @property
    def is_output_only(self) -> bool:
        return self.is_output and not self.is_input

    def input(self) -> Slot:
        return Slot.I_COLOR if self.channel == "color" else Slot.I_DEPTH

    def output(self) -> Slot:
        return Slot.O_COLOR if self.channel == "color" else Slot.O_DEPTH

    def io(self) -> Slot:
        return Slot.IO_COLOR if self.channel == "color" else Slot.IO_DEPTH


class Pluggable(Protocol):
    def plug(self, slot: Slot) -> None: ...

    def unplug(self, slot: Slot) -> None: ...


class SlotTable:
    """Which storage sits in which slot. The only place that resolves slot collisions."""

    def __init__(self) -> None:
        self._plugged: dict[Slot, Pluggable] = {}

    def __getitem__(self, slot: Slot) -> Pluggable | None:
        return self._plugged.get(slot)

    def items(self) -> list[tuple[Slot, Pluggable]]:
        return list(self._plugged.items())

    def set(self, slot: Slot, storage: Pluggable) -> None:
        self.reset(slot)
        storage.plug(slot)
        self._plugged[slot] = storage

    def _unplug(self, slot: Slot) -> None:
        storage = self._plugged.pop(slot, None)
        if storage is not None:
            storage.unplug(slot)

    def _replug(self, source: Slot, target: Slot) -> None:
        storage = self._plugged.pop(source, None)
        if storage is not None:
            storage.unplug(source)
            storage.plug(target)
            self._plugged[target] = storage

    def reset(self, slot: Slot) -> None:
        """The seed's resetIO."""
        self._unplug(slot)
        if slot.is_input_only:
            self._replug(slot.io(), slot.output())
        elif slot.is_output_only:
            self._replug(slot.io(), slot.input())
        else:
            self._unplug(slot.input())
            self._unplug(slot.output())

    def reset_all(self) -> None:
        for slot in Slot:
            if slot in self._plugged:
                self.reset(slot)

    def source(self, channel: str) -> Pluggable | None:
        """The storage the renderer reads ``channel`` from (its input or io slot), if any."""
        for slot in (Slot.I_COLOR, Slot.IO_COLOR) if channel == "color" else (Slot.I_DEPTH, Slot.IO_DEPTH):
            if slot in self._plugged:
                return self._plugged[slot]
        return None

    def target(self, channel: str) -> Pluggable | None:
        """The storage the renderer writes ``channel`` to (its output or io slot), if any."""
        for slot in (Slot.O_COLOR, Slot.IO_COLOR) if channel == "color" else (Slot.O_DEPTH, Slot.IO_DEPTH):
            if slot in self._plugged:
                return self._plugged[slot]
        return None
