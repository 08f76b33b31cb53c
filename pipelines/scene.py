"""Scene files for ``gv-render scene.toml``: camera, triangle meshes, voxel objects with their
instances and shading, light, outputs and knobs, in TOML or a dict with the same schema.

    [camera]
    position = [0.0, 1.0, 4.0]
    target = [0.0, 0.0, 0.0]
    fov = 40.0

    [render]
    width = 512
    height = 512
    preset = "fast"             # optional: a named preset's filter and settings, those given here win

    [settings]                  # gv.runtime.settings.RenderSettings: every knob by name
    density_scale = 30.0
    light = [0.3, 1.0, 0.5]

    [[mesh]]                    # triangles, rendered by Embree
    primitive = "cube"          # or file = "bunny.obj"
    size = [4.0, 0.1, 4.0]
    color = [0.6, 0.6, 0.6]
    transform = { translate = [0.0, -1.0, 0.0] }

    [[volume]]                  # a baked .gvo, drawn once per instance
    file = "torus.gvo"
    [[volume.instance]]
    transform = { translate = [-1.0, 0.0, 0.0], rotate = [90.0, 0.0, 0.0], scale = 0.5 }
    color = [1.0, 0.5, 0.2]

    [output]
    image = "out/scene.exr"     # R,G,B,A,Z
    png = "out/scene.png"
    depth = "ray"               # Z convention: ray, eye, exr, gl, reversed

Relative paths are relative to the scene file. Unknown keys and wrong types are errors that
name the file, the key and its line; ``-D key=value`` (``gv-render scene.toml -D
render.width=256``) overrides one entry, the value read as TOML (a bare word is a string).
The ``gl`` and ``reversed`` depths need 0 < ``render.near`` < ``render.far`` (far may be ``inf``
for reversed), checked when the file is read, before anything is rendered.
Transforms are rotation (degrees about x, then y, then z) · uniform scale · translation: a
non-uniform scale cannot be written.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gv.atomic import check_path_text
from gv.errors import GvInputError
from gv.params import error_keys, from_dict, line_of, read_toml
from gv.runtime.depth import CONVENTIONS, check_near_far
from gv.runtime.presets import PRESETS
from gv.runtime.settings import FILTERS, RenderSettings

Vec3 = tuple[float, float, float]
PRIMITIVES = ("cube", "sphere", "cylinder")
SHADING = ("emissive", "lit")


def check_colour(rgb: tuple[float, ...]) -> None:
    """Colours multiply light: finite and not negative (an infinite one fills an image with Inf)."""
    if not all(math.isfinite(c) and c >= 0 for c in rgb):
        raise GvInputError(f"color must be finite and >= 0, not {list(rgb)}")


@dataclass(frozen=True)
class Transform:
    translate: Vec3 = (0.0, 0.0, 0.0)
    rotate: Vec3 = (0.0, 0.0, 0.0)  # degrees about x, then y, then z
    scale: float | Vec3 = 1.0  # uniform: a number, or three equal numbers

    def __post_init__(self) -> None:
        if isinstance(self.scale, tuple):
            if len(set(self.scale)) != 1:
                raise GvInputError(
                    f"non-uniform scale {list(self.scale)} is not supported: volumes keep a normalised "
                    "model-space ray direction and one scale factor (give one number)"
                )
            object.__setattr__(self, "scale", float(self.scale[0]))
        scale = float(self.scale)  # type: ignore[arg-type]
        if not all(math.isfinite(v) for v in (*self.translate, *self.rotate, scale)):
            raise GvInputError("transform values must be finite")
        if scale <= 0:
            raise GvInputError(f"transform scale must be > 0, not {scale}")

    def matrix(self) -> np.ndarray:
        """The 4×4 model matrix T·R·S (column vectors)."""
        rx, ry, rz = (math.radians(a) for a in self.rotate)
        cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
        r_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
        r_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        r_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        m = np.eye(4)
        m[:3, :3] = r_z @ r_y @ r_x * float(self.scale)  # type: ignore[arg-type]
        m[:3, 3] = self.translate
        return m


@dataclass(frozen=True)
class CameraSpec:
    position: Vec3 = (0.0, 0.0, 4.0)
    target: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 40.0
    ortho_height: float | None = None


@dataclass(frozen=True)
class MeshSpec:
    file: str | None = None
    primitive: str | None = None
    size: tuple[float, ...] = (1.0,)  # cube: edge or (x, y, z); sphere: radius; cylinder: (radius, height)
    color: Vec3 = (0.8, 0.8, 0.8)
    transform: Transform = field(default_factory=Transform)

    def __post_init__(self) -> None:
        if (self.file is None) == (self.primitive is None):
            raise GvInputError("a mesh needs exactly one of 'file' or 'primitive'")
        if self.file is not None:
            check_path_text(self.file, "file")
        if self.primitive is not None and self.primitive not in PRIMITIVES:
            raise GvInputError(f"primitive {self.primitive!r} is not one of {', '.join(PRIMITIVES)}")
        if not all(math.isfinite(s) and s > 0 for s in self.size):
            raise GvInputError(f"size must be positive, not {self.size}")
        check_colour(self.color)


@dataclass(frozen=True)
class InstanceSpec:
    transform: Transform = field(default_factory=Transform)
    color: Vec3 | None = None  # multiplies the volume's colour channel
    shading: str = "emissive"
    opacity: float = 1.0  # multiplies the extinction

    def __post_init__(self) -> None:
        if self.shading not in SHADING:
            raise GvInputError(f"shading {self.shading!r} is not one of {', '.join(SHADING)}")
        if not (math.isfinite(self.opacity) and self.opacity >= 0):
            raise GvInputError(f"opacity must be finite and >= 0, not {self.opacity}")
        if self.color is not None:
            check_colour(self.color)


@dataclass(frozen=True)
class VolumeSpec:
    file: str
    instance: tuple[InstanceSpec, ...] = (InstanceSpec(),)

    def __post_init__(self) -> None:
        check_path_text(self.file, "file")


@dataclass(frozen=True)
class RenderSpec:
    width: int = 512
    height: int = 512
    frames: int | None = None  # None: until converged (at most max_frames)
    max_frames: int = 100
    filter: str = "auto"  # images on GPUs, software on CPUs (runtime/cache.py resolve_filter)
    cache_mb: float = 256.0
    near: float = 0.01  # planes for the gl / reversed depth conventions
    far: float = 1000.0
    allow_bad_bricks: bool = False  # write the image even if bricks fail to read (drawn as missing)
    preset: str | None = None  # a named preset (gv.runtime.presets): its filter and [settings]; keys given win

    def __post_init__(self) -> None:
        from gv.runtime.renderer import check_image_size  # with the renderer's limits

        check_image_size(self.width, self.height)
        if not (math.isfinite(self.cache_mb) and self.cache_mb > 0):
            raise GvInputError(f"cache_mb must be finite and > 0, not {self.cache_mb}")
        if self.filter not in FILTERS:
            raise GvInputError(f"filter must be one of {', '.join(FILTERS)}, not {self.filter!r}")
        if self.frames is not None and self.frames < 1:
            raise GvInputError(f"frames must be >= 1, not {self.frames}")
        if self.max_frames < 1:
            raise GvInputError(f"max_frames must be >= 1, not {self.max_frames}")


@dataclass(frozen=True)
class OutputSpec:
    image: str = "out/scene.exr"
    png: str | None = None
    depth: str = "ray"

    def __post_init__(self) -> None:
        check_path_text(self.image, "image")
        if self.png is not None:
            check_path_text(self.png, "png")
        if self.depth not in CONVENTIONS:
            raise GvInputError(f"depth convention {self.depth!r} is not one of {', '.join(CONVENTIONS)}")


@dataclass(frozen=True)
class Scene:
    camera: CameraSpec = field(default_factory=CameraSpec)
    render: RenderSpec = field(default_factory=RenderSpec)
    settings: RenderSettings = field(default_factory=RenderSettings)
    mesh: tuple[MeshSpec, ...] = ()
    volume: tuple[VolumeSpec, ...] = ()
    output: OutputSpec = field(default_factory=OutputSpec)

    def __post_init__(self) -> None:
        # the planes are first used when the depth is written, after every volume is rendered:
        # refuse them here so a bad scene fails at once and leaves the outputs as they were
        convention, near, far = self.output.depth, self.render.near, self.render.far
        if convention not in ("gl", "reversed"):
            return  # the other conventions do not use the planes
        try:
            check_near_far(near, far, convention)
        except GvInputError as exc:
            key = "render.far" if math.isfinite(near) and near > 0 else "render.near"
            raise GvInputError(f"'{key}': {exc} (output.depth = {convention!r} needs 0 < near < far)") from None


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string


def apply_override(data: dict, assignment: str) -> None:
    """``key.sub=value`` → data["key"]["sub"] = value (array elements: ``mesh.0.color=...``)."""
    if "=" not in assignment:
        raise GvInputError(f"-D {assignment!r}: expected key=value")
    key, value = assignment.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise GvInputError(f"-D {assignment!r}: empty key")
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise GvInputError(f"-D {key}: no element {part} in {'.'.join(parts[:i])}")
            node = node[int(part)]
        else:
            node = node.setdefault(part, {})
        if not isinstance(node, (dict, list)):
            raise GvInputError(f"-D {key}: {'.'.join(parts[: i + 1])} is not a table")
    if isinstance(node, list):
        raise GvInputError(f"-D {key}: give an element index")
    node[parts[-1]] = _parse_value(value.strip())


def load_scene(source: str | os.PathLike[str] | dict, overrides: list[str] | None = None) -> tuple[Scene, Path]:
    """(Scene, folder that relative paths are relative to) from a TOML file or a dict."""
    if isinstance(source, dict):
        data, text, name, base = dict(source), "", "<dict>", Path.cwd()
    else:
        path = Path(source)
        data, text = read_toml(path, "scene file")
        name, base = str(path), path.parent
    for assignment in overrides or []:
        apply_override(data, assignment)
    try:
        return from_dict(Scene, with_preset(data, name), source=name), base
    except GvInputError as exc:
        raise GvInputError(_located(str(exc), name, text, overrides or [])) from None


def with_preset(data: dict, source: str) -> dict:
    """``data`` with its ``render.preset``'s filter and settings where the scene gives none."""
    render = data.get("render")
    name = render.get("preset") if isinstance(render, dict) else None
    if name is None or not isinstance(render, dict):
        return data
    if not isinstance(name, str) or name not in PRESETS:
        raise GvInputError(f"{source}: 'render.preset' {name!r} is not one of {', '.join(PRESETS)}")
    chosen = PRESETS[name]
    settings = data.get("settings", {})
    if not isinstance(settings, dict):
        return data  # from_dict names the bad table
    return {**data, "render": {**chosen.pool, **render}, "settings": {**chosen.knobs, **settings}}


def _located(message: str, name: str, text: str, overrides: list[str]) -> str:
    """``message`` with where its key was set: ``-D KEY`` for a value given on the command line,
    else ``FILE:LINE`` where the file sets it; unchanged where neither can be told."""
    if not message.startswith(name + ": "):
        return message
    rest = message[len(name) + 2 :]
    # the last -D of a key wins; -D writes array elements as mesh.1.color, errors as mesh[1].color
    typed_keys = [a.split("=", 1)[0].strip() for a in reversed(overrides)]
    given = [(k, re.sub(r"\.(\d+)(?=\.|$)", r"[\1]", k)) for k in typed_keys]

    def inside(key: str, table: str) -> bool:
        return key == table or key.startswith((table + ".", table + "["))

    for key in error_keys(message, name):
        typed = next((t for t, path in given if inside(key, path)), None)
        if typed is not None:
            return f"-D {typed}: {rest}"
        line = line_of(text, key) if text else None
        if line is not None:
            return f"{name}:{line}: {rest}"
        # a table that only a -D made (-D foo.bar=1: unknown key 'foo')
        typed = next((t for t, path in given if inside(path, key)), None)
        if typed is not None:
            return f"-D {typed}: {rest}"
    return message
