"""A brick's checksum is compared, not just stored: a payload byte flipped in an
uncompressed brick (where no decoder would notice) is refused by the reader, by verify and
by the renderer, which draws it as missing and says so."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gv.errors import GvoFormatError
from gv.format.reader import GvoFile
from gv.format.verify import verify
from gv.runtime.camera import Camera
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.tools.sample import bake_sphere


@pytest.fixture(scope="module")
def flipped(tmp_path_factory) -> tuple[Path, int]:
    folder = tmp_path_factory.mktemp("crc")
    good = bake_sphere(folder / "good.gvo", depth=2, codec="none")
    with GvoFile(good) as f:
        b = int(f.nodes["brick"][0])  # the root's: the far view below draws it
        offset = int(f.bricks[b]["offset"]) + int(f.bricks[b]["stored_size"]) // 2
    data = bytearray(Path(good).read_bytes())
    data[offset] ^= 0x10  # one bit of one voxel: still a plausible value
    bad = folder / "bad.gvo"
    bad.write_bytes(bytes(data))
    return bad, b


def test_reader_refuses_the_flipped_brick(flipped) -> None:
    path, b = flipped
    with GvoFile(path) as f:
        assert int(f.bricks[b]["codec"]) == 0, "the brick must be stored uncompressed"
        with pytest.raises(GvoFormatError, match=rf"bricks\[{b}\].*checksum"):
            f.read_brick(b)
        f.read_brick(0 if b else 1)  # the others still read


def test_verify_reports_it(flipped) -> None:
    path, b = flipped
    report = verify(str(path))
    assert not report.ok
    assert any(f"bricks[{b}]" in p and "checksum" in p for p in report.problems)


def test_renderer_draws_it_as_missing(ctx, flipped) -> None:
    path, _ = flipped
    cam = Camera((0.0, 0.0, 40.0), (0.0, 0.0, 0.0), fov=10)  # the sphere a few pixels wide: the root level
    with Renderer(ctx, path, cache_bricks=4096) as r:
        res = r.render_until_converged(cam, 8, 8, RenderSettings())
    assert res.stats.bad_bricks == 1 or sum(s.bad_bricks for s in res.history) == 1
    assert np.isfinite(res.rgba).all()
