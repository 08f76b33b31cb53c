"""CSG recipes: a TOML file naming solids and how they combine.

    result = "part"                  # the solid to bake

    [solids.part]
    op = "difference"                # first solid minus all the others
    of = ["block", "hole"]

    [solids.block]
    op = "cube"
    size = [2.0, 2.0, 1.0]

    [solids.hole]
    op = "cylinder"
    radius = 0.4
    height = 3.0
    rotate = [90.0, 0.0, 0.0]

| op | keys (defaults) |
|---|---|
| ``sphere`` | ``radius`` (1), ``segments`` (64) |
| ``cube`` | ``size`` (1: a number or [x, y, z]), ``center`` (true) |
| ``cylinder`` | ``height`` (1), ``radius`` (0.5), ``radius_top`` (= radius), ``segments`` (64), ``center`` (true) |
| ``mesh`` | ``path`` (required; relative to the recipe's folder), repaired as ``gv-bake mesh`` does |
| ``union``, ``difference``, ``intersection`` | ``of``: names of at least two solids |

Every solid also takes ``translate`` ([x, y, z]), ``rotate`` ([x, y, z] degrees, about the
global x, then y, then z axis) and ``scale`` (a number or [x, y, z]), applied in that
order: scale, rotate, translate, and ``color`` ([r, g, b], linear, in [0, 1]): the colour of
the surface the solid contributes to the result (a boolean's colour paints all of its own
result); uncoloured surface takes ``gv-bake csg --color``. Each solid's table is read by ``gv.params`` with the
dataclass of its op, so the rules are those of every gv parameter file: unknown keys,
wrong types and bad values are errors naming the file, the line and the dotted key; so
are unknown or cyclic references.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from gv.errors import GvInputError
from gv.params import error_at, from_dict, line_of

Vec3 = tuple[float, float, float]


def _positive(what: str, *values: float) -> None:
    if not all(math.isfinite(v) and v > 0 for v in values):
        raise GvInputError(f"{what} must be finite and > 0, got {values if len(values) > 1 else values[0]}")


@dataclass(frozen=True)
class Solid:
    op: str
    translate: Vec3 = (0.0, 0.0, 0.0)
    rotate: Vec3 = (0.0, 0.0, 0.0)
    scale: float | Vec3 = 1.0
    color: Vec3 | None = None  # linear RGB of the surface this solid contributes (a boolean's: all of it)

    def __post_init__(self) -> None:
        if self.color is not None and not all(math.isfinite(c) and 0.0 <= c <= 1.0 for c in self.color):
            raise GvInputError(f"color components must be in [0, 1], got {list(self.color)}")
        if not all(math.isfinite(v) for v in (*self.translate, *self.rotate)):
            raise GvInputError("translate and rotate must be finite")
        _positive("scale", *self.scale3)

    @property
    def scale3(self) -> Vec3:
        s = self.scale
        return (s, s, s) if isinstance(s, float) else s

    @property
    def refs(self) -> tuple[str, ...]:
        return ()


@dataclass(frozen=True)
class Sphere(Solid):
    radius: float = 1.0
    segments: int = 64

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive("radius", self.radius)
        if not 3 <= self.segments <= 4096:
            raise GvInputError(f"segments must be in 3..4096, got {self.segments}")


@dataclass(frozen=True)
class Cube(Solid):
    size: float | Vec3 = 1.0
    center: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive("size", *self.size3)

    @property
    def size3(self) -> Vec3:
        s = self.size
        return (s, s, s) if isinstance(s, float) else s


@dataclass(frozen=True)
class Cylinder(Solid):
    height: float = 1.0
    radius: float = 0.5
    radius_top: float | None = None
    segments: int = 64
    center: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive("height and radius", self.height, self.radius)
        if self.radius_top is not None and not (math.isfinite(self.radius_top) and self.radius_top >= 0):
            raise GvInputError(f"radius_top must be finite and >= 0, got {self.radius_top}")
        if not 3 <= self.segments <= 4096:
            raise GvInputError(f"segments must be in 3..4096, got {self.segments}")


@dataclass(frozen=True)
class MeshSolid(Solid):
    path: str = ""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.path:
            raise GvInputError('op "mesh" needs path = "FILE"')


@dataclass(frozen=True)
class Boolean(Solid):
    of: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.of) < 2:
            raise GvInputError(f"of must list at least two solid names, got {list(self.of)}")

    @property
    def refs(self) -> tuple[str, ...]:
        return self.of


OPS: dict[str, type[Solid]] = {
    "sphere": Sphere,
    "cube": Cube,
    "cylinder": Cylinder,
    "mesh": MeshSolid,
    "union": Boolean,
    "difference": Boolean,
    "intersection": Boolean,
}
TOP_KEYS = ("result", "solids")


@dataclass(frozen=True)
class Recipe:
    path: Path
    result: str
    solids: dict[str, Solid]


def _solid(path: Path, text: str, name: str, table: object) -> Solid:
    where = f"solids.{name}"
    if not isinstance(table, dict):
        raise error_at(path, text, where, f"{where} must be a table")
    op = table.get("op")
    if op not in OPS:
        raise error_at(path, text, f"{where}.op", f"{where}.op must be one of {', '.join(OPS)}, got {op!r}")
    try:
        solid = from_dict(OPS[op], table, source=str(path), prefix=f"{where}.")
    except GvInputError as exc:
        key = re.search(r"'(solids\.[^']+?)(\[\d+\])?'", str(exc))
        n = line_of(text, key.group(1) if key else where)
        message = str(exc).removeprefix(f"{path}: ")
        raise GvInputError(f"{path}:{n}: {message}" if n else str(exc)) from None
    if isinstance(solid, MeshSolid):
        # Mesh paths are relative to the recipe, so a recipe folder can move as a whole.
        solid = dataclasses.replace(solid, path=str((path.parent / solid.path).resolve()))
    return solid


def load_recipe(path: str | os.PathLike[str]) -> Recipe:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise GvInputError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GvInputError(f"{p}: cannot read the recipe ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise GvInputError(f"{p}: not valid TOML: {exc}") from None
    for key in data:
        if key not in TOP_KEYS:
            raise error_at(p, text, key, f"unknown key '{key}' (known: {', '.join(TOP_KEYS)})")
    table = data.get("solids")
    if not isinstance(table, dict) or not table:
        raise GvInputError(f"{p}: no [solids.NAME] tables")
    result = data.get("result")
    if not isinstance(result, str):
        raise error_at(p, text, "result", "missing key 'result' (result = \"NAME\", the solid to bake)")
    solids = {name: _solid(p, text, name, t) for name, t in table.items()}
    if result not in solids:
        raise error_at(p, text, "result", f"result {result!r} is not one of the solids ({', '.join(solids)})")
    for name, s in solids.items():
        for ref in s.refs:
            if ref not in solids:
                raise error_at(p, text, f"solids.{name}.of", f"solids.{name}.of names {ref!r}, which is not defined")
    _check_acyclic(p, text, solids, result)
    return Recipe(p, result, solids)


def _check_acyclic(path: Path, text: str, solids: dict[str, Solid], root: str) -> None:
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(name: str, trail: list[str]) -> None:
        if state.get(name) == 1:
            raise error_at(path, text, f"solids.{name}", f"solids refer to themselves: {' -> '.join([*trail, name])}")
        if state.get(name) == 2:
            return
        state[name] = 1
        for ref in solids[name].refs:
            visit(ref, [*trail, name])
        state[name] = 2

    visit(root, [])
