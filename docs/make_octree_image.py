"""Draw docs/images/octree_levels.png: the levels of a baked .gvo, sliced through z = centre.

Each panel is one level; a cell is a node of that level cut by the slice plane, coloured by
kind (red: brick, blue: empty, grey: terminal), or by its ancestor's kind, paler, where the
tree stopped above. Run: .venv/bin/python docs/make_octree_image.py [FILE.gvo]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from gv.format.layout import BRICK, EMPTY, NONE, TERMINAL
from gv.format.reader import GvoFile
from gv.tools.sample import bake_sphere

COLOURS = {BRICK: (0.85, 0.2, 0.15), EMPTY: (0.2, 0.35, 0.85), TERMINAL: (0.55, 0.55, 0.55)}
PANEL = 256


def level_panels(f: GvoFile) -> list[np.ndarray]:
    depth = f.max_depth
    kinds = [np.full((1 << d, 1 << d), -1, dtype=np.int64) for d in range(depth + 1)]
    inherited = [np.zeros((1 << d, 1 << d), dtype=bool) for d in range(depth + 1)]
    stack = [(0, 0, 0, 0, 0)]  # node, level, i, j, k
    while stack:
        node, level, i, j, k = stack.pop()
        mid = 1 << level >> 1  # the slice z = centre is the face k = 2^(level-1)
        if level and k != mid:
            continue
        kind = int(f.nodes[node]["kind"])
        kinds[level][j, i] = kind
        child = int(f.nodes[node]["child"])
        for d in range(level + 1, depth + 1) if child == NONE else ():  # finer levels under a leaf
            s = 1 << (d - level)
            view = kinds[d][j * s : (j + 1) * s, i * s : (i + 1) * s]
            mask = view < 0
            view[mask] = kind
            inherited[d][j * s : (j + 1) * s, i * s : (i + 1) * s][mask] = True
        if child != NONE:
            for c in range(8):
                stack.append((child + c, level + 1, 2 * i + (c & 1), 2 * j + (c >> 1 & 1), 2 * k + (c >> 2 & 1)))
    panels = []
    for d in range(depth + 1):
        rgb = np.ones(kinds[d].shape + (3,), dtype=np.float32)
        for kind, colour in COLOURS.items():
            rgb[kinds[d] == kind] = colour
        rgb[inherited[d]] = 0.35 * rgb[inherited[d]] + 0.65
        scale = PANEL >> d
        big = np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1)
        if scale >= 4:  # cell outlines
            big[::scale, :, :] *= 0.6
            big[:, ::scale, :] *= 0.6
        panels.append(big[::-1])  # y up
    return panels


def main() -> None:
    out = Path(__file__).parent / "images" / "octree_levels.png"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(sys.argv[1]) if len(sys.argv) > 1 else bake_sphere(Path(tmp) / "s.gvo", depth=4)
        with GvoFile(path) as f:
            panels = level_panels(f)
    gap = np.ones((PANEL, 8, 3), dtype=np.float32)
    strip = np.concatenate([x for p in panels for x in (p, gap)][:-1], axis=1)
    out.parent.mkdir(parents=True, exist_ok=True)
    buf = oiio.ImageBuf(np.ascontiguousarray(strip))
    buf.write(str(out), "uint8")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
