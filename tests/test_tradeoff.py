"""The speed/accuracy trade: the reference renderer (its known answers and its own
convergence), the Pareto front and presets, ``gv-render tradeoff`` end to end, ``--preset``.

The smallest error a reference judges: the accurate goal, 45 dB (RMSE 5.6e-3) for the
analytic reference, and 2e-3 in opacity for the dense reference of a file (tests of the
renderer at its finest level). Halving the reference's step must change its image by
less than a tenth of that.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from helpers.trees import build_full_tree

from gv.errors import GvInputError
from gv.pipelines.cli_render import main
from gv.pipelines.cli_tradeoff import preset_table
from gv.pipelines.reference import image_errors, march, pixel_average, reference_gvo, reference_hypertexture
from gv.pipelines.sweep_config import FileScene, SweepConfig, default_scenes, knob_values, load_config
from gv.pipelines.tradeoff import RENDER_KNOBS, Sweep, choose_presets, pareto_front
from gv.runtime.camera import Camera, orbit
from gv.runtime.presets import PRESETS
from gv.runtime.renderer import Renderer
from gv.runtime.settings import RenderSettings

RMSE_45DB = 10 ** (-45 / 20)


def test_march_matches_beer_lambert() -> None:
    """A constant medium: opacity 1 - exp(-sigma L), colour c times it, depth in closed form."""
    rgb = np.array([0.2, 0.5, 0.9])

    def field(p):
        return np.full(len(p), 0.7), np.broadcast_to(rgb, (len(p), 3))

    cam = Camera((0.5, 0.5, 3.0), (0.5, 0.5, 0.0), ortho_height=0.5)
    ref = march(cam, 4, 4, field, (np.zeros(3), 1.0), density_scale=3.0, dt=0.013)
    alpha = 1 - math.exp(-0.7 * 3.0)
    assert np.abs(ref.rgba[..., 3] - alpha).max() < 1e-12
    assert np.abs(ref.rgba[..., :3] - alpha * rgb).max() < 1e-12
    assert np.abs(ref.depth - (2.0 + math.log(2) / 2.1)).max() < 1e-12


@pytest.mark.parametrize("scene", ["torus", "nebula"])
def test_analytic_reference_converges(scene) -> None:
    p = default_scenes()[scene]
    cam = orbit(3.0, 30, 35)
    a = reference_hypertexture(p, cam, 32, 32, density_scale=10.0, dt=0.004)
    b = reference_hypertexture(p, cam, 32, 32, density_scale=10.0, dt=0.002)
    assert b.rgba[..., 3].max() > 0.5
    assert image_errors(a.rgba, b.rgba)["rmse"] < 0.1 * RMSE_45DB


def test_dense_reference_converges(tmp_path) -> None:
    def blob(p):
        return np.exp(-np.sum((p - 0.5) ** 2, axis=-1) / 0.05) * (1 + 0.3 * np.sin(11 * p[..., 0]))

    path = build_full_tree(tmp_path / "b.gvo", blob, depth=2, res=4)
    cam = Camera((1.6, 1.1, 1.9), (0.5, 0.5, 0.5), fov=45)
    a = reference_gvo(path, cam, 24, 24, density_scale=4.0, dt=1 / 256)
    b = reference_gvo(path, cam, 24, 24, density_scale=4.0, dt=1 / 512)
    assert image_errors(a.rgba, b.rgba)["max_error"] < 0.1 * 2e-3


def test_reference_agrees_with_the_renderer_at_its_finest(ctx, tmp_path) -> None:
    """Independent paths, one answer: the cone tracer forced to the finest level, fine steps,
    against the dense march of the same file (catches a reference that drifted)."""
    from gv.tools.hypertexture import HypertextureParams, bake

    bake(ctx, HypertextureParams(max_depth=3), tmp_path / "t.gvo")
    cam = orbit(3.0, 30, 35)
    s = RenderSettings(density_scale=10.0, step_factor=0.25, lod_bias=1e-3, opacity_cutoff=1.0)
    with Renderer(ctx, tmp_path / "t.gvo", filter="sw") as r:
        res = r.render_until_converged(cam, 32, 32, s)
    ref = reference_gvo(tmp_path / "t.gvo", cam, 32, 32, density_scale=10.0)
    assert image_errors(res.rgba, ref.rgba)["psnr"] > 45.0


def test_pareto_front() -> None:
    pts = [(1.0, 0.5), (2.0, 0.2), (1.5, 0.6), (3.0, 0.2), (4.0, 0.05), (0.5, 0.9)]
    assert pareto_front(pts) == [5, 0, 1, 4]


def test_presets_are_the_fastest_reaching_each_target() -> None:
    cfg = SweepConfig(fast_db=30.0, balanced_db=38.0, accurate_db=45.0)
    rows = []
    for i, (sec, psnr) in enumerate([(1.0, 31.0), (0.5, 29.0), (2.0, 40.0), (3.0, 46.0), (5.0, 47.0), (2.5, 39.0)]):
        for view in range(2):  # the worst view decides: view 1 is 1 dB worse
            rmse = 10 ** (-(psnr - view) / 20)
            rows.append({"group": "grid", "step_factor": float(i), "lod_bias": 1.0, "opacity_cutoff": 0.99}
                        | {"level_filter": "linear", "subsample": 1, "subsample_tolerance": 0.05}
                        | {"subsample_depth_tolerance": 0.05, "subsample_passes": "auto", "ray_segments": 1}
                        | {"seconds": sec / 2, "psnr": psnr - view, "rmse": rmse, "max_error": rmse}
                        | {"bytes_streamed": 0, "steps": 100})  # fmt: skip
    presets, configs = choose_presets(rows, cfg)
    assert [presets[n]["settings"]["step_factor"] for n in ("fast", "balanced", "accurate")] == [0.0, 2.0, 3.0]
    assert all(p["target_met"] for p in presets.values())
    assert sum(1 for c in configs if c.get("pareto")) == 5  # all but the 2.5 s one (38 dB, beaten by 2 s, 39 dB)


def test_tradeoff_command_end_to_end(tmp_path) -> None:
    cfg = tmp_path / "sweep.toml"
    cfg.write_text(
        "[sweep]\nwidth = 24\nheight = 24\nviews = [[3.0, 30.0, 35.0]]\nstep_factor = [0.5, 2.0]\n"
        "lod_bias = [0.3, 1.0]\nopacity_cutoff = [0.99]\nlevel_filter = ['linear', 'nearest']\n"
        "subsample = [1, 2]\nsubsample_tolerance = [0.05, 0.2]\nfilter = ['sw', 'hw']\ncache_mb = [256.0]\n"
        "brick = [8]\nmax_depth = [3]\nearly_termination = [true]\nframes = 1\nreference_dt = 0.005\n"
        "[scenes.torus]\nmax_depth = 3\n"
    )
    started = time.perf_counter()
    assert main(["tradeoff", str(cfg), "--out", str(tmp_path / "out"), "-q"]) == 0
    wall = time.perf_counter() - started
    doc = json.loads((tmp_path / "out" / "tradeoff.json").read_text())
    assert (tmp_path / "out" / "tradeoff.png").stat().st_size > 1000
    lines = (tmp_path / "out" / "tradeoff.csv").read_text().splitlines()
    # the grid (8 traced at every pixel, 8 x 2 tolerances subsampled), then each preset with hw
    assert len(lines) == 1 + len(doc["rows"]) == 1 + 8 * 3 + 3
    assert {r["level_filter"] for r in doc["rows"]} == {"linear", "nearest"}
    assert {(r["subsample"], r["subsample_tolerance"]) for r in doc["rows"]} >= {(1, 0.05), (2, 0.05), (2, 0.2)}
    for row in doc["rows"]:
        assert row["nan_pixels"] == 0 and math.isfinite(row["psnr"])
        # device time of the row's frames, in seconds: within the sweep's own wall time (a unit
        # slip, nanoseconds for seconds, or a sum over the wrong frames would break this)
        assert 0 < row["seconds"] < wall
        assert 0 < row["bytes_streamed"] <= row["file_bytes"]
        # a measured error must stand above the reference's own step-halving change
        assert row["rmse"] > 3 * doc["references"][0]["rmse"]
    # the work of each configuration, counted: shorter steps take more of them; subsampled
    # frames trace fewer rays
    grid = [r for r in doc["rows"] if r["group"] == "grid"]
    for r in grid:
        like = dict(r, step_factor=2.0)
        longer = [q for q in grid if all(q[k] == like[k] for k in RENDER_KNOBS)]
        if r["step_factor"] == 0.5:
            assert r["steps"] > 1.5 * longer[0]["steps"]
        assert r["rays"] == 24 * 24 if r["subsample"] == 1 else r["rays"] < 24 * 24
    goal = doc["goals"]["torus"]
    assert goal["steps_fast_vs_accurate"] == goal["accurate"]["steps"] / goal["fast"]["steps"]
    fine = [r for r in doc["rows"] if r["group"] == "grid" and r["lod_bias"] == 0.3]
    coarse = [r for r in doc["rows"] if r["group"] == "grid" and r["lod_bias"] == 1.0]
    assert min(r["psnr"] for r in fine) > max(r["psnr"] for r in coarse)  # finer levels, less error
    presets = doc["presets"]
    assert presets["accurate"]["worst_psnr"] >= presets["fast"]["worst_psnr"]
    assert all(p.get("pareto") for p in presets.values())


def test_config_errors_name_the_file_line_and_key(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    cases = [
        ("[sweep]\nwidth = 32\nstep_factors = [1.0]\n", 3, "unknown key 'sweep.step_factors'"),
        ("[sweep]\nfilter = ['linear']\n", 2, "sweep: filter: each must be 'hw' or 'sw'"),
        ("[sweep]\nframes = 2\nlevel_filter = ['cubic']\n", 3, "sweep: level_filter: each must be one of"),
        ("[sweep]\npixel_samples = 0\n", 2, "sweep: pixel_samples 0: must be in 1..8"),
        ("[sweep]\nsubsample = [1, 3]\n", 2, "sweep: subsample: each must be one of (1, 2, 4, 8)"),
        ("[sweep]\nsubsample = [2]\nsubsample_tolerance = [2.0]\n", 3, "sweep: subsample_tolerance: each must be in"),
        ("[sweep]\nwidth = 4\n", 2, "sweep: width 4, height 64: each side must be in 8..1024"),
        ("[scenes.torus]\nshell = 0.1\namplitudes = 1.0\n", 3, "unknown key 'scenes.torus.amplitudes'"),
        ("[scenes.torus.noise]\noctaves = 40\n", 2, "scenes.torus.noise: octaves must be in 1..32"),
        ("[sweep]\n[scene]\nmax_depth = 3\n", 2, "unknown table 'scene' (known: scenes, sweep)"),
    ]
    for text, line, words in cases:
        bad.write_text(text)
        with pytest.raises(GvInputError) as err:
            load_config(bad)
        assert str(err.value).startswith(f"{bad}:{line}: ") and words in str(err.value), text


def test_presets_order_accuracy(ctx, tmp_path) -> None:
    """On a bake the presets were not chosen on (depth 4, 48x48, another view), accuracy
    still comes in the presets' order."""
    from gv.tools.hypertexture import bake

    p = default_scenes()["torus"]
    import dataclasses

    p = dataclasses.replace(p, max_depth=4)
    bake(ctx, p, tmp_path / "t.gvo")
    cam = orbit(3.2, 80, 20)
    ref = reference_hypertexture(p, cam, 48, 48, density_scale=10.0, dt=0.005)
    psnr = {}
    for name, values in PRESETS.items():
        s = values.settings(density_scale=10.0)
        with Renderer(ctx, tmp_path / "t.gvo", **values.pool) as r:
            psnr[name] = image_errors(r.render_until_converged(cam, 48, 48, s).rgba, ref.rgba)["psnr"]
    assert psnr["fast"] < psnr["balanced"] < psnr["accurate"]
    assert psnr["fast"] > 25.0


def test_pixel_average_is_the_mean_of_each_pixels_sub_rays() -> None:
    """A medium filling x < 0.45 of the cube, seen orthographically: the middle one of 3 pixels
    straddles the edge, and its mean opacity is the share of its sub-rays that cross the medium."""

    def field(p):
        return np.where(p[:, 0] < 0.45, 0.7, 0.0), np.ones((len(p), 3))

    cam = Camera((0.5, 0.5, 3.0), (0.5, 0.5, 0.0), ortho_height=1.0)
    alpha = 1 - math.exp(-0.7 * 3.0)
    for k in (1, 2, 4):
        fine = march(cam, 3 * k, 3 * k, field, (np.zeros(3), 1.0), density_scale=3.0, dt=0.01)
        mean = pixel_average(fine.rgba, k)
        x = (np.arange(3 * k) + 0.5) / (3 * k)  # the sub-rays' x in the cube
        share = np.mean(x[k : 2 * k] < 0.45)
        assert mean.shape == (3, 3, 4)
        np.testing.assert_allclose(mean[:, 1, 3], alpha * share, atol=1e-12)
        np.testing.assert_allclose(mean[:, 0, 3], alpha, atol=1e-12)
        np.testing.assert_allclose(mean[:, 2, 3], 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="not a multiple of 2"):
        pixel_average(np.zeros((5, 4, 4)), 2)


def test_sweep_judges_against_the_pixels_means(tmp_path) -> None:
    cfg = tmp_path / "sweep.toml"
    cfg.write_text(
        "[sweep]\nwidth = 16\nheight = 16\nviews = [[3.0, 30.0, 35.0]]\nstep_factor = [1.0]\n"
        "lod_bias = [0.5]\nopacity_cutoff = [0.99]\nlevel_filter = ['nearest']\nfilter = ['sw']\n"
        "cache_mb = [256.0]\nbrick = [8]\nmax_depth = [3]\nearly_termination = [true]\nframes = 1\n"
        "reference_dt = 0.005\npixel_samples = 2\n[scenes.torus]\nmax_depth = 3\n"
    )
    out = tmp_path / "out"
    assert main(["tradeoff", str(cfg), "--out", str(out), "-q"]) == 0
    doc = json.loads((out / "tradeoff.json").read_text())
    ref = doc["references"][0]
    # the same means, made here from a reference of twice the size
    p = dataclasses.replace(default_scenes()["torus"], max_depth=3)
    cam = orbit(3.0, 30.0, 35.0)
    centre = reference_hypertexture(p, cam, 16, 16, density_scale=10.0, dt=ref["dt_used"])
    mean = pixel_average(reference_hypertexture(p, cam, 32, 32, density_scale=10.0, dt=ref["dt_used"]).rgba, 2)
    assert ref["pixel_samples"] == 2
    assert ref["centre_vs_pixel_psnr"] == pytest.approx(image_errors(centre.rgba, mean)["psnr"], abs=1e-9)
    assert 10 < ref["centre_vs_pixel_psnr"] < 60  # the torus's edges alias at 16x16
    for row in doc["rows"]:
        assert math.isfinite(row["pixel_psnr"]) and row["pixel_rmse"] > 0 and row["pixel_psnr"] != row["psnr"]
    for preset in doc["presets"].values():
        assert preset["worst_pixel_psnr"] == min(r["pixel_psnr"] for r in doc["rows"])
    table = preset_table(doc)
    assert "pixel-mean dB" in table and "from the mean of 2x2 rays a pixel" in table


def test_pixel_samples_are_checked() -> None:
    with pytest.raises(GvInputError, match="pixel_samples 9: must be in 1..8"):
        SweepConfig(pixel_samples=9)


def _blob(p):
    return np.exp(-np.sum((p - 0.5) ** 2, axis=-1) / 0.05) * (1 + 0.3 * np.sin(11 * p[..., 0]))


def test_sweep_of_a_baked_file(tmp_path) -> None:
    """A file scene beside a hypertexture: judged against the dense march of its finest level,
    with its own brick and depth, viewed about its cube's centre, skipped by the bake variants."""
    build_full_tree(tmp_path / "blob.gvo", _blob, depth=2, res=4)  # the cube [0, 1]^3
    cfg = tmp_path / "sweep.toml"
    cfg.write_text(
        "[sweep]\nwidth = 16\nheight = 16\nviews = [[3.0, 30.0, 35.0]]\nstep_factor = [0.25, 4.0]\n"
        "lod_bias = [0.001]\nopacity_cutoff = [1.0]\nlevel_filter = ['nearest']\nfilter = ['sw']\n"
        "cache_mb = [256.0]\nbrick = [8, 16]\nmax_depth = [3]\nearly_termination = [true]\nframes = 1\n"
        "density_scale = 4.0\n[scenes.torus]\nmax_depth = 3\n[scenes.blob]\nfile = 'blob.gvo'\n"
    )
    sweep_cfg, scenes = load_config(cfg)
    assert isinstance(scenes["blob"], FileScene) and scenes["blob"].brick == 4 and scenes["blob"].max_depth == 2
    cam = Sweep(sweep_cfg, scenes, tmp_path).cameras("blob")[0]
    assert cam.target == (0.5, 0.5, 0.5)
    assert math.dist(cam.position, cam.target) == pytest.approx(3.0 * 0.5)  # 3 half-edges
    assert main(["tradeoff", str(cfg), "--out", str(tmp_path / "out"), "-q"]) == 0
    doc = json.loads((tmp_path / "out" / "tradeoff.json").read_text())
    blob = [r for r in doc["rows"] if r["scene"] == "blob"]
    assert len(blob) == 2 and all(r["group"] == "grid" for r in blob)  # no brick-16 variant of a file
    assert any(r["scene"] == "torus" and r.get("varied") == "brick" for r in doc["rows"])
    for r in blob:
        assert (r["brick"], r["max_depth"], r["early_termination"]) == (4, 2, None)
        assert r["nan_pixels"] == 0 and 0 < r["bytes_streamed"] <= r["file_bytes"]
    # the cone tracer at its finest level with fine steps is the dense march of that level
    fine = next(r for r in blob if r["step_factor"] == 0.25)
    assert fine["psnr"] > 45.0
    ref = next(r for r in doc["references"] if r["scene"] == "blob")
    assert ref["dt"] == pytest.approx(1 / 16 / 4)  # a quarter of the finest voxel
    coarse = next(r for r in blob if r["step_factor"] == 4.0)
    assert ref["rmse"] < 0.1 * RMSE_45DB and coarse["rmse"] > 3 * ref["rmse"]  # an error above the reference's own
    bake = next(b for b in doc["bakes"] if b["scene"] == "blob")
    assert bake["file"] == str(tmp_path / "blob.gvo") and bake["bytes"] == (tmp_path / "blob.gvo").stat().st_size


def test_file_scenes_are_checked_before_the_sweep(tmp_path) -> None:
    cfg = tmp_path / "sweep.toml"
    good = build_full_tree(tmp_path / "blob.gvo", _blob, depth=1, res=4)
    damaged = tmp_path / "damaged.gvo"
    damaged.write_bytes(good.read_bytes()[:200])
    cases = [
        ("[scenes.a]\nfile = 'missing.gvo'\n", 2, "scenes.a.file: ", "no such file"),
        ("[scenes.a]\nfile = 'damaged.gvo'\n", 2, "scenes.a.file: ", "damaged.gvo"),
        ("[scenes.a]\nfile = 'blob.gvo'\nmax_depth = 3\n", 3, "unknown key 'scenes.a.max_depth'", "only 'file'"),
        ("[scenes.a]\nfile = 3\n", 2, "'scenes.a.file' must be a path", ""),
    ]
    for text, line, words, more in cases:
        cfg.write_text(text)
        with pytest.raises(GvInputError) as err:
            load_config(cfg)
        message = str(err.value)
        assert message.startswith(f"{cfg}:{line}: ") and words in message and more in message, message
        assert "\n" not in message


def test_the_grid_measures_a_stride_of_one_once() -> None:
    cfg = SweepConfig(
        step_factor=(2.0, 8.0),
        lod_bias=(0.5,),
        opacity_cutoff=(0.99,),
        level_filter=("nearest",),
        subsample=(1, 2),
        subsample_tolerance=(0.1, 0.3),
        subsample_depth_tolerance=(0.05, 0.1),
        subsample_passes=("levels", "single"),
    )
    grid = cfg.grid()
    assert len(grid) == 2 * (1 + 2 * 2 * 2)  # traced once a setting, subsampled with each tolerance pair and passes
    traced = [c for c in grid if c["subsample"] == 1]
    assert all((c["subsample_tolerance"], c["subsample_depth_tolerance"]) == (0.1, 0.05) for c in traced)
    assert all(c["subsample_passes"] == "levels" for c in traced)
    assert len({tuple(c.values()) for c in grid}) == len(grid)
    with pytest.raises(GvInputError, match="subsample_passes: each must be one of"):
        SweepConfig(subsample_passes=("twice",))


def test_split_rays_are_a_knob_of_the_grid() -> None:
    cfg = SweepConfig(step_factor=(2.0,), lod_bias=(0.5,), opacity_cutoff=(0.99,), level_filter=("nearest",))
    assert [c["ray_segments"] for c in cfg.grid()] == [1]
    grid = dataclasses.replace(cfg, ray_segments=(1, 0, 4)).grid()
    assert [c["ray_segments"] for c in grid] == [1, 0, 4]
    with pytest.raises(GvInputError, match=r"ray_segments: each must be in 0..16, got \(1, 17\)"):
        SweepConfig(ray_segments=(1, 17))
    # results written before the knob existed read as whole rays
    old = {k: v for k, v in grid[0].items() if k != "ray_segments"}
    assert knob_values(old) == knob_values(grid[0])


def _small_sweep(tmp_path: Path, name: str, extra: str) -> dict:
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(
        "[sweep]\nwidth = 24\nheight = 16\nviews = [[3.0, 30.0, 35.0]]\nstep_factor = [2.0]\nlod_bias = [0.5]\n"
        "opacity_cutoff = [0.99]\nlevel_filter = ['nearest']\nfilter = ['sw']\ncache_mb = [256.0]\nbrick = [8]\n"
        f"max_depth = [3]\nearly_termination = [true]\nframes = 1\nreference_dt = 0.005\n{extra}"
        "[scenes.torus]\nmax_depth = 3\n[scenes.torus.noise]\noctaves = 4\n"
    )
    assert main(["tradeoff", str(cfg), "--out", str(tmp_path / name), "-q"]) == 0
    return json.loads((tmp_path / name / "tradeoff.json").read_text())


def test_sweep_with_sampled_references(tmp_path) -> None:
    """Sampling every covered pixel gives the whole reference's errors; a smaller sample gives
    an interval, kept in reference_dir (beside the configuration) for the next sweep."""
    whole = _small_sweep(tmp_path, "whole", "")
    every = _small_sweep(tmp_path, "every", "reference_pixels = 384\n")
    (w,), (e,) = whole["rows"], every["rows"]
    assert e["psnr"] == pytest.approx(w["psnr"], abs=1e-9) and e["rmse"] == pytest.approx(w["rmse"], rel=1e-9)
    assert e["psnr_low"] == e["psnr"] == e["psnr_high"] and e["sampled"] == e["covered"] < 384
    part = _small_sweep(tmp_path, "part", "reference_pixels = 60\nreference_dir = 'refs'\n")
    (p,) = part["rows"]
    assert p["sampled"] == 60 and p["psnr_low"] < p["psnr"] < p["psnr_high"]
    assert part["presets"]["fast"]["worst_psnr_low"] == p["psnr_low"]  # the target judged by the low end
    assert part["references"][0]["pixels"] == 60 and part["references"][0]["psnr"] > 45.0
    assert len(list((tmp_path / "refs").glob("reference-*.npz"))) == 1
    assert "low dB" in preset_table(part) and "low dB" not in preset_table(whole)


def test_large_sweeps_need_sampled_references() -> None:
    with pytest.raises(GvInputError, match=r"8\.\.1024 \(up to 4096 with reference_pixels\)"):
        SweepConfig(width=1920, height=1080)
    assert SweepConfig(width=1920, height=1080, reference_pixels=1000).width == 1920
    with pytest.raises(GvInputError, match="pixel_samples > 1 needs the whole reference"):
        SweepConfig(reference_pixels=1000, pixel_samples=2)
    with pytest.raises(GvInputError, match="reference_pixels -1"):
        SweepConfig(reference_pixels=-1)


def test_sampled_reference_of_a_baked_file(tmp_path) -> None:
    """A file scene with reference_pixels: every covered pixel sampled gives the dense march's
    errors, and the default step is a quarter of the file's finest voxel."""
    build_full_tree(tmp_path / "blob.gvo", _blob, depth=2, res=4)
    sweeps = {}
    for name, extra in (("whole", ""), ("every", "reference_pixels = 256\n")):
        cfg = tmp_path / f"{name}.toml"
        cfg.write_text(
            "[sweep]\nwidth = 16\nheight = 16\nviews = [[3.0, 30.0, 35.0]]\nstep_factor = [4.0]\nlod_bias = [0.001]\n"
            "opacity_cutoff = [1.0]\nlevel_filter = ['nearest']\nfilter = ['sw']\ncache_mb = [256.0]\nbrick = [8]\n"
            f"max_depth = [3]\nearly_termination = [true]\nframes = 1\ndensity_scale = 4.0\n{extra}"
            "[scenes.blob]\nfile = 'blob.gvo'\n"
        )
        assert main(["tradeoff", str(cfg), "--out", str(tmp_path / name), "-q"]) == 0
        sweeps[name] = json.loads((tmp_path / name / "tradeoff.json").read_text())
    (w,), (e,) = sweeps["whole"]["rows"], sweeps["every"]["rows"]
    assert e["sampled"] == e["covered"] and e["psnr"] == pytest.approx(w["psnr"], abs=1e-9)
    assert sweeps["every"]["references"][0]["dt"] == pytest.approx(1 / 16 / 4)
