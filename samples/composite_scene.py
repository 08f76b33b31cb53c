"""A voxel object composited into a triangle scene: Embree renders a floor and a sphere,
the cone tracer draws two instances of a baked volume against that depth
(samples/composite_scene.toml; the same scene through `gv-render composite_scene.toml`).

    python samples/composite_scene.py [--quick] [--out out] [--device nvidia]
"""

import argparse
import shutil
from pathlib import Path

from gv.pipelines.scene import load_scene
from gv.pipelines.scene_render import render_scene
from gv.tools.sample import bake_sphere

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--quick", action="store_true", help="small and fast (what the tests run)")
ap.add_argument("--out", default="out")
ap.add_argument("--device", default=None)
args = ap.parse_args()

out = Path(args.out)
(out / "out").mkdir(parents=True, exist_ok=True)
scene_file = out / "composite_scene.toml"
shutil.copy(Path(__file__).with_suffix(".toml"), scene_file)  # paths in it are relative to it
bake_sphere(out / "out" / "sphere.gvo", depth=3 if args.quick else 5)
size = ["render.width=160", "render.height=120"] if args.quick else ["render.width=960", "render.height=720"]
scene, base = load_scene(scene_file, size + ["output.image=composite.exr", "output.png=composite.png"])
summary = render_scene(scene, base, device=args.device, progress=print)
print("wrote", ", ".join(summary["outputs"]))
