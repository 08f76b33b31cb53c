"""OpenCL device selection: the one place that decides which device gv runs on.

Rules, in order:
1. an explicit spec (``--device`` on the command line, ``device=`` in the API);
2. the ``GV_DEVICE`` environment variable;
3. PoCL's CPU device ("Portable Computing Language"), the default everywhere, so results
   do not depend on whichever GPU driver happens to be installed; of several PoCLs (the
   pyopencl wheel's and the system's), the newest: its LLVM knows more CPUs (the wheel's
   PoCL 3.0 has LLVM 14, which cannot compile for AMD Zen 5);
4. if PoCL is absent, the first device of the first platform.

A spec is ``pocl``, ``cpu``, ``gpu``, ``nvidia`` (or any other case-insensitive substring of
"platform name / device name"), or ``P:D`` with platform and device indices. The first
device it matches is chosen, except that of several PoCLs the newest is, as in rule 3.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from functools import cache

import pyopencl as cl

from gv.errors import GvDeviceError

ENV_VAR = "GV_DEVICE"
POCL_PLATFORM = "Portable Computing Language"

INSTALL_HINT = (
    "install PoCL (`pip install pocl-binary-distribution`, which `make test` does) "
    "or a vendor OpenCL driver with its ICD file in /etc/OpenCL/vendors"
)
# what a PoCL whose LLVM does not know the host CPU says when it compiles
UNKNOWN_CPU_HINT = (
    "this PoCL's LLVM does not know this CPU: install a newer PoCL (Debian's pocl-opencl-icd, "
    "which `make setup` installs) or pick another device"
)


@dataclass(frozen=True)
class DeviceInfo:
    platform_index: int
    device_index: int
    platform: str
    name: str
    kind: str  # "cpu", "gpu" or "other"

    @property
    def label(self) -> str:
        return f"{self.platform_index}:{self.device_index} {self.platform} / {self.name} ({self.kind})"


def _kind(device: cl.Device) -> str:
    if device.type & cl.device_type.GPU:
        return "gpu"
    if device.type & cl.device_type.CPU:
        return "cpu"
    return "other"


def _platforms() -> list[cl.Platform]:
    try:
        return list(cl.get_platforms())
    except cl.Error:  # ocl-icd raises PLATFORM_NOT_FOUND_KHR when no ICD is installed
        return []


def _pocl_version(device: cl.Device) -> tuple[int, int]:
    """(3, 1) for a platform version "OpenCL 3.0 PoCL 3.1+debian ..."; (0, 0) if none is named."""
    found = re.search(r"PoCL (\d+)\.(\d+)", device.platform.version)
    return (int(found[1]), int(found[2])) if found else (0, 0)


def list_devices() -> list[tuple[DeviceInfo, cl.Device]]:
    """Every OpenCL device visible to this process, with its P:D index."""
    found = []
    for p_index, platform in enumerate(_platforms()):
        try:
            devices = platform.get_devices()
        except cl.Error:
            continue
        for d_index, device in enumerate(devices):
            info = DeviceInfo(p_index, d_index, platform.name.strip(), device.name.strip(), _kind(device))
            found.append((info, device))
    return found


def _matches(spec: str, info: DeviceInfo) -> bool:
    spec = spec.strip().lower()
    if spec in ("cpu", "gpu"):
        return info.kind == spec
    if spec == "pocl":
        return info.platform == POCL_PLATFORM
    if ":" in spec and spec.replace(":", "").isdigit():
        p, d = spec.split(":", 1)
        return (int(p), int(d)) == (info.platform_index, info.device_index)
    return spec in f"{info.platform} / {info.name}".lower()


def choose_device(spec: str | None = None) -> tuple[DeviceInfo, cl.Device]:
    """Apply the selection rules above and return the chosen device."""
    devices = list_devices()
    if not devices:
        raise GvDeviceError(f"no OpenCL platform found: {INSTALL_HINT}")
    if spec is None or spec.strip() == "":
        spec = os.environ.get(ENV_VAR) or None
    if spec is None:
        matching = [(i, d) for i, d in devices if i.platform == POCL_PLATFORM and i.kind == "cpu"] or devices[:1]
    else:
        matching = [(info, device) for info, device in devices if _matches(spec, info)]
        if not matching:
            available = "; ".join(info.label for info, _ in devices)
            raise GvDeviceError(f"no OpenCL device matches {spec!r}; available: {available}")
    first = matching[0][0]
    if first.platform != POCL_PLATFORM:
        return matching[0]
    # of several PoCLs that match (the default, "pocl", "cpu"), the first of the newest
    pocls = [(i, d) for i, d in matching if i.platform == POCL_PLATFORM and i.kind == first.kind]
    return max(pocls, key=lambda found: _pocl_version(found[1]))


@dataclass(frozen=True, eq=False)
class GvContext:
    """A context and an in-order profiling queue on one device."""

    info: DeviceInfo
    device: cl.Device
    context: cl.Context
    queue: cl.CommandQueue

    @property
    def supports_images(self) -> bool:
        return bool(self.device.image_support)


@cache
def _context_for(platform_index: int, device_index: int) -> GvContext:
    for info, device in list_devices():
        if (info.platform_index, info.device_index) == (platform_index, device_index):
            context = cl.Context([device])
            queue = cl.CommandQueue(context, properties=cl.command_queue_properties.PROFILING_ENABLE)
            return GvContext(info, device, context, queue)
    raise GvDeviceError(f"OpenCL device {platform_index}:{device_index} disappeared")


def get_context(spec: str | None = None) -> GvContext:
    """The shared context of the device ``spec`` selects (one per device per process)."""
    info, _ = choose_device(spec)
    return _context_for(info.platform_index, info.device_index)
