"""Outputs that are either complete or untouched.

``check_output_path`` refuses, before any work, an output that could not be written;
``atomic_output`` gives a temporary path beside the target, renamed over it only once the
caller's block has finished writing it, so a failure at any point leaves the target as it
was and no temporary file behind. In nested blocks every target is replaced only once the
innermost block has finished: a failure while writing leaves all of them unchanged.
A process killed while writing leaves its temporary file: the next write of the same target
removes those older than STALE_TEMP_SECONDS (``remove_stale_temps``).
``refuse_inputs_as_outputs`` and ``check_inside`` refuse, before any work, an output that
would replace an input of the same run or land outside the folder it is allowed to write.
"""

from __future__ import annotations

import os
import re
import stat
import tempfile
import time
from collections.abc import Iterable, Iterator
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


STALE_TEMP_SECONDS = 3600.0  # a live writer appends far more often than this
_TEMP_RANDOM = "[a-z0-9_]{8}"  # what tempfile.mkstemp puts between prefix and suffix


def temp_name_pattern(target: Path) -> re.Pattern[str]:
    """The names of the temporary files gv writes beside ``target``: ``.NAME.XXXXXXXX.tmp``
    (gv/format/writer.py) or ``.NAME.XXXXXXXX`` + the target's suffix (``atomic_output``)."""
    suffixes = {".tmp", target.suffix} - {""}
    ends = "|".join(re.escape(s) for s in sorted(suffixes))
    return re.compile(rf"\.{re.escape(target.name)}\.{_TEMP_RANDOM}(?:{ends})")


def remove_stale_temps(path: str | os.PathLike[str], max_age: float = STALE_TEMP_SECONDS) -> list[Path]:
    """Remove the temporary files that writes of ``path`` left when killed: only regular files
    named as gv names them for this target, untouched for ``max_age`` seconds. Returns them."""
    target = Path(path)
    pattern = temp_name_pattern(target)
    removed: list[Path] = []
    now = time.time()
    try:
        entries = list(os.scandir(target.parent if str(target.parent) else "."))
    except OSError:
        return removed
    for entry in entries:
        if not pattern.fullmatch(entry.name):
            continue
        try:
            st = entry.stat(follow_symlinks=False)
            if stat.S_ISREG(st.st_mode) and now - st.st_mtime > max_age:
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            continue  # gone already, or not ours to remove
    return removed


def check_path_text(text: str, what: str) -> str:
    """``text`` if it can name a file, else a GvInputError naming ``what``: a file (a scene, a
    manifest) may spell any string, but no system takes a NUL byte in a name, and control
    characters (a newline) would break the one-line messages that name it."""
    if not text or any(ord(c) < 0x20 or ord(c) == 0x7F for c in text):
        raise GvInputError(f"{what}: {text!r} is not a file name (empty, or a control character in it)")
    return text


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two paths name one file: the same resolved path, or (both existing) one inode."""
    pa, pb = Path(a), Path(b)
    try:
        return pa.resolve() == pb.resolve() or os.path.samefile(pa, pb)
    except (OSError, ValueError):  # a name no file can have (NUL), or one not there
        return False


def refuse_inputs_as_outputs(
    outputs: Iterable[tuple[str, str | os.PathLike[str] | None]], inputs: Iterable[str | os.PathLike[str] | None]
) -> None:
    """A GvInputError if an output (``(what, path)`` pairs) is an input of the same run, or two
    outputs are one file: to call before any work, so that no input is lost. None (an
    optional output or input not given) is skipped."""
    outs = [(what, out) for what, out in outputs if out is not None]
    ins = [Path(p) for p in inputs if p is not None]
    for i, (what, out) in enumerate(outs):
        for source in ins:
            if same_file(out, source):
                raise GvInputError(f"{what}: {out} is an input of this run; it would be overwritten")
        for other, earlier in outs[:i]:
            if same_file(out, earlier):
                raise GvInputError(f"{what}: {out} is also {other}; give each output its own path")


def check_inside(path: str | os.PathLike[str], root: str | os.PathLike[str], what: str, hint: str = "") -> Path:
    """``path`` if it resolves inside the folder ``root``, else a GvInputError naming ``what``."""
    resolved, folder = Path(path).resolve(), Path(root).resolve()
    if not resolved.is_relative_to(folder):
        raise GvInputError(f"{what}: {path} is outside {folder}{hint}")
    return Path(path)


@contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary file beside ``path`` to write, renamed over ``path`` when the block ends
    without an error and removed when it does not. It keeps the target's extension, which
    OpenImageIO and matplotlib read to pick the file format."""
    target = Path(path)
    folder = target.parent
    if not folder.is_dir():
        raise GvInputError(f"output folder {folder} does not exist")
    remove_stale_temps(target)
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
