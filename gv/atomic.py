"""Outputs that are either complete or untouched.

``check_output_path`` refuses, before any work, an output that could not be written;
``atomic_output`` gives a temporary path beside the target, renamed over it only once the
caller's block has finished writing it, so a failure at any point leaves the target as it
was and no temporary file behind. In nested blocks every target is replaced only once the
innermost block has finished: a failure while writing leaves all of them unchanged.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from gv.errors import GvError, GvInputError


def check_output_path(path: str | os.PathLike[str], what: str, *, make_folders: bool = False) -> Path:
    """``path`` as a Path, or a GvInputError naming ``what`` if it cannot be written: its folder
    is missing (with ``make_folders``: its nearest existing ancestor is not a folder), or the
    path is a folder itself."""
    target = Path(path)
    if target.is_dir():
        raise GvInputError(f"{what}: {target} is a folder")
    folder = target.parent
    if make_folders:
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent
    if folder.exists() and not folder.is_dir():
        raise GvInputError(f"{what}: {folder} is not a folder")
    if not folder.is_dir():
        raise GvInputError(f"{what}: output folder {folder} does not exist")
    return target


@contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary file beside ``path`` to write, renamed over ``path`` when the block ends
    without an error and removed when it does not. It keeps the target's extension, which
    OpenImageIO and matplotlib read to pick the file format."""
    target = Path(path)
    folder = target.parent
    if not folder.is_dir():
        raise GvInputError(f"output folder {folder} does not exist")
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=folder)
    except OSError as exc:
        raise GvError(f"cannot write {target}: {exc.strerror or exc}") from None
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        _replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def _replace(tmp: Path, target: Path) -> None:
    try:
        os.chmod(tmp, 0o666 & ~umask())  # mkstemp's 0600 would survive the rename
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())  # the data reaches the disk before the name does
        os.replace(tmp, target)
    except OSError as exc:
        raise GvError(f"cannot write {target}: {exc.strerror or exc}") from None
    fsync_dir(target.parent)


def umask() -> int:
    """The process's umask (read by setting it, then restored)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable: it is only once the directory entry is on disk."""
    try:
        fd = os.open(folder if str(folder) else ".", os.O_RDONLY)
    except OSError:
        return  # folders cannot be opened on every platform; the rename is done anyway
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
