"""Renderer.render checks every input (depth limit and colour in) before sending any to the device."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyopencl as cl
import pytest

from gv.cl.device import GvContext
from gv.errors import GvInputError
from gv.runtime.camera import Camera
from gv.runtime.renderer import Renderer
from gv.tools.sample import bake_sphere

W, H = 16, 12
CAMERA = Camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0))
GOOD_LIMIT = np.full((H, W), 2.5, np.float32)


def buffers_alive_in(tb) -> list[cl.Buffer]:
    """The device buffers that the refused call had made and still held when it raised.

    The traceback keeps the frames of the call, and with them every buffer bound there: an
    input uploaded before a later input was refused is one of them."""
    found = []
    while tb is not None:
        found += [v for v in tb.tb_frame.f_locals.values() if isinstance(v, cl.Buffer)]
        tb = tb.tb_next
    return found


@pytest.fixture
def renderer(ctx: GvContext, tmp_path: Path):
    with Renderer(ctx, bake_sphere(tmp_path / "s.gvo", depth=1), cache_mb=8) as r:
        yield r


def bad_colors(ctx: GvContext) -> list[tuple[object, str]]:
    return [
        (np.zeros((H, W, 3), np.float32), r"color_in: shape \(12, 16, 3\), the frame needs \(12, 16, 4\)"),
        (np.zeros((W, H, 4), np.float32), r"color_in: shape \(16, 12, 4\), the frame needs \(12, 16, 4\)"),
        (np.zeros((H, W, 4), np.uint8), "color_in: dtype uint8, expected floating point"),
        (
            cl.Buffer(ctx.context, cl.mem_flags.READ_ONLY, 16 * W * (H - 1)),
            f"color_in: buffer of {16 * W * (H - 1)} bytes, the frame needs {16 * W * H}",
        ),
    ]


def test_good_depth_limit_with_bad_color_in_uploads_nothing(ctx: GvContext, renderer: Renderer) -> None:
    frame = renderer.frame
    for color, message in bad_colors(ctx):
        with pytest.raises(GvInputError, match=message) as info:
            renderer.render(CAMERA, W, H, depth_limit=GOOD_LIMIT, color_in=color)
        uploaded = [b for b in buffers_alive_in(info.tb) if b is not color]
        assert uploaded == [], "the depth limit was sent to the device before color_in was refused"
    assert renderer.frame == frame  # nothing was rendered


def test_good_color_in_with_bad_depth_limit_uploads_nothing(renderer: Renderer) -> None:
    color = np.zeros((H, W, 4), np.float32)
    with pytest.raises(GvInputError, match=r"depth_limit: shape \(12, 15\)") as info:
        renderer.render(CAMERA, W, H, depth_limit=np.zeros((H, W - 1), np.float32), color_in=color)
    assert buffers_alive_in(info.tb) == []


def test_good_inputs_still_render(renderer: Renderer) -> None:
    free = renderer.render_until_converged(CAMERA, W, H)
    assert free.stats.converged  # the same bricks serve the next frames
    behind = np.zeros((H, W, 4), np.float32)
    behind[..., 2] = behind[..., 3] = 1.0  # opaque blue
    over = renderer.render(CAMERA, W, H, color_in=behind.astype(np.float64))
    expected = free.rgba + (1.0 - free.rgba[..., 3:]) * behind  # premultiplied "over"
    np.testing.assert_allclose(over.rgba, expected, atol=1e-5)
    limited = renderer.render(CAMERA, W, H, depth_limit=GOOD_LIMIT, color_in=behind)
    assert np.all(limited.depth <= 2.5)  # the limit stops every ray
