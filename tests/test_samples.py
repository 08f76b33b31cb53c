"""Every sample runs, at reduced size (--quick), and produces what it says."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gv.runtime.image_io import read_image

SAMPLES = Path(__file__).resolve().parent.parent / "samples"

# sample script -> images it must write into --out
EXPECTED = {
    "hello_world.py": ["torus.png", "torus.exr"],
    "nebula.py": ["nebula.png", "nebula.exr"],
    "hypertextured_mesh.py": ["bunny_hypertexture.png"],
    "composite_scene.py": ["composite.png", "composite.exr"],
    "instancing_grid.py": ["instancing_grid.png"],
    "opengl_draw.py": ["opengl_draw.png"],
}


@pytest.mark.parametrize("script", sorted(EXPECTED))
def test_sample_runs_quick(script: str, tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(SAMPLES / script), "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    for name in EXPECTED[script]:
        pixels, channels = read_image(tmp_path / name)
        alpha = pixels[..., channels.index("A")]
        if name == "opengl_draw.png":  # the application's framebuffer: opaque everywhere
            orange = (pixels[..., 0] > pixels[..., 2] + 0.2).mean()  # the volume over a grey floor
            assert 0.02 < float(orange) < 0.9, f"{name}: the volume should cover part of the image"
        else:
            assert 0.02 < float((alpha > 0.5).mean()) < 0.98, f"{name}: the object should cover part of the image"
        rgba = pixels[..., [channels.index(c) for c in "RGBA"]]
        assert np.all(np.isfinite(rgba))
        if "Z" in channels:  # +inf where no object: never NaN, never negative
            z = pixels[..., channels.index("Z")]
            assert not np.any(np.isnan(z)) and np.all(z > 0)


def test_every_sample_is_listed() -> None:
    assert sorted(p.name for p in SAMPLES.glob("*.py")) == sorted(EXPECTED)
    for toml in SAMPLES.glob("*.toml"):  # scene files belong to a sample script of the same name
        assert toml.with_suffix(".py").name in EXPECTED


def test_hello_world_is_at_most_fifteen_lines() -> None:
    assert len((SAMPLES / "hello_world.py").read_text().splitlines()) <= 15
