"""What a trade-off sweep measures (pipelines/tradeoff.py): the knobs, the scenes, the TOML file.

Configuration (TOML, ``[sweep]`` as SweepConfig below, one ``[scenes.NAME]`` table per scene in
the schema of tools/hypertexture.py, or ``file = "asset.gvo"`` alone for a baked file, relative
to the configuration; without scenes: the torus and nebula scenes of default_scenes):

    [sweep]
    width = 64                    # image size of every view (up to 1024; 4096 with reference_pixels)
    views = [[3.0, 30.0, 35.0]]   # orbit: distance (model units; a file: half-edges), azimuth, elevation
    step_factor = [0.25, 0.5, 1.0, 2.0]
    lod_bias = [0.25, 0.5, 1.0]
    opacity_cutoff = [0.98, 0.999]
    level_filter = ["linear", "nearest"]
    subsample = [1, 4]            # adaptive subsampling's strides (1: every pixel traced)
    subsample_tolerance = [0.1]
    subsample_depth_tolerance = [0.05]
    subsample_passes = ["auto"]   # "levels", "single" (runtime/settings.py)
    ray_segments = [1, 0]         # rays split where a pass cannot fill a GPU (0: auto; runtime/segments.py)
    filter = ["sw", "hw"]         # the first is the one the grid uses
    cache_mb = [256.0, 2.0]       # the first is the one the grid uses
    brick = [8, 16]               # bake knobs; the first value of each is the grid's bake
    max_depth = [5, 4]
    early_termination = [true, false]
    reference_pixels = 0          # > 0: judge each view at this many sampled pixels (large frames)
    reference_dir = "refs"        # keep the sampled references here (relative to this file)

Every key of ``[sweep]`` is optional (SweepConfig); an unknown key or table is an error naming
the file, the line and the key.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from itertools import product
from pathlib import Path
from typing import Any

from gv.errors import GvInputError
from gv.runtime.settings import LEVEL_FILTERS, MAX_RAY_SEGMENTS, SUBSAMPLE_PASSES, SUBSAMPLES, RenderSettings

RENDER_KNOBS = (
    *("step_factor", "lod_bias", "opacity_cutoff", "level_filter"),
    *("subsample", "subsample_tolerance", "subsample_depth_tolerance", "subsample_passes"),
    "ray_segments",
)


def knob_values(settings: dict) -> tuple:
    """A configuration's render knobs in RENDER_KNOBS order; a knob newer than the results
    read (a sweep's JSON) takes its default."""
    return tuple(settings.get(k, getattr(RenderSettings, k)) for k in RENDER_KNOBS)


SUBSAMPLE_ONLY = ("subsample_tolerance", "subsample_depth_tolerance", "subsample_passes")  # unused at stride 1
OTHER_KNOBS = ("filter", "cache_mb", "brick", "max_depth", "early_termination")
BAKE_KNOBS = ("brick", "max_depth", "early_termination")


@dataclass(frozen=True)
class SweepConfig:
    width: int = 64
    height: int = 64
    density_scale: float = 10.0
    views: tuple[tuple[float, float, float], ...] = ((3.0, 30.0, 35.0), (2.4, 150.0, 5.0), (4.5, 260.0, 70.0))
    step_factor: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0)
    lod_bias: tuple[float, ...] = (0.25, 0.5, 1.0)
    opacity_cutoff: tuple[float, ...] = (0.98, 0.999)
    level_filter: tuple[str, ...] = ("linear", "nearest")
    subsample: tuple[int, ...] = (1,)  # strides of adaptive subsampling (runtime/subsample.py)
    subsample_tolerance: tuple[float, ...] = (0.05,)  # with a stride of 1, only the first is used
    subsample_depth_tolerance: tuple[float, ...] = (0.05,)  # likewise
    subsample_passes: tuple[str, ...] = ("auto",)  # likewise
    ray_segments: tuple[int, ...] = (1,)  # 1: whole rays (runtime/segments.py)
    filter: tuple[str, ...] = ("sw", "hw")
    cache_mb: tuple[float, ...] = (256.0, 2.0)
    brick: tuple[int, ...] = (8, 16)
    max_depth: tuple[int, ...] = (5, 4)
    early_termination: tuple[bool, ...] = (True, False)
    frames: int = 3
    reference_dt: float | None = None
    pixel_samples: int = 1  # > 1: errors also against each pixel's mean over k x k rays (pipelines/tradeoff.py)
    reference_pixels: int = 0  # > 0: the reference at a sample of each view's pixels (pipelines/reference_sample.py)
    reference_dir: str = ""  # where sampled references are kept and reused ("": nowhere)
    accurate_db: float = 45.0
    balanced_db: float = 38.0
    fast_db: float = 31.0  # 1 dB above the 30 dB goal: a margin for views not in the sweep

    def __post_init__(self) -> None:
        # a whole reference beyond 1024 x 1024 takes hours of CPU; a sample of one does not
        most = 4096 if self.reference_pixels > 0 else 1024
        if not (8 <= self.width <= most and 8 <= self.height <= most):
            raise GvInputError(
                f"width {self.width}, height {self.height}: each side must be in 8..{most}"
                + ("" if self.reference_pixels > 0 else " (up to 4096 with reference_pixels)")
            )
        if self.reference_pixels < 0:
            raise GvInputError(f"reference_pixels {self.reference_pixels}: must be >= 0 (0: every pixel)")
        if self.reference_pixels > 0 and self.pixel_samples > 1:
            raise GvInputError("pixel_samples > 1 needs the whole reference: set reference_pixels = 0")
        for name in (*RENDER_KNOBS, *OTHER_KNOBS, "views"):
            if not getattr(self, name):
                raise GvInputError(f"{name} needs at least one value")
        if any(f not in ("hw", "sw") for f in self.filter):
            raise GvInputError(f"filter: each must be 'hw' or 'sw', got {self.filter}")
        if any(f not in LEVEL_FILTERS for f in self.level_filter):
            raise GvInputError(f"level_filter: each must be one of {LEVEL_FILTERS}, got {self.level_filter}")
        if any(n not in SUBSAMPLES for n in self.subsample):
            raise GvInputError(f"subsample: each must be one of {SUBSAMPLES}, got {self.subsample}")
        if any(not 0 <= t <= 1 for t in self.subsample_tolerance):
            raise GvInputError(f"subsample_tolerance: each must be in [0, 1], got {self.subsample_tolerance}")
        if any(not 0 <= t <= 1 for t in self.subsample_depth_tolerance):
            raise GvInputError(
                f"subsample_depth_tolerance: each must be in [0, 1], got {self.subsample_depth_tolerance}"
            )
        if any(p not in SUBSAMPLE_PASSES for p in self.subsample_passes):
            raise GvInputError(f"subsample_passes: each must be one of {SUBSAMPLE_PASSES}, got {self.subsample_passes}")
        if any(not 0 <= n <= MAX_RAY_SEGMENTS for n in self.ray_segments):
            raise GvInputError(f"ray_segments: each must be in 0..{MAX_RAY_SEGMENTS}, got {self.ray_segments}")
        if any(b not in (8, 16) for b in self.brick):
            raise GvInputError(f"brick: each must be 8 or 16, got {self.brick}")
        if self.frames < 1:
            raise GvInputError("frames must be >= 1")
        if not 1 <= self.pixel_samples <= 8:
            raise GvInputError(f"pixel_samples {self.pixel_samples}: must be in 1..8")

    def grid(self) -> list[dict[str, Any]]:
        """Every combination of the render knobs; a stride of 1 (no subsampling) once, with the
        first of each tolerance and of the passes, which it does not use."""
        unused = {k: getattr(self, k)[0] for k in SUBSAMPLE_ONLY}
        combos = [dict(zip(RENDER_KNOBS, v, strict=True)) for v in product(*(getattr(self, k) for k in RENDER_KNOBS))]
        return [c for c in combos if c["subsample"] > 1 or all(c[k] == v for k, v in unused.items())]

    def grid_knobs(self) -> dict[str, Any]:
        return {k: getattr(self, k)[0] for k in OTHER_KNOBS}


@dataclass(frozen=True)
class FileScene:
    """A baked file as a sweep scene (``[scenes.NAME] file = "rock.gvo"``): judged against the
    dense fine-step march of its finest level (pipelines/reference.py reference_gvo). Its bake
    knobs are the file's own, so the brick, depth and early-termination variants skip it; its
    views orbit the centre of its cube, distances in half-edges of the cube."""

    file: Path
    centre: tuple[float, float, float]
    half_edge: float
    brick: int
    max_depth: int

    @classmethod
    def open(cls, path: Path) -> FileScene:
        """Read the file's geometry; a missing or damaged file is refused here, before the sweep."""
        from gv.format.reader import GvoFile

        with GvoFile(path) as gvo:
            half = float(gvo.size) / 2
            centre = tuple(float(c) + half for c in gvo.origin)
            return cls(path, centre, half, int(gvo.layout.brick_res), int(gvo.max_depth))  # type: ignore[arg-type]


def default_scenes() -> dict:
    """The torus (tools/hypertexture.py defaults) and the seed's nebula sphere (bench_noise)."""
    from gv.tools.hypertexture import HypertextureParams, ShapeParams
    from gv.tools.noise import FractalParams

    nebula = HypertextureParams(
        shape=ShapeParams("sphere", (0.6,)),
        noise=FractalParams(seed=1, octaves=12, persistence=0.5),
        amplitude=0.15,
        frequency=2.0,
        shell=0.1,
        colormap="nebula",
    )
    return {"torus": HypertextureParams(), "nebula": nebula}


def load_config(path: str | Path) -> tuple[SweepConfig, dict]:
    """(sweep, scenes) of a sweep file; errors name the file, the line and the key."""
    from gv.params import error_at, from_toml, read_toml
    from gv.tools.hypertexture import HypertextureParams

    source = str(path)
    data, text = read_toml(path, "configuration file")
    unknown = sorted(set(data) - {"sweep", "scenes"})
    if unknown:
        raise error_at(source, text, unknown[0], f"unknown table '{unknown[0]}' (known: scenes, sweep)")
    cfg = from_toml(SweepConfig, data.get("sweep", {}), text, source, prefix="sweep.")
    if cfg.reference_dir:  # relative to the configuration, as file scenes are
        cfg = replace(cfg, reference_dir=str(Path(path).resolve().parent / cfg.reference_dir))
    tables = data.get("scenes")
    if tables is None:
        return cfg, default_scenes()
    if not isinstance(tables, dict) or not tables:
        raise GvInputError(f"{source}: [scenes] must hold at least one [scenes.NAME] table")
    scenes: dict[str, Any] = {}
    for name, table in tables.items():
        if isinstance(table, dict) and "file" in table:
            scenes[name] = _file_scene(table, Path(path).resolve().parent, f"scenes.{name}", text, source)
        else:
            scenes[name] = from_toml(HypertextureParams, table, text, source, prefix=f"scenes.{name}.")
    return cfg, scenes


def _file_scene(table: dict, folder: Path, where: str, text: str, source: str) -> FileScene:
    """The [scenes.NAME] table of a baked file: ``file`` alone, relative to the sweep file."""
    from gv.errors import GvoFormatError
    from gv.params import error_at

    extra = sorted(set(table) - {"file"})
    if extra:
        key = f"{where}.{extra[0]}"
        raise error_at(source, text, key, f"unknown key '{key}' (a file scene has only 'file')")
    if not isinstance(table["file"], str):
        raise error_at(source, text, f"{where}.file", f"'{where}.file' must be a path (a string)")
    try:
        return FileScene.open(folder / table["file"])
    except GvoFormatError as exc:
        raise error_at(source, text, f"{where}.file", f"{where}.file: {exc}") from None
