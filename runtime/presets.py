"""Named render presets: ``gv-render --preset fast|balanced|accurate``.

Chosen by measurement, not by guess: ``bench/bench_tradeoff.py`` (the sweep of
pipelines/tradeoff.py) on PoCL, 2-core AMD EPYC, 2026-12-14: torus and nebula hypertextures
baked at depth 6 with 8^3 bricks, three 64x64 views each, a grid of 180 (step factor, LOD
bias, opacity cutoff, level filter) with the software filter, error against the analytic
reference. Each preset is the fastest configuration of the grid whose worst PSNR over both
scenes and all views reaches its target (fast 31 dB, balanced 38 dB, accurate 45 dB); what
the sweep measured for it (render kernel time summed over the 6 views, worst PSNR) is quoted
on its line. Where the quickest few are closer than the sweep's run-to-run spread (about 5 %
on this machine) the preset keeps its settings: in the last sweep (8, 0.7, 0.98) took 20.5 ms
at 31.00 dB and (8, 0.6, 0.95) 21.0 ms at 31.17 dB against the fast preset's 21.6 ms at
31.15 dB, which was the quickest of the three sweeps before. The accuracy needs a bake deep
enough for the view: at depth 5 the accurate preset gave 43.96 dB on the torus.

Adaptive subsampling (runtime/subsample.py) was added to the grid on 2026-12-16; the
suite's sweep (``bench/bench_tradeoff.py --grid-only``: the 180 points above, each traced at
every pixel and subsampled 4 / 0.3 / 10 %, 360 points) picked the fast preset, (8, 0.5, 0.98,
nearest) subsampled, in both of its runs: 12.99 ms at 31.10 dB (torus 31.10, nebula 32.79)
on 2026-12-17, and 9.18 ms after the listed rays were spread over the CPU's threads (render.cl,
GV_SPREAD_LIST), against 63.82 ms for the accurate preset in that run: 6.95x (torus 6.21x,
nebula 7.65x), with 10x fewer march steps. The same settings at cutoff 0.995 took 10.15 ms at
31.11 dB; the smaller subsampling grid without cutoff 0.98 (bench/tradeoff_subsample.toml,
168 points) had picked them. On a 2-core AMD Zen 5 with Debian's PoCL 3.1 (2026-12-20) the
sweep picked (4, 0.6, 0.98, nearest) subsampled, 6.96 ms against these settings' 9.67 ms;
timed against each other in five alternated rounds they took 8.88 and 8.00 ms (medians), within
the spread, so the preset keeps its settings (bench/RESULTS.md). Nothing subsampled reaches
45 dB, nor is the balanced preset subsampled. Subsampling pays more with the image size
(docs/GUIDE.md, bench/bench_subsample.py).

The brick filter of every preset is "auto": the software filter the sweep used on CPUs, 3D
images on GPUs, where the same settings measured the same errors to 0.01 dB with NVIDIA's 8-bit
filter weights and took 4-14 % less time (H100, bench/tradeoff_filters.toml and
bench/bench_presets.py --filters auto,sw; bench/RESULTS.md).

A preset sets the step factor, LOD bias, opacity cutoff, level filter, subsampling and filter; options
given on the command line before or after ``--preset`` keep their value (an option explicitly
set to its default cannot be told apart from an unset one, and takes the preset's value).
The sweep ran on a CPU. On a GPU a pass that does not fill the device lasts about as long as
its longest ray, so there a subsampled frame traces its listed pixels in one pass
(``subsample_passes = "auto"``) and the fast preset sets ``subsample_fit``, which traces a
frame too small to fill the device at every pixel (runtime/subsample.py): on an H100 or H200
traced up to 576x576, subsampled from 640x640 on. There it is 2.5-2.7x quicker than the
accurate preset at 64x64, 1.6-1.9x at 512x512, 2.7-3.3x at 1920x1080 and 5.0-6.3x at
3840x2160 (bench/RESULTS.md); since descents restart from the ray's path (render.cl), which
made the accurate preset 7-8 % quicker at those sizes, 2.6-3.2x and 4.9-6.1x. The same sweep
on an H100 (bench/tradeoff_gpu.toml) picked (2, 0.7, 0.98, nearest) traced for fast,
2.9-3.1x the accurate preset's speed at 64x64; the
presets keep the CPU sweep's settings, whose errors the H100 measured the same to 0.02 dB.

Every preset sets ``ray_segments`` "auto" (0): where a pass has too few rays to fill a GPU,
each ray is traced as up to 8 segments side by side (runtime/segments.py; CPUs trace whole
rays, so the sweep's figures above stand). On an H200 the accurate preset's 64x64 views then
took 0.244 / 0.302 ms (torus / nebula) against 0.561 / 0.685 whole, at 45.35 / 49.19 dB; the
fast preset's 0.192 / 0.213 against 0.242 / 0.268, and 1.302 / 1.161 against 1.438 / 1.312 ms at
1920x1080, where its listed pass is split. From 512x512 up no pass of the accurate preset is
split. Fast over accurate on the H200, every preset split: 1.26 / 1.36x at 64x64, 2.83 / 3.57x
at 1920x1080, 5.25 / 6.31x at 3840x2160; with a subsampled frame's levels filled in one launch
(runtime/subsample.py), 1.29 / 1.39x, 2.95 / 3.71x and 5.43 / 6.57x (bench/RESULTS.md). Since a
GPU draws each frame with a build for its settings (runtime/specialize.py: 80 registers where
the one build held 127), the accurate preset's frames that fill the device are 17-19 % quicker
and the fast preset's 1-5 %: 1.33 / 1.39x at 64x64, 2.52 / 3.12x at 1920x1080 and 4.71 / 5.67x
at 3840x2160 (H200, 2026-12-23). With the fills of a subsampled frame taking tiles of 32 pixels
a work group and a level's cells a kind at a time (kernels/render_fill.cl: 0.75 -> 0.42 ms at
3840x2160), 2.56 / 3.06x at 1920x1080 and 5.23 / 6.34x at 3840x2160 (H200, 2026-12-24).

At large frames a pixel is finer than the bakes' finest voxel, and every preset errs far less
than its target: against the analytic references at sampled pixels (pipelines/reference_sample.py,
H200) the fast preset measures 45.3-46.7 dB from 1920x1080 to 3840x2160 and the accurate one
54.8-56.6 dB; on PoCL at 512x512, 41.6 / 43.8 dB and 52.5 / 54.0 dB, fast 11.8-12.5x quicker.
Swept at 1920x1080 and 3840x2160 on the GPU (bench/tradeoff_gpu_1080.toml, _4k.toml), the
fastest 45-dB configuration is subsampled too, and the fastest 31-dB one is only 1.3-1.7x
quicker than it: the trade there is bound by each pass's longest ray, not by the settings.
"""

from __future__ import annotations

import argparse

from gv.errors import GvInputError

PRESETS: dict[str, dict[str, object]] = {
    # 9.18 ms, 31.10 dB (torus 31.10, nebula 32.79) in the suite's sweep, accurate 63.82 ms
    "fast": {
        "step_factor": 8.0,
        "lod_bias": 0.5,
        "opacity_cutoff": 0.98,
        "level_filter": "nearest",
        "subsample": 4,
        "subsample_tolerance": 0.3,
        "subsample_depth_tolerance": 0.1,
        "subsample_fit": True,  # on GPUs subsampling pays only where the frame fills the device
        "ray_segments": 0,  # split where a pass cannot fill a GPU (whole rays on CPUs)
        "filter": "auto",
    },
    # 42.5 ms, 38.20 dB (torus 38.20, nebula 41.22)
    "balanced": {
        "step_factor": 8.0,
        "lod_bias": 0.25,
        "opacity_cutoff": 0.98,
        "level_filter": "nearest",
        "ray_segments": 0,
        "filter": "auto",
    },
    # 67.0 ms, 45.22 dB (torus 45.22, nebula 48.66); in the suite's sweep 63.82 ms, 6.95x the
    # time of fast (torus 6.21x, nebula 7.65x). At these 1-15 ms views the ratio moves from run
    # to run; the march steps, which do not, are 10x fewer for fast on both scenes
    # (bench/RESULTS.md)
    "accurate": {
        "step_factor": 2.0,
        "lod_bias": 0.25,
        "opacity_cutoff": 0.995,
        "level_filter": "nearest",
        "ray_segments": 0,
        "filter": "auto",
    },
}


def preset(name: str) -> dict[str, object]:
    if name not in PRESETS:
        raise GvInputError(f"unknown preset {name!r} (one of {', '.join(PRESETS)})")
    return dict(PRESETS[name])


class PresetAction(argparse.Action):
    """``--preset NAME``: the preset's values for the options still at their defaults."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        setattr(namespace, self.dest, values)
        for key, value in preset(str(values)).items():
            if getattr(namespace, key, None) == parser.get_default(key):
                setattr(namespace, key, value)
        # options that come later on the command line are parsed after this and overwrite it;
        # options that came earlier differ from their defaults and were kept above
