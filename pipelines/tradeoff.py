"""The speed/accuracy trade, measured: every knob against a reference, and presets drawn from it.

Configuration: pipelines/sweep_config.py (SweepConfig, the scenes, the TOML file).

Method. Each scene is baked once per bake variant (brick, max depth, octave early termination).
The grid is every (step factor, LOD bias, opacity cutoff, level filter) on the grid's bake, filter and
cache; the Pareto front and the presets come from it. Then each preset is measured again on
every other value of the other knobs (one knob changed at a time; a brick size is compared at
the same finest voxel size, its depth shifted), so each knob's effect is visible at three
points of the trade. A measurement is one fresh renderer converged from cold
(bytes streamed = bytes read from the file on the way), then ``frames`` warm frames: the frame
time is the best device time of the render kernel. Error is against the analytic reference
(pipelines/reference.py, step ``reference_dt`` or a quarter of the finest voxel; for a scene
that is a baked file, FileScene, the dense march of the file's finest level), whose own
step-halving change is reported next to it: a measured error below that would be noise.

With ``reference_pixels`` = n > 0 the reference is marched at n pixels of each view only,
drawn among those whose rays cross the scene's cube, and each frame's errors are estimated
from them (pipelines/reference_sample.py: the pixels outside the cube exactly, the rest with a
95 % interval, ``psnr_low``/``psnr_high``): sweeps of frames too large to march whole. A
preset's target and the goals are then judged by the interval's lower end.

The reference, like the renderer, traces one ray through each pixel's centre. With
``pixel_samples`` = k > 1 the sweep also marches k x k rays a pixel and averages them (the
pixel's mean over its area, pipelines/reference.py pixel_average), reports how far the centre
ray's image is from that mean (``centre_vs_pixel_psnr``: the aliasing of any one-ray image),
and adds each row's errors against the mean (``pixel_psnr``, ``pixel_rmse``,
``pixel_max_error``). Presets are still chosen against the centre ray; the mean tells what
an accuracy above the centre ray's own distance from it is worth to a viewer.

Presets: on the grid, for each configuration, its worst PSNR over scenes and views and its
total frame time; ``accurate`` is the fastest reaching ``accurate_db`` (else the most
accurate), ``fast`` the fastest reaching ``fast_db``, ``balanced`` the fastest reaching
``balanced_db``. Each is on the Pareto front by construction.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gv.pipelines.reference import (
    ReferenceImage,
    image_errors,
    pixel_average,
    reference_gvo,
    reference_hypertexture,
)
from gv.pipelines.reference_sample import ReferenceSample, file_sample, hypertexture_sample
from gv.pipelines.sweep_config import BAKE_KNOBS, OTHER_KNOBS, RENDER_KNOBS, FileScene, SweepConfig, knob_values
from gv.runtime.camera import Camera, orbit
from gv.runtime.settings import RenderSettings
from gv.runtime.view_report import view_report


def pareto_front(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points (time, error) that no other point beats in both, by time."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


@dataclass
class Sweep:
    cfg: SweepConfig
    scenes: dict
    workdir: Path
    ctx: object = None
    log: Callable[[str], None] | None = None
    rows: list[dict] = field(default_factory=list)
    bakes: list[dict] = field(default_factory=list)
    references: list[dict] = field(default_factory=list)
    _files: dict = field(default_factory=dict)
    _refs: dict = field(default_factory=dict)
    _pixel_refs: dict = field(default_factory=dict)

    def _say(self, text: str) -> None:
        if self.log is not None:
            self.log(text)

    def cameras(self, scene: str) -> list[Camera]:
        """The views of a scene: orbits about the origin (hypertextures are centred there), or
        about a file scene's centre with distances in half-edges of its cube."""
        p = self.scenes[scene]
        if not isinstance(p, FileScene):
            return [orbit(d, az, el) for d, az, el in self.cfg.views]
        out = []
        for d, az, el in self.cfg.views:
            cam = orbit(d * p.half_edge, az, el)
            c = np.asarray(p.centre)
            position = tuple(float(v) for v in np.asarray(cam.position) + c)
            out.append(dataclasses.replace(cam, position=position, target=p.centre))
        return out

    def _bake_knobs(self, scene: str, knobs: dict) -> dict:
        """The bake knobs a scene is rendered with: a file scene's are its own."""
        p = self.scenes[scene]
        if isinstance(p, FileScene):
            return knobs | {"brick": p.brick, "max_depth": p.max_depth, "early_termination": None}
        return knobs

    def bake(self, scene: str, brick: int, max_depth: int, early: bool | None) -> Path:
        from gv.tools.hypertexture import bake

        key = (scene, brick, max_depth, early)
        if key not in self._files:
            p = self.scenes[scene]
            if isinstance(p, FileScene):
                self._files[key] = p.file
                self.bakes.append(
                    {"scene": scene, "file": str(p.file), "brick": p.brick, "max_depth": p.max_depth}
                    | {"bytes": p.file.stat().st_size}
                )
                return p.file
            noise = dataclasses.replace(p.noise, check_outside=early, check_inside=early)
            params = dataclasses.replace(p, brick=brick, max_depth=max_depth, noise=noise)
            path = self.workdir / f"{scene}_b{brick}_d{max_depth}_{'et' if early else 'plain'}.gvo"
            summary = bake(self.ctx, params, path)
            d = summary.as_dict()
            self.bakes.append(
                {"scene": scene, "brick": brick, "max_depth": max_depth, "early_termination": early}
                | {k: d[k] for k in ("seconds", "bytes", "bricks", "octaves", "plain_octaves")}
            )
            self._say(f"baked {path.name}: {summary.bricks} bricks in {summary.seconds:.1f} s")
            self._files[key] = path
        return self._files[key]

    def reference(self, scene: str, view: int) -> ReferenceImage | ReferenceSample:
        key = (scene, view)
        if key not in self._refs:
            cfg = self.cfg
            cam = self.cameras(scene)[view]
            t = time.perf_counter()
            if cfg.reference_pixels > 0:
                sample = self._sample_reference(scene, cam)
                h = sample.halving_psnr
                conv, dt = {"psnr": h, "rmse": 10.0 ** (-h / 20.0), "pixels": len(sample.pixels)}, sample.dt
                self._refs[key] = sample
            else:
                ref = self._march_reference(scene, cam, cfg.width, cfg.height, cfg.reference_dt)
                half = self._march_reference(scene, cam, cfg.width, cfg.height, ref.dt / 2)
                # the truth is the dt / 2 image; conv is how much it moved from the dt image
                conv, dt = image_errors(ref.rgba, half.rgba), ref.dt
                self._refs[key] = half  # the finer of the two is the truth
            self.references.append({"scene": scene, "view": view, "dt": dt, "dt_used": dt / 2} | conv)
            self.references[-1]["seconds"] = time.perf_counter() - t
            self._say(f"reference {scene} view {view}: dt {dt:.3g}, halving changes it by {conv['psnr']:.1f} dB")
        return self._refs[key]

    def _sample_reference(self, scene: str, cam: Camera) -> ReferenceSample:
        """The reference at ``reference_pixels`` pixels of the view (pipelines/reference_sample.py),
        of the same field and at the same step as _march_reference's."""
        cfg, p = self.cfg, self.scenes[scene]
        kw = {"pixels": cfg.reference_pixels, "density_scale": cfg.density_scale, "dt": cfg.reference_dt}
        kw["cache_dir"] = cfg.reference_dir or None
        if isinstance(p, FileScene):
            return file_sample(p.file, cam, cfg.width, cfg.height, **kw)
        return hypertexture_sample(self._deepest(p), cam, cfg.width, cfg.height, **kw)

    def _deepest(self, p: Any) -> Any:
        """A hypertexture as its references see it: at the finest voxel of any of its bakes (a
        brick-16 variant keeps the grid's finest voxel)."""
        return dataclasses.replace(p, max_depth=max(self.cfg.max_depth), brick=self.cfg.brick[0])

    def _march_reference(self, scene: str, cam: Camera, width: int, height: int, dt: float | None) -> ReferenceImage:
        """The analytic field of a hypertexture (_deepest), or the finest level of a file."""
        cfg, p = self.cfg, self.scenes[scene]
        if isinstance(p, FileScene):
            return reference_gvo(p.file, cam, width, height, density_scale=cfg.density_scale, dt=dt)
        return reference_hypertexture(self._deepest(p), cam, width, height, density_scale=cfg.density_scale, dt=dt)

    def pixel_reference(self, scene: str, view: int) -> np.ndarray:
        """The pixels' means over k x k rays (k = pixel_samples), at the centre reference's step."""
        key = (scene, view)
        if key not in self._pixel_refs:
            cfg, k = self.cfg, self.cfg.pixel_samples
            centre = self.reference(scene, view)
            assert isinstance(centre, ReferenceImage)  # SweepConfig: pixel_samples needs the whole reference
            t = time.perf_counter()
            fine = self._march_reference(scene, self.cameras(scene)[view], cfg.width * k, cfg.height * k, centre.dt)
            mean = pixel_average(fine.rgba, k)
            entry = next(r for r in self.references if r["scene"] == scene and r["view"] == view)
            entry |= {"pixel_samples": k, "pixel_seconds": time.perf_counter() - t}
            entry |= {f"centre_vs_pixel_{n}": v for n, v in image_errors(centre.rgba, mean).items()}
            self._say(f"pixel mean {scene} view {view}: {k}x{k} rays, the centre ray's image is "
                      f"{entry['centre_vs_pixel_psnr']:.1f} dB from it")  # fmt: skip
            self._pixel_refs[key] = mean
        return self._pixel_refs[key]

    def measure(self, scene: str, knobs: dict, settings: dict) -> list[dict]:
        """One row per view for a configuration: time, error and bytes."""
        from gv.runtime.renderer import Renderer

        cfg = self.cfg
        knobs = self._bake_knobs(scene, knobs)
        path = self.bake(scene, knobs["brick"], knobs["max_depth"], knobs["early_termination"])
        s = RenderSettings(density_scale=cfg.density_scale, **settings)
        out = []
        for view, cam in enumerate(self.cameras(scene)):
            ref = self.reference(scene, view)
            with Renderer(self.ctx, path, cache_mb=knobs["cache_mb"], filter=knobs["filter"]) as r:
                best, cold, last = warm_render_time(r, cam, cfg.width, cfg.height, s, cfg.frames)
                v = view_report(r, cold.history)
            out.append(
                {"scene": scene, "view": view} | knobs | settings
                | {"seconds": best, "frames_to_converge": len(cold.history), "converged": cold.stats.converged}
                | {"rays": last.stats.rays, "steps": last.stats.steps}
                | {"bytes_streamed": v["bytes_read"], "file_bytes": v["file_bytes"]}
                | {k: v[k] for k in ("bricks_resident", "bricks_in_file", "deepest_level_resident")}
                | (ref.errors(last.rgba) if isinstance(ref, ReferenceSample) else image_errors(last.rgba, ref.rgba))
                | self._pixel_errors(scene, view, last.rgba)
                | {"nan_pixels": int(np.count_nonzero(~np.isfinite(last.rgba).all(axis=-1)))}
            )  # fmt: skip
        return out

    def _pixel_errors(self, scene: str, view: int, rgba: np.ndarray) -> dict:
        if self.cfg.pixel_samples == 1:
            return {}
        return {f"pixel_{n}": v for n, v in image_errors(rgba, self.pixel_reference(scene, view)).items()}

    def run(self) -> dict:
        cfg = self.cfg
        grid_knobs = cfg.grid_knobs()
        combos = cfg.grid()
        for scene in self.scenes:
            for i, settings in enumerate(combos):
                rows = self.measure(scene, grid_knobs, settings)
                for row in rows:
                    row["group"] = "grid"
                self.rows += rows
                self._say(f"{scene} grid {i + 1}/{len(combos)} {settings}: {_summary(rows)}")
        presets, configs = choose_presets(self.rows, cfg)
        for knob in OTHER_KNOBS:
            for value in getattr(cfg, knob)[1:]:
                knobs = grid_knobs | {knob: value}
                if knob == "brick":  # compare brick sizes at the same finest voxel size
                    shift = int(round(math.log2(value / grid_knobs["brick"])))
                    knobs["max_depth"] = max(0, grid_knobs["max_depth"] - shift)
                for name, preset in presets.items():
                    for scene in self.scenes:
                        if knob in BAKE_KNOBS and isinstance(self.scenes[scene], FileScene):
                            continue  # a file is baked already
                        settings = {k: preset["settings"][k] for k in RENDER_KNOBS}
                        rows = self.measure(scene, knobs, settings)
                        for row in rows:
                            row["group"], row["preset"], row["varied"] = "variant", name, knob
                        self.rows += rows
                        self._say(f"{scene} {name} with {knob}={value}: {_summary(rows)}")
        return {
            "config": dataclasses.asdict(cfg),
            "grid_knobs": grid_knobs,
            "references": self.references,
            "bakes": self.bakes,
            "rows": self.rows,
            "configurations": configs,
            "presets": presets,
            "goals": goals(self.rows, presets, list(self.scenes)),
        }


def warm_render_time(renderer, camera: Camera, width: int, height: int, settings: RenderSettings, frames: int):
    """(best render-kernel seconds of ``frames`` warm frames, the cold convergence, the last
    frame): how the sweep times a configuration, the same wherever it is timed."""
    cold = renderer.render_until_converged(camera, width, height, settings, max_frames=64)
    best, last = math.inf, cold
    for _ in range(frames):
        last = renderer.render(camera, width, height, settings)
        best = min(best, last.stats.render_s)
    return best, cold, last


def _summary(rows: list[dict]) -> str:
    return f"{1e3 * sum(r['seconds'] for r in rows):.3f} ms, worst {min(r['psnr'] for r in rows):.2f} dB"


def choose_presets(rows: list[dict], cfg: SweepConfig) -> tuple[dict, list[dict]]:
    """The grid's configurations (worst PSNR, total time, Pareto flag) and the three presets."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if r["group"] == "grid":
            groups.setdefault(knob_values(r), []).append(r)
    configs = [
        {"settings": dict(zip(RENDER_KNOBS, key, strict=True)), "seconds": sum(r["seconds"] for r in g)}
        | {"steps": sum(r["steps"] for r in g)}
        | {"worst_psnr": min(r["psnr"] for r in g), "worst_rmse": max(r["rmse"] for r in g)}
        | {"max_error": max(r["max_error"] for r in g), "bytes_streamed": sum(r["bytes_streamed"] for r in g)}
        | ({"worst_pixel_psnr": min(r["pixel_psnr"] for r in g)} if "pixel_psnr" in g[0] else {})
        | ({"worst_psnr_low": min(r["psnr_low"] for r in g)} if "psnr_low" in g[0] else {})
        for key, g in groups.items()
    ]  # fmt: skip
    for i in pareto_front([(c["seconds"], c["worst_rmse"]) for c in configs]):
        configs[i]["pareto"] = True

    def fastest_reaching(db: float) -> dict:
        ok = [c for c in configs if _judged_psnr(c) >= db]
        if ok:
            return min(ok, key=lambda c: c["seconds"]) | {"target_db": db, "target_met": True}
        return max(configs, key=lambda c: c["worst_psnr"]) | {"target_db": db, "target_met": False}

    presets = {
        "fast": fastest_reaching(cfg.fast_db),
        "balanced": fastest_reaching(cfg.balanced_db),
        "accurate": fastest_reaching(cfg.accurate_db),
    }
    knobs = cfg.grid_knobs()
    for p in presets.values():
        p["settings"] = p["settings"] | {"filter": knobs["filter"]}
        p["requires_bake"] = {k: knobs[k] for k in BAKE_KNOBS}
    return presets, configs


def _judged_psnr(c: dict) -> float:
    """The worst PSNR a target is judged by: with sampled references, the lower end of its
    95 % interval (a configuration is said to reach a level only when the sample shows it)."""
    return c.get("worst_psnr_low", c["worst_psnr"])


def goals(rows: list[dict], presets: dict, scenes: list[str]) -> dict:
    """The goals per scene: accurate >= 45 dB, fast >= 30 dB and >= 5x quicker."""
    out = {}
    for scene in scenes:
        per = {}
        for name, p in presets.items():
            key = knob_values(p["settings"])
            g = [r for r in rows if r["group"] == "grid" and r["scene"] == scene and knob_values(r) == key]
            per[name] = {"seconds": sum(r["seconds"] for r in g), "worst_psnr": min(r["psnr"] for r in g)}
            per[name]["steps"] = sum(r["steps"] for r in g)
            if "pixel_psnr" in g[0]:
                per[name]["worst_pixel_psnr"] = min(r["pixel_psnr"] for r in g)
            if "psnr_low" in g[0]:
                per[name]["worst_psnr_low"] = min(r["psnr_low"] for r in g)
        speedup = per["accurate"]["seconds"] / per["fast"]["seconds"]
        out[scene] = per | {
            "speedup_fast_vs_accurate": speedup,
            # the same in march steps: the work the presets do, free of timing noise
            "steps_fast_vs_accurate": per["accurate"]["steps"] / max(per["fast"]["steps"], 1),
            "accurate_45db": _judged_psnr(per["accurate"]) >= 45.0,
            "fast_30db": _judged_psnr(per["fast"]) > 30.0,
            "fast_5x": speedup >= 5.0,
        }
    return out
