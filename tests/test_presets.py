"""Presets as whole objects: pool options and render settings, taken by ``gv-render --preset``,
``Pipeline(preset=...)`` and scene files' ``render.preset``, explicit values winning in any
order; docs/GUIDE.md's table is the one the code writes."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from gv.errors import GvInputError
from gv.pipelines import Pipeline, load_scene
from gv.pipelines.cli_render import build_parser
from gv.runtime.cli import settings_from
from gv.runtime.presets import PRESETS, markdown_table, pool_for, preset
from gv.runtime.settings import RenderSettings
from gv.tools.hypertexture import HypertextureParams, bake

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "GUIDE.md"
parse = build_parser().parse_args


def test_a_preset_is_settings_and_pool_options() -> None:
    fast = preset("fast")
    assert RenderSettings(**fast.knobs) == fast.settings()  # the knobs hold no pool option
    assert fast.settings().subsample == 4 and fast.settings(subsample=1).subsample == 1
    assert dict(fast.pool) == {"filter": "auto"}
    with pytest.raises(TypeError):
        fast.knobs["subsample"] = 2  # type: ignore[index]
    with pytest.raises(GvInputError, match="unknown preset 'fastest'"):
        preset("fastest")


@pytest.mark.parametrize(
    "argv",
    [["--subsample", "1", "--preset", "fast"], ["--preset", "fast", "--subsample", "1"]],
    ids=["option before", "option after"],
)
def test_options_override_the_preset_in_any_order(argv: list[str]) -> None:
    s = settings_from(parse(["render", "f.gvo", *argv]))
    assert s == preset("fast").settings(subsample=1)


def test_an_option_at_its_default_still_overrides() -> None:
    args = parse(["render", "f.gvo", "--step-factor", "0.5", "--filter", "auto", "--preset", "accurate"])
    assert settings_from(args).step_factor == RenderSettings().step_factor == 0.5
    assert settings_from(args).opacity_cutoff == PRESETS["accurate"].knobs["opacity_cutoff"]
    assert pool_for("fast", filter="sw") == {"filter": "sw"}
    assert settings_from(parse(["render", "f.gvo"])) == RenderSettings()
    with pytest.raises(SystemExit):
        parse(["render", "f.gvo", "--preset", "fastest"])


def test_scene_files_name_a_preset() -> None:
    scene, _ = load_scene({"render": {"preset": "fast", "filter": "sw"}, "settings": {"subsample": 2}})
    assert scene.settings == preset("fast").settings(subsample=2)
    assert scene.render.filter == "sw"
    plain, _ = load_scene({"render": {"preset": "accurate"}})
    assert plain.settings == preset("accurate").settings() and plain.render.filter == "auto"
    with pytest.raises(GvInputError, match="'render.preset' 'fastest' is not one of fast, balanced, accurate"):
        load_scene({"render": {"preset": "fastest"}})


def test_scene_file_errors_name_the_preset_line(tmp_path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('[render]\nwidth = 8\npreset = "quick"\n')
    with pytest.raises(GvInputError, match=r"s\.toml:3: 'render.preset' 'quick'"):
        load_scene(path)


def test_the_pipeline_takes_a_preset(ctx, tmp_path) -> None:
    path = tmp_path / "t.gvo"
    bake(ctx, HypertextureParams(brick=8), path, depth=1)
    with Pipeline.open(path, device=ctx, preset="fast", filter="hw") as gv:
        assert gv.settings == preset("fast").settings()
        assert gv.renderer.cache.filter == "hw"
    own = replace(RenderSettings(), subsample=2)
    with Pipeline(path, device=ctx, preset="balanced", settings=own) as gv:
        assert gv.settings is own and gv.renderer.cache.filter == "sw"  # auto on PoCL
    with pytest.raises(GvInputError, match="unknown preset"):
        Pipeline(path, device=ctx, preset="fastest")


def test_the_guide_table_is_the_generated_one() -> None:
    text = GUIDE.read_text(encoding="utf-8")
    begin = "<!-- presets: python -m gv.runtime.presets --markdown -->\n"
    assert begin in text, "docs/GUIDE.md lost the preset table's marker"
    table = text.split(begin, 1)[1].split("\n<!-- /presets -->", 1)[0]
    assert table == markdown_table(), "docs/GUIDE.md: run python -m gv.runtime.presets --markdown"
