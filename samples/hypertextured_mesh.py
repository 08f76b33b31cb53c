"""A hypertextured mesh: the Stanford bunny (shipped with pymeshlab) as the base shape of a
fractal-noise hypertexture, baked with `gv-bake mesh --hypertexture` and rendered lit.

    python samples/hypertextured_mesh.py [--quick] [--out out] [--device nvidia]
"""

import argparse
import subprocess
import sys
from pathlib import Path

import pymeshlab

from gv.pipelines import Pipeline, RenderSettings, orbit

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--quick", action="store_true", help="small and fast (what the tests run)")
ap.add_argument("--out", default="out")
ap.add_argument("--device", default=None)
args = ap.parse_args()

out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)
bunny = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "bunny.obj"
params = out / "bunny_hypertexture.toml"
params.write_text(
    f'amplitude = 0.012\nfrequency = 40.0\nshell = 0.004\ncolormap = "ice"\nmax_depth = {3 if args.quick else 5}\n'
    "[noise]\nseed = 3\noctaves = 8\npersistence = 0.5\n"
)
gvo = out / "bunny_hypertexture.gvo"
bake = [
    sys.executable,
    "-m",
    "gv.pipelines.cli_bake",
    "mesh",
    str(bunny),
    "--hypertexture",
    str(params),
    "-o",
    str(gvo),
    "-q",
]
subprocess.run(bake + (["--device", args.device] if args.device else []), check=True)

settings = RenderSettings(density_scale=400.0, light=(0.4, 0.8, 0.6), ambient=0.35)
with Pipeline.open(gvo, device=args.device) as gv:
    centre_distance = 3.0 * gv.renderer.gvo.size / 2
    image = gv.render(
        orbit(centre_distance, azimuth=30, elevation=10), *((96, 96) if args.quick else (640, 640)), settings=settings
    )
    image.save(out / "bunny_hypertexture.png")
print(f"{out}/bunny_hypertexture.png: {image.stats.line()}")
