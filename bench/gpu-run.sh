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
# the tests of tests/conftest.py's GPU_FILES (GV_TEST_FILES: only these files of them)
# shellcheck disable=SC2086
timeout 300 python3 -m pytest -q -p no:cacheprovider -p gv.testing --gpu-selection ${GV_TEST_FILES:-} 2>&1 | tail -25 | tee "$out/tests.txt"
only=()
[ $# -gt 0 ] && only=(--only "$@")
eval "more=(${GV_BENCH_ARGS:-})"
python3 "$here/bench/run_all.py" --device nvidia --json "$out/bench.json" "${more[@]}" "${only[@]}" 2>&1 | tee "$out/bench.txt"
