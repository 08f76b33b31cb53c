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

import dataclasses
import math
import os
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
    """The line of TOML ``text`` that sets the last component of dotted ``key`` (first match),
    or that opens its table; None if none does. tomllib keeps no positions: this is what lets
    errors point at a line."""
    leaf = key.split(".")[-1].split("[")[0].strip("'")
    for number, line in enumerate(text.splitlines(), start=1):
        code = line.split("#", 1)[0].strip()
        if code.startswith((f"{leaf} ", f"{leaf}=")) or f" {leaf} =" in code or code in (f"[{leaf}]", f"[[{leaf}]]"):
            return number
    return None


def load_toml(cls: type[T], path: str | os.PathLike[str], section: str | None = None) -> T:
    """Read ``path`` (optionally one top-level table of it) into ``cls``."""
    path = Path(path)
    data, _ = read_toml(path)
    if section is not None:
        if not isinstance(data.get(section), dict):
            raise GvInputError(f"{path}: no [{section}] table")
        data = data[section]
    return from_dict(cls, data, source=str(path), prefix=f"{section}." if section else "")


def from_dict(cls: type[T], data: dict[str, Any], source: str = "<dict>", prefix: str = "") -> T:
    """Build ``cls`` from ``data``; errors name ``source`` and the dotted key."""
    if not isinstance(data, dict):
        raise GvInputError(f"{source}: {prefix.rstrip('.') or 'parameters'} must be a table")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise GvInputError(f"{source}: unknown key '{prefix}{unknown[0]}' (known: {', '.join(sorted(fields))})")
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
