#!/usr/bin/env bash
# One device call for the presets at large frames: each preset timed and judged against the
# analytic reference at 16,384 sampled pixels a view (bench/bench_presets.py
# --reference-pixels; samples marched beforehand and carried in .refs/ are reused, missing ones
# are marched there on every core and come back under $OUT/refs), then the fast preset traced
# against one listed pass at sizes about subsample_fit's threshold (3,400 pixels a compute
# unit, set from this call's first run). Results under $OUT.
#   bash bench/gpu-large-frames.sh    (after bench/fetch-gpu-wheels.sh here; carry .wheels, .refs)
here=$(cd "$(dirname "$0")/.." && pwd)
source "$here/bench/gpu-env.sh"
out=${OUT:-$here/gpu-results}
refs=${GV_REFS:-$here/.refs}
mkdir -p "$out" "$refs"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
timeout "${GV_PRESETS_S:-400}" python3 "$here/bench/bench_presets.py" --device nvidia \
    --sizes "${GV_SIZES:-512x512,1920x1080,2560x1440,3840x2160}" --frames 5 --reference-pixels 16384 \
    --reference-dir "$refs" --jobs "$(nproc)" --json "$out/presets.json" 2>&1 | tee "$out/presets.txt"
cp -r "$refs" "$out/refs"
timeout "${GV_SUBSAMPLE_S:-120}" python3 "$here/bench/bench_subsample.py" --device nvidia \
    --sizes "${GV_THRESHOLD_SIZES:-640x640,704x704,768x768,832x832}" --subsample 4 --passes single \
    --tolerance 0.3 --depth-tolerance 0.1 --json "$out/subsample.json" 2>&1 | tee "$out/subsample.txt"
