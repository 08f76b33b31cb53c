#!/usr/bin/env bash
# One device call for the trade-off on a GPU: where adaptive subsampling's time goes at each
# image size (bench/bench_subsample.py, its passes split), then the presets' corner of the
# sweep against the analytic references (bench/tradeoff_gpu.toml). Results under $OUT.
#   bash bench/gpu-tradeoff.sh        (after bench/fetch-gpu-wheels.sh here; carry .wheels)
here=$(cd "$(dirname "$0")/.." && pwd)
source "$here/bench/gpu-env.sh"
out=${OUT:-$here/gpu-results}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
timeout "${GV_SUBSAMPLE_S:-200}" python3 "$here/bench/bench_subsample.py" --device nvidia \
    --sizes "${GV_SIZES:-64x64,512x512,1024x1024,1920x1080,3840x2160}" --subsample 2,4 --tolerance 0.3 \
    --depth-tolerance 0.1 --json "$out/subsample.json" 2>&1 | tee "$out/subsample.txt"
timeout "${GV_SWEEP_S:-330}" python3 -m gv.pipelines.cli_render tradeoff "$here/bench/tradeoff_gpu.toml" --device nvidia \
    --out "$out/tradeoff_gpu" 2>&1 | tee "$out/tradeoff.txt" | grep -v " grid "
