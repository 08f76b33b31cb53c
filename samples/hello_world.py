"""Hello world (seed Fig. 15): bake a hypertexture torus, render it, save EXR and PNG."""

import sys

from gv.pipelines import Pipeline, bake_hypertexture, orbit

quick = "--quick" in sys.argv  # small and fast, as the tests run it
out = sys.argv[sys.argv.index("--out") + 1] if "--out" in sys.argv else "out"
bake_hypertexture(f"{out}/torus.gvo", {"shape": {"kind": "torus"}}, depth=3 if quick else 5)
with Pipeline.open(f"{out}/torus.gvo") as gv:
    image = gv.render(orbit(3.2, azimuth=20, elevation=35), *((96, 64) if quick else (768, 512)))
    image.save(f"{out}/torus.exr")
    image.save(f"{out}/torus.png")
    print(f"{out}/torus.png: {len(image.history)} frames, converged: {image.converged}")
