#!/usr/bin/env bash
# The device call of bench/RESULTS.md's latest GPU section, in one 10-minute call: the
# seed's tori first (1 and 27 instances at 1080p, `matched_depth`), then the kernel tests that need
# no OpenVDB/Embree/OpenGL and the suite (most wanted first, within a budget, its table last).
here=$(cd "$(dirname "$0")/.." && pwd)
out=${OUT:-$here/gpu-results}
mkdir -p "$out"
source "$here/bench/gpu-env.sh"
timeout 100 python3 "$here/bench/bench_instancing.py" --device nvidia --object torus --counts 1,27 --frames 10 \
    --json "$out/instancing_torus.json" 2>&1 | tail -6 | tee "$out/instancing_torus.txt"
GV_TEST_FILES=${GV_TEST_FILES:-"tests/test_device.py tests/test_gpu_build.py tests/test_render_known.py tests/test_empty_runs.py tests/test_zero_blocks.py tests/test_subsample.py"} \
GV_BENCH_ARGS=${GV_BENCH_ARGS:-'--budget 330 --limit 170 --extra "presets=--sizes 64x64,512x512,1920x1080,3840x2160" "subsample=--sizes 64x64,512x512,1920x1080,3840x2160 --subsample 2,4 --tolerance 0.3 --depth-tolerance 0.1 --passes levels,single" "tradeoff=--config bench/tradeoff_gpu.toml"'} \
    bash "$here/bench/gpu-run.sh" presets instancing render subsample bake noise upload io_slots tradeoff
