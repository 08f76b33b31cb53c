#!/usr/bin/env bash
# One call on the GPU machine: set up (bench/gpu-env.sh), check the kernels on the NVIDIA
# device with the tests that need no OpenVDB/Embree/OpenGL, then run the benchmark suite and
# print its table last. Results go to $OUT (or ./gpu-results) as JSON.
#   bash bench/gpu-run.sh [bench names...]     (default: the whole suite)
# GV_BENCH_ARGS passes more options to bench/run_all.py, shell-quoted, e.g.
# '--budget 420 --limit 150 --extra "tradeoff=--quick"' (the whole suite at its full sizes takes longer
# than one 10-minute device call).
here=$(cd "$(dirname "$0")/.." && pwd)
source "$here/bench/gpu-env.sh"
out=${OUT:-$here/gpu-results}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
python3 -m gv.pipelines.cli_render devices
GV_TEST_FILES=${GV_TEST_FILES:-"tests/test_device.py tests/test_depth.py tests/test_noise.py tests/test_hypertexture.py tests/test_render_known.py tests/test_render_reference.py tests/test_render_cache.py tests/test_empty_runs.py tests/test_refinement.py tests/test_instances.py"}
# the GL texture slots need the GL loaders of .gl/ (bench/fetch-gpu-wheels.sh), carried with .wheels/
skip="not default_is_pocl"
[ -d "$here/.gl" ] || skip="$skip and not gl_texture"
# shellcheck disable=SC2086
timeout 300 python3 -m pytest -q -p no:cacheprovider -k "$skip" $GV_TEST_FILES 2>&1 | tail -25 | tee "$out/tests.txt"
only=()
[ $# -gt 0 ] && only=(--only "$@")
eval "more=(${GV_BENCH_ARGS:-})"
python3 "$here/bench/run_all.py" --device nvidia --json "$out/bench.json" "${more[@]}" "${only[@]}" 2>&1 | tee "$out/bench.txt"
