"""User-facing layer: baking from every source, exports, the pipeline object, cameras,
settings, presets and scene files, in one import.

from gv.pipelines import Pipeline, bake_mesh, export_usd, orbit
"""

from gv.pipelines.bake import bake_csg, bake_hypertexture, bake_mesh, bake_sample, bake_vdb
from gv.pipelines.export import export_usd, export_vdb
from gv.pipelines.pipeline import Image, Pipeline
from gv.pipelines.presets import PRESET_NAMES, preset
from gv.pipelines.scene import Scene, load_scene
from gv.runtime.camera import Camera, orbit
from gv.runtime.settings import RenderSettings

__all__ = [
    "PRESET_NAMES",
    "Camera",
    "Image",
    "Pipeline",
    "RenderSettings",
    "Scene",
    "bake_csg",
    "bake_hypertexture",
    "bake_mesh",
    "bake_sample",
    "bake_vdb",
    "export_usd",
    "export_vdb",
    "load_scene",
    "orbit",
    "preset",
]
