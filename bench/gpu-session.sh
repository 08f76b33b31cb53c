#!/usr/bin/env bash
# Everything the GPU machine is needed for: kernels checked on the NVIDIA device by the tests
# that need no OpenVDB/Embree/OpenGL, then every benchmark at its full size, each under its own
# time limit so that a slow one cannot eat the others' share. All steps take longer than one
# 10-minute device call: name the steps of each call (H100, 2026-12-14: tests 25 s (H200, 2026-12-16: 28 s), presets 71 s,
# instancing 25 s, filters ~140 s, the 180-point grid 306 s).
# The log and a tarball of the JSON results go to $OUT (or ./gpu-results).
#   bash bench/gpu-session.sh [step names...]   (default: all; names as in the log)
here=$(cd "$(dirname "$0")/.." && pwd)
source "$here/bench/gpu-env.sh"
out=${OUT:-$here/gpu-results}
res=/tmp/gv-results
mkdir -p "$out" "$res"
export PYTHONUNBUFFERED=1
keep() { tar czf "$out/results.tgz" -C "$res" .; }
only=" $* "
step() {  # step SECONDS NAME COMMAND...
    local limit=$1 name=$2; shift 2
    [ "$only" = "  " ] || [[ "$only" == *" $name "* ]] || return 0
    echo "== $name (limit ${limit}s)"
    local t0=$SECONDS
    timeout "$limit" "$@"; local rc=$?
    echo "== $name: rc=$rc in $((SECONDS - t0))s"
    keep
}
{
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$res/gpu.txt"
python3 -m gv.pipelines.cli_render devices
# the tests of tests/conftest.py's GPU_FILES (GV_TEST_FILES: only these files of them)
# shellcheck disable=SC2086
step "${GV_TESTS_S:-150}" tests python3 -m pytest -q -p no:cacheprovider -p gv.testing --gpu-selection ${GV_TEST_FILES:-}
cd "$here/bench" || exit 1
step 40 render python3 bench_render.py --device nvidia --frames 20 --json "$res/render.json"
# work-group shapes of the render kernel (the renderer's default is 8x8)
step 60 local python3 bench_render.py --device nvidia --frames 10 --filters hw --sizes 512x512,1920x1080 \
    --local 8x8,16x8,8x16,32x4,16x16 --json "$res/local.json"
step 45 noise python3 bench_noise.py --device nvidia --json "$res/noise.json"
step 60 bake python3 bench_bake.py --device nvidia --json "$res/bake.json"
step 60 instancing python3 bench_instancing.py --device nvidia --json "$res/instancing.json"
step 30 instancing_torus python3 bench_instancing.py --device nvidia --object torus --counts 1,27 \
    --json "$res/instancing_torus.json"
for name in fast accurate; do
    step 30 "instancing_torus_$name" python3 bench_instancing.py --device nvidia --object torus --counts 1,27 \
        --preset "$name" --json "$res/instancing_torus_$name.json"
done
step 40 io_slots python3 bench_io_slots.py --device nvidia --json "$res/io_slots.json"
step "${GV_TRADEOFF_S:-550}" tradeoff python3 bench_tradeoff.py --device nvidia --json "$res/tradeoff.json"
# adaptive subsampling of the fast preset's settings, against them traced at every pixel
step 200 subsample python3 bench_subsample.py --device nvidia --sizes 64x64,512x512,1920x1080 \
    --subsample 2,4,8 --tolerance 0.3 --depth-tolerance 0.1 --json "$res/subsample.json"
# the same for the fast preset's stride alone (a shorter call)
step 90 subsample4 python3 bench_subsample.py --device nvidia --sizes 64x64,512x512,1920x1080 \
    --subsample 4 --tolerance 0.3 --depth-tolerance 0.1 --json "$res/subsample4.json"
# (with and without empty runs: `--empty-runs on,off`, H200 2026-12-16 in bench/RESULTS.md)
step 100 presets python3 bench_presets.py --device nvidia --sizes 64x64,512x512,1920x1080 --json "$res/presets.json"
# zero-block jumps (off on GPUs since 2026-12-14, when they were tried at every step length)
step 150 presets_zero python3 bench_presets.py --device nvidia --sizes 512x512,1920x1080 --zero-blocks off,on \
    --json "$res/presets_zero.json"
step 240 filters python3 -m gv.pipelines.cli_render tradeoff tradeoff_filters.toml --device nvidia --out "$res/filters"
step 30 upload python3 bench_upload.py --device nvidia --json "$res/upload.json"
# the grid that picks the presets, without the bake/filter/cache variants (a shorter call;
# 360 points since subsampling joined it: give it a call of its own)
step "${GV_GRID_S:-560}" tradeoff_grid python3 bench_tradeoff.py --device nvidia --grid-only --json "$res/tradeoff_grid.json"
} 2>&1 | tee "$out/log.txt"
