"""The seed's instancing grid (Fig. 7b): one baked torus drawn 27 times, 3×3×3, each with its
own model matrix and colour, sharing one cache; the BVH over the instances is traversed per ray.

    python samples/instancing_grid.py [--quick] [--out out] [--device nvidia]
"""

import argparse
import math

import numpy as np

from gv.pipelines import Pipeline, RenderSettings, bake_hypertexture, orbit

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--quick", action="store_true", help="small and fast (what the tests run)")
ap.add_argument("--out", default="out")
ap.add_argument("--device", default=None)
args = ap.parse_args()

path = f"{args.out}/torus.gvo"
grey_torus = {"shape": {"kind": "torus"}, "colormap": "grey"}  # the instances' colours tint it
bake_hypertexture(path, grey_torus, depth=3 if args.quick else 5, device=args.device)
with Pipeline.open(path, device=args.device, settings=RenderSettings(density_scale=25.0)) as gv:
    for k, (i, j, l) in enumerate(np.ndindex(3, 3, 3)):
        angle = 0.4 * k
        m = np.eye(4)
        c, s = math.cos(angle), math.sin(angle)
        m[:3, :3] = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) * 0.45  # rotation · uniform scale
        m[:3, 3] = (i - 1.0, j - 1.0, l - 1.0)
        gv.add_instance(m, color=(0.4 + 0.3 * i, 0.4 + 0.3 * j, 0.4 + 0.3 * l))
    image = gv.render(orbit(5.5, azimuth=35, elevation=25), *((96, 72) if args.quick else (960, 720)))
    image.save(f"{args.out}/instancing_grid.png")
print(f"{args.out}/instancing_grid.png: 27 instances, {image.stats.line()}")
