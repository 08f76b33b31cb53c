"""The one loop of gv-render, the pipeline and scene files (Renderer.render_frames): exactly N
frames, or until the view settles, or max_frames."""

from __future__ import annotations

import pytest

from gv.errors import GvInputError
from gv.runtime.camera import orbit
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings
from gv.tools.hypertexture import HypertextureParams, bake

S = RenderSettings(density_scale=20.0)


@pytest.fixture(scope="module")
def torus(ctx, tmp_path_factory):
    path = tmp_path_factory.mktemp("frames") / "t.gvo"
    bake(ctx, HypertextureParams(brick=8), path, depth=3)
    return path


def test_until_settled_stops_at_the_first_settled_frame(ctx, torus) -> None:
    seen = []
    with Renderer(ctx, torus, cache_bricks=4096) as r:
        result = r.render_frames(orbit(3.0), 24, 24, S, progress=seen.append)
    assert result.history == seen and result.stats is seen[-1]
    assert seen[-1].settled and not any(s.settled for s in seen[:-1])
    assert len(seen) > 1  # the bake's deeper levels arrive after the first frame


def test_exactly_n_frames_and_at_most_max_frames(ctx, torus) -> None:
    with Renderer(ctx, torus, cache_bricks=4096) as r:
        assert len(r.render_frames(orbit(3.0), 24, 24, S, frames=1).history) == 1
        many = r.render_frames(orbit(3.0), 24, 24, S, frames=3)
        assert len(many.history) == 3 and many.history[0].settled  # settled frames still counted
    with Renderer(ctx, torus, cache_bricks=4096) as r:
        assert len(r.render_frames(orbit(3.0), 24, 24, S, max_frames=1).history) == 1
        for bad in ({"frames": 0}, {"max_frames": 0}):
            with pytest.raises(GvInputError, match="must be at least 1"):
                r.render_frames(orbit(3.0), 24, 24, S, **bad)
