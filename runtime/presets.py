"""Named render presets: ``gv-render --preset fast|balanced|accurate``.

Chosen by measurement, not by guess: ``bench/bench_tradeoff.py`` (the sweep of
runtime/tradeoff.py) on PoCL, 2-core AMD EPYC, 2026-12-14: torus and nebula hypertextures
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

Adaptive subsampling (runtime/subsample.py) was added to the grid on 2026-12-16
(``gv-render tradeoff bench/tradeoff_subsample.toml``: steps 2 / 4 / 8, LOD bias 0.25-0.7,
cutoffs 0.95 / 0.995, the nearest level, strides 1 / 2 / 4 at colour tolerance 0.3 and depth
tolerances 2 / 5 / 10 %, 168 points, the same scenes, views and references). Its quickest above
31 dB is the fast preset: (8, 0.5, 0.995, nearest) subsampled 4 / 0.3 / 10 %, 12.98 ms at
31.11 dB, against 21.07 ms at 31.15 dB for the quickest traced at every pixel, (8, 0.7, 0.95)
(the fast preset before); next, (8, 0.7, 0.95) subsampled 2 / 0.3 / 5 %, 13.80 ms at 31.17 dB.
The accurate preset took 69.23 ms in that sweep (fast 5.3x quicker; torus 4.80x, nebula
5.89x); nothing subsampled reaches 45 dB, and the balanced preset of that smaller grid
((8, 0.25, 0.995), 44.31 ms at 38.42 dB) is traced at every pixel too. Subsampling pays more
with the image size (docs/GUIDE.md, bench/bench_subsample.py).

The brick filter of every preset is "auto": the software filter the sweep used on CPUs, 3D
images on GPUs, where the same settings measured the same errors to 0.01 dB with NVIDIA's 8-bit
filter weights and took 4-14 % less time (H100, bench/tradeoff_filters.toml and
bench/bench_presets.py --filters auto,sw; bench/RESULTS.md).

A preset sets the step factor, LOD bias, opacity cutoff, level filter, subsampling and filter; options
given on the command line before or after ``--preset`` keep their value (an option explicitly
set to its default cannot be told apart from an unset one, and takes the preset's value).
The sweep ran on a CPU; the presets' times on GPUs are in bench/RESULTS.md (on an H100 the
fast preset of before subsampling was 2.8-3.1x quicker than the accurate one at 64x64 and
1.6-1.8x at 1920x1080, where every preset samples the finest level and only the step and
cutoff differ; the subsampled one has not been timed on a GPU yet).
"""

from __future__ import annotations

import argparse

from gv.errors import GvInputError

PRESETS: dict[str, dict[str, object]] = {
    # 12.98 ms, 31.11 dB (torus 31.11, nebula 32.91) in the subsampling sweep, accurate 69.23 ms
    "fast": {
        "step_factor": 8.0,
        "lod_bias": 0.5,
        "opacity_cutoff": 0.995,
        "level_filter": "nearest",
        "subsample": 4,
        "subsample_tolerance": 0.3,
        "subsample_depth_tolerance": 0.1,
        "filter": "auto",
    },
    # 42.5 ms, 38.20 dB (torus 38.20, nebula 41.22)
    "balanced": {
        "step_factor": 8.0,
        "lod_bias": 0.25,
        "opacity_cutoff": 0.98,
        "level_filter": "nearest",
        "filter": "auto",
    },
    # 67.0 ms, 45.22 dB (torus 45.22, nebula 48.66); in the subsampling sweep 69.23 ms, 5.3x
    # the time of fast (torus 4.80x, nebula 5.89x), run again 77.09 ms, 6.2x (7.75x, 5.04x):
    # at these 1-15 ms views the ratio moves from run to run; the march steps, which do not,
    # are 10x fewer for fast on both scenes (bench/RESULTS.md)
    "accurate": {
        "step_factor": 2.0,
        "lod_bias": 0.25,
        "opacity_cutoff": 0.995,
        "level_filter": "nearest",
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
