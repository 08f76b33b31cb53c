#!/usr/bin/env bash
# One device call for split rays (runtime/segments.py): the tests that draw with them on the
# GPU; with GV_BASE=DIR (an export of another commit, carried too), that commit's presets
# first, the baseline of the whole rays' speed; the presets as they are (GV_SEGMENTS=1,0: each
# with whole rays and with ray_segments "auto") at the sweep's size and at large frames, judged
# against the analytic references at 16,384 sampled pixels a view (carried in .refs/; missing
# ones are marched there); then "auto" (or GV_ITEMS_SEGMENTS) with other work items a compute
# unit (GV_ITEMS), the fast preset's passes timed one by one with each of GV_BREAKDOWN's work
# items, the compiler's report (GV_REPORT=1) and the sweep of GV_SWEEP (a configuration under
# bench/). Results under $OUT.
#   bash bench/gpu-segments.sh    (after bench/fetch-gpu-wheels.sh here; carry .wheels, .refs)
here=$(cd "$(dirname "$0")/.." && pwd)
out=${OUT:-$here/gpu-results}
refs=${GV_REFS:-$here/.refs}
mkdir -p "$out" "$refs"
sizes=${GV_SIZES:-64x64,512x512,1920x1080,3840x2160}
source "$here/bench/gpu-env.sh"  # installs the carried wheels, which the baseline's set-up then finds
if [ -n "${GV_BASE:-}" ]; then
    (source "$GV_BASE/bench/gpu-env.sh" && timeout "${GV_BASE_S:-150}" python3 "$GV_BASE/bench/bench_presets.py" \
        --device nvidia --sizes "${GV_BASE_SIZES:-$sizes}" --frames 5 --json "$out/base.json" 2>&1 |
        tee "$out/base.txt")
    source "$here/bench/gpu-env.sh"  # this checkout's gv again
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
timeout "${GV_TESTS_S:-120}" python3 -m pytest -q -p no:cacheprovider -p gv.testing --gpu-selection "$here/tests/test_segments.py" \
    "$here/tests/test_subsample.py" "$here/tests/test_render_known.py" 2>&1 | tail -4 | tee "$out/tests.txt"
timeout "${GV_PRESETS_S:-330}" python3 "$here/bench/bench_presets.py" --device nvidia --sizes "$sizes" \
    ${GV_SEGMENTS:+--ray-segments "$GV_SEGMENTS"} --frames 5 --reference-pixels 16384 --reference-dir "$refs" \
    --jobs "$(nproc)" --json "$out/presets.json" 2>&1 | grep -v "^reference" | tee "$out/presets.txt"
for items in ${GV_ITEMS:-}; do
    timeout "${GV_MORE_S:-120}" python3 "$here/bench/bench_presets.py" --device nvidia \
        --sizes "${GV_MORE_SIZES:-64x64,1920x1080}" --ray-segments "${GV_ITEMS_SEGMENTS:-0}" \
        --segment-items "$items" --frames 5 --json "$out/presets-items-$items.json" 2>&1 |
        grep -v "^reference" | tee "$out/presets-items-$items.txt"
done
for items in ${GV_BREAKDOWN:-}; do  # the fast preset's passes, one by one
    timeout "${GV_MORE_S:-120}" python3 "$here/bench/bench_subsample.py" --device nvidia \
        --sizes "${GV_BREAKDOWN_SIZES:-1920x1080}" --subsample 4 --passes single --tolerance 0.3 \
        --depth-tolerance 0.1 --segment-items "$items" --json "$out/passes-items-$items.json" 2>&1 |
        tee "$out/passes-items-$items.txt"
done
[ -n "${GV_REPORT:-}" ] && timeout 120 python3 "$here/bench/kernel_report.py" --device nvidia --report-only \
    --out "$out" 2>&1 | tee "$out/kernel-report.txt"
if [ -n "${GV_SWEEP:-}" ]; then
    timeout "${GV_SWEEP_S:-240}" python3 -m gv.pipelines.cli_render tradeoff "$here/$GV_SWEEP" --device nvidia \
        --out "$out/sweep" 2>&1 | grep -v " grid " | tee "$out/sweep.txt"
fi
