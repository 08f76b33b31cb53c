"""User-facing layer: the pipeline object, cameras and settings, in one import.

from gv.pipelines import Pipeline, orbit
"""

from gv.pipelines.bake import bake_hypertexture
from gv.pipelines.pipeline import Image, Pipeline
from gv.runtime.camera import Camera, orbit
from gv.runtime.settings import RenderSettings

__all__ = ["Camera", "Image", "Pipeline", "RenderSettings", "bake_hypertexture", "orbit"]
