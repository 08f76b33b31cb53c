"""The seed's nebula (Fig. 10): a sphere carved by a strong fractal noise, nebula colours.

python samples/nebula.py [--quick] [--out out] [--device nvidia]
"""

import argparse

from gv.pipelines import Pipeline, RenderSettings, bake_hypertexture, orbit

NEBULA = {
    "shape": {"kind": "sphere", "dims": [0.55]},
    "noise": {"seed": 7, "octaves": 12, "persistence": 0.55},
    "amplitude": 0.35,  # strong displacement: a ragged cloud, not a bumpy ball
    "frequency": 2.5,
    "shell": 0.12,  # a thick semi-transparent shell where the detail lives
    "colormap": "nebula",
}

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--quick", action="store_true", help="small and fast (what the tests run)")
ap.add_argument("--out", default="out")
ap.add_argument("--device", default=None)
args = ap.parse_args()

path = f"{args.out}/nebula.gvo"
summary = bake_hypertexture(path, NEBULA, depth=3 if args.quick else 6, device=args.device)
size = (96, 96) if args.quick else (768, 768)
settings = RenderSettings(density_scale=12.0, step_factor=0.5)
with Pipeline.open(path, device=args.device) as gv:
    image = gv.render(orbit(2.6, azimuth=35, elevation=15), *size, settings=settings)
    image.save(f"{args.out}/nebula.png")
    image.save(f"{args.out}/nebula.exr")
print(f"{args.out}/nebula.png: {image.stats.line()}")
