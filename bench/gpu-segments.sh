#!/usr/bin/env bash
# One device call for split rays (runtime/segments.py): the tests that draw with them on the
# GPU, then the presets with whole rays and with ray_segments "auto" (0) at the sweep's size
# and at large frames, judged against the analytic references at 16,384 sampled pixels a view
# (carried in .refs/; missing ones are marched there and come back under $OUT/refs), then other
# segment counts at 1920x1080. Results under $OUT.
#   bash bench/gpu-segments.sh    (after bench/fetch-gpu-wheels.sh here; carry .wheels, .refs)
here=$(cd "$(dirname "$0")/.." && pwd)
source "$here/bench/gpu-env.sh"
out=${OUT:-$here/gpu-results}
refs=${GV_REFS:-$here/.refs}
mkdir -p "$out" "$refs"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
timeout "${GV_TESTS_S:-120}" python3 -m pytest -q -p no:cacheprovider "$here/tests/test_segments.py" \
    "$here/tests/test_subsample.py" "$here/tests/test_render_known.py" 2>&1 | tail -15 | tee "$out/tests.txt"
timeout "${GV_PRESETS_S:-330}" python3 "$here/bench/bench_presets.py" --device nvidia \
    --sizes "${GV_SIZES:-64x64,512x512,1920x1080,3840x2160}" --ray-segments "${GV_SEGMENTS:-1,0}" --frames 5 \
    --reference-pixels 16384 --reference-dir "$refs" --jobs "$(nproc)" --json "$out/presets.json" 2>&1 |
    tee "$out/presets.txt"
cp -r "$refs" "$out/refs"
if [ -n "${GV_MORE_SEGMENTS:-4,16}" ]; then
    timeout "${GV_MORE_S:-120}" python3 "$here/bench/bench_presets.py" --device nvidia \
        --sizes "${GV_MORE_SIZES:-1920x1080}" --ray-segments "${GV_MORE_SEGMENTS:-4,16}" --frames 5 \
        --json "$out/presets-more.json" 2>&1 | tee "$out/presets-more.txt"
fi
