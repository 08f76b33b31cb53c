"""The exceptions gv raises, and the exit code each one maps to on the command line.

Exit codes (documented in the README):
    0  ok
    1  the job failed (a device error, a failed bake, a failed render)
    2  bad usage or bad input (arguments, parameter files, a corrupt or unsupported .gvo file)
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2


class GvError(Exception):
    """A job failed. Exit code 1."""

    exit_code = EXIT_FAILURE


class GvInputError(GvError):
    """Bad input: a parameter, an argument, a file. Exit code 2."""

    exit_code = EXIT_BAD_INPUT


class GvDeviceError(GvError):
    """No usable OpenCL device, or a device that cannot run what was asked. Exit code 1."""


class GvoFormatError(GvInputError):
    """A .gvo file that is truncated, corrupt or unsupported.

    The message always names the file, the field and the byte offset of that field, so a
    user can look at the bytes with a hex dump.
    """

    def __init__(self, path: str, field: str, offset: int, message: str) -> None:
        self.path = str(path)
        self.field = field
        self.offset = int(offset)
        self.detail = message
        super().__init__(f"{self.path}: {field} at offset {self.offset}: {message}")
