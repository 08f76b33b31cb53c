"""Parameter files: TOML (or a dict with the same schema) -> frozen dataclasses.

One schema per object, the dataclass itself: a table per nested dataclass field, a value
per other field, defaults where a key is absent. Refused, with the file and the dotted key
named: unknown keys, values of the wrong type, NaN, missing keys without a default, and
whatever the dataclass's own ``__post_init__`` refuses (its GvInputError gets the file
name prepended). Supported field types: bool, int, float (ints accepted), str, nested
dataclasses, ``X | None`` and tuples (``tuple[float, ...]`` or fixed ``tuple[A, B]``),
which TOML writes as arrays.
"""

from __future__ import annotations

import bisect
import dataclasses
import functools
import math
import os
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from gv.errors import GvInputError

T = TypeVar("T")


def read_toml(path: str | os.PathLike[str], what: str = "parameter file") -> tuple[dict[str, Any], str]:
    """(parsed table, text) of a TOML file; a missing or malformed file is a GvInputError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
        return tomllib.loads(text), text
    except FileNotFoundError:
        raise GvInputError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise GvInputError(f"{path}: is a directory, not a {what}") from None
    except UnicodeDecodeError as exc:
        raise GvInputError(f"{path}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise GvInputError(f"{path}: not valid TOML: {exc}") from None


def line_of(text: str, key: str) -> int | None:
    """The line of TOML ``text`` that sets ``key``, a full path as errors write it
    (``volume[0].instance[1].shading``, ``camera.position[2]``), or that opens its table; None
    where the text does not set it (a default, a value from elsewhere). tomllib keeps no
    positions: this is what lets errors point at a line."""
    path = tuple(int(i) if i else k for k, i in re.findall(r"([^.\[\]]+)|\[(\d+)\]", key))
    return _key_lines(text).get(path)


def error_keys(message: str, source: str) -> list[str]:
    """The keys a ``from_dict`` error about ``source`` may be about, most specific first: the
    quoted key (``'camera.fov' must be a number``), or, for what a table's ``__post_init__``
    refused (``mesh[1]: primitive 'blob' is not one of ...``), the field its first word names,
    then the table itself; for a top-level field (``amplitude must be finite``), that field."""
    rest = message.removeprefix(f"{source}: ")
    table = re.match(r"([\w-]+(?:\[\d+\])*(?:\.[\w-]+(?:\[\d+\])*)*): (?:([A-Za-z][\w-]*))?", rest)
    if table:
        word = table.group(2)
        return ([f"{table.group(1)}.{word.replace('-', '_')}"] if word else []) + [table.group(1)]
    quoted = re.search(r"'([\w-]+(?:\[\d+\])*(?:\.[\w-]+(?:\[\d+\])*)*)'", rest)
    if quoted:
        return [quoted.group(1)]
    # a top-level field that the root's __post_init__ refused: "amplitude must be finite"
    bare = re.match(r"([A-Za-z][\w-]*) must\b", rest)
    return [bare.group(1).replace("-", "_")] if bare else []


_Path = tuple[str | int, ...]


@functools.lru_cache(maxsize=8)
def _key_lines(text: str) -> dict[_Path, int]:
    """Every key path of TOML ``text`` -> the line that first sets (or opens) it."""
    return _KeyScan(text).lines


class _KeyScan:
    """A scan of TOML text already accepted by tomllib (so it checks nothing): it tracks the
    current table, the element counters of arrays of tables, dotted keys, inline tables and
    arrays, and skips strings (whose text may look like keys) and comments."""

    def __init__(self, text: str) -> None:
        self.s, self.i = text, 0
        self.lines: dict[_Path, int] = {}
        self._newlines = [m.start() for m in re.finditer("\n", text)]
        counts: dict[_Path, int] = {}  # [[x]] elements seen so far, per resolved path
        table: _Path = ()
        while self._blank(newlines=True) < len(text):
            if text.startswith("[[", self.i):
                self.i += 2
                keys = self._key()
                here = (*self._resolve(keys[:-1], counts), keys[-1])
                counts[here] = counts.get(here, 0) + 1
                table = (*here, counts[here] - 1)
                self._open(table)
            elif text[self.i] == "[":
                self.i += 1
                table = self._resolve(self._key(), counts)
                self._open(table)
            else:
                self._pair(table)
            self._skip_line()

    def _line(self) -> int:
        return bisect.bisect_left(self._newlines, self.i) + 1

    def _mark(self, path: _Path) -> None:
        self.lines.setdefault(path, self._line())

    def _open(self, path: _Path, first: int = 1) -> None:
        for n in range(first, len(path) + 1):
            self._mark(path[:n])

    def _resolve(self, keys: list[str], counts: dict[_Path, int]) -> _Path:
        # a header under an array of tables extends its latest element
        path: _Path = ()
        for k in keys:
            path = (*path, k)
            if path in counts:
                path = (*path, counts[path] - 1)
        return path

    def _blank(self, newlines: bool) -> int:
        s = self.s
        while self.i < len(s):
            c = s[self.i]
            if c == "#":
                while self.i < len(s) and s[self.i] != "\n":
                    self.i += 1
            elif c in " \t\r" or (newlines and c == "\n"):
                self.i += 1
            else:
                break
        return self.i

    def _skip_line(self) -> None:
        while self.i < len(self.s) and self.s[self.i] != "\n":
            self.i += 1

    def _key(self) -> list[str]:
        keys = []
        while True:
            self._blank(newlines=False)
            start = self.i
            if self.s[self.i] in "\"'":
                self._string()
                keys.append(tomllib.loads(f"k = {self.s[start : self.i]}")["k"])
            else:
                while self.i < len(self.s) and (self.s[self.i].isalnum() or self.s[self.i] in "_-"):
                    self.i += 1
                keys.append(self.s[start : self.i])
            self._blank(newlines=False)
            if self.i >= len(self.s) or self.s[self.i] != ".":
                return keys
            self.i += 1

    def _pair(self, table: _Path) -> None:
        keys = self._key()
        self._open((*table, *keys), len(table) + 1)  # dotted keys open their tables too
        self.i += 1  # "="
        self._blank(newlines=False)
        self._value((*table, *keys))

    def _value(self, path: _Path) -> None:
        s = self.s
        c = s[self.i]
        if c in "\"'":
            self._string()
        elif c in "[{":
            close, n = ("]" if c == "[" else "}"), 0
            self.i += 1
            while self._blank(newlines=True) < len(s) and s[self.i] != close:
                if s[self.i] == ",":
                    self.i += 1
                elif close == "]":
                    self._mark((*path, n))
                    self._value((*path, n))
                    n += 1
                else:
                    self._pair(path)
            self.i += 1
        else:  # number, boolean, date: up to the next delimiter
            while self.i < len(s) and s[self.i] not in ",]}\n#":
                self.i += 1

    def _string(self) -> None:
        s, q = self.s, self.s[self.i]
        end = q * 3 if s.startswith(q * 3, self.i) else q
        triple = len(end) == 3
        self.i += len(end)
        while self.i < len(s):
            if q == '"' and s[self.i] == "\\":
                self.i += 2
            elif s.startswith(end, self.i):
                self.i += len(end)
                while triple and self.i < len(s) and s[self.i] == q:  # up to two quotes end the content
                    self.i += 1
                return
            else:
                self.i += 1


def error_at(source: str | os.PathLike[str], text: str, key: str, message: str) -> GvInputError:
    """An error about ``key`` of the TOML file ``source`` of ``text``: ``SOURCE:LINE: message``
    where the text sets the key, else ``SOURCE: message``."""
    line = line_of(text, key)
    return GvInputError(f"{source}:{line}: {message}" if line else f"{source}: {message}")


def located(message: str, source: str, text: str) -> str:
    """``message``, a ``from_dict`` error about the TOML file ``source`` of ``text``, as
    ``SOURCE:LINE: ...`` with the line that sets the key it is about; unchanged where the
    text does not set it."""
    if not text or not message.startswith(source + ": "):
        return message
    for key in error_keys(message, source):
        line = line_of(text, key)
        if line is not None:
            return f"{source}:{line}: {message[len(source) + 2 :]}"
    return message


def from_toml(cls: type[T], data: dict[str, Any], text: str, source: str, prefix: str = "") -> T:
    """``from_dict`` of a table read from the TOML ``text`` of file ``source``: errors also
    name the line that sets the key."""
    try:
        return from_dict(cls, data, source=source, prefix=prefix)
    except GvInputError as exc:
        raise GvInputError(located(str(exc), source, text)) from None


def load_toml(cls: type[T], path: str | os.PathLike[str], section: str | None = None) -> T:
    """Read ``path`` (optionally one top-level table of it) into ``cls``."""
    path = Path(path)
    data, text = read_toml(path)
    if section is not None:
        if not isinstance(data.get(section), dict):
            raise GvInputError(f"{path}: no [{section}] table")
        data = data[section]
    return from_toml(cls, data, text, str(path), prefix=f"{section}." if section else "")


def from_dict(cls: type[T], data: dict[str, Any], source: str = "<dict>", prefix: str = "") -> T:
    """Build ``cls`` from ``data``; errors name ``source`` and the dotted key."""
    if not isinstance(data, dict):
        raise GvInputError(f"{source}: {prefix.rstrip('.') or 'parameters'} must be a table")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(data) - set(fields))
    if unknown:
        # repr: a quoted TOML key may hold a newline, which would split the one-line error
        raise GvInputError(f"{source}: unknown key {prefix + unknown[0]!r} (known: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, field in fields.items():
        key = prefix + name
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], source, key)
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise GvInputError(f"{source}: missing key '{key}'")
    try:
        return cls(**kwargs)
    except GvInputError as exc:
        raise GvInputError(f"{source}: {prefix.rstrip('.') + ': ' if prefix else ''}{exc}") from None


def to_dict(obj: Any) -> Any:
    """The inverse of from_dict (tuples become lists, as TOML and JSON write them)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp)


def _convert(tp: Any, value: Any, source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(tp)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _convert(option, value, source, key)
            except GvInputError as exc:
                errors.append(str(exc))
        raise GvInputError(errors[0] if len(errors) == 1 else f"{source}: '{key}' has an unsupported value {value!r}")
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, source, key + ".")  # type: ignore[arg-type]
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise GvInputError(f"{source}: '{key}' must be an array, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, source, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise GvInputError(f"{source}: '{key}' must have {len(args)} elements, got {len(value)}")
        return tuple(_convert(a, v, source, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if tp is bool:
        if not isinstance(value, bool):
            raise GvInputError(f"{source}: '{key}' must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise GvInputError(f"{source}: '{key}' must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise GvInputError(f"{source}: '{key}' must be a number, got {value!r}")
        if math.isnan(value):
            raise GvInputError(f"{source}: '{key}' is NaN")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise GvInputError(f"{source}: '{key}' must be a string, got {value!r}")
        return value
    raise GvInputError(f"{source}: '{key}': unsupported parameter type {_type_name(tp)}")
