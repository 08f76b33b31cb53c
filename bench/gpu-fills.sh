#!/usr/bin/env bash
# One device call on the fast preset's large frames, pass by pass (bench_subsample.py): with
# GV_BASE=DIR (an export of another commit, carried too) that commit's first, then this one's
# with each fill tile of GV_TILES and each of GV_SEGMENT_ITEMS (work items a compute unit for
# split rays; "default" the default), then the presets at 1920x1080 and 3840x2160, judged against
# the carried references (.refs/) with GV_REFERENCES=1. Results under $OUT.
#   bash bench/gpu-fills.sh    (after bench/fetch-gpu-wheels.sh here; carry .wheels, .refs)
here=$(cd "$(dirname "$0")/.." && pwd)
out=${OUT:-$here/gpu-results}
refs=${GV_REFS:-$here/.refs}
mkdir -p "$out" "$refs"
source "$here/bench/gpu-env.sh"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
timeout 90 python3 -m pytest -q -p no:cacheprovider -p gv.testing --gpu-selection "$here/tests/test_subsample.py" 2>&1 | tail -2
sizes=${GV_SIZES:-1920x1080,3840x2160}
subsample() {  # bench_subsample.py of the checkout $1, label $2, extra options after
    local root=$1 label=$2
    shift 2
    echo "== $label"
    timeout "${GV_SUBSAMPLE_S:-110}" python3 "$root/bench/bench_subsample.py" --device nvidia --sizes "$sizes" \
        --subsample "${GV_STRIDES:-4}" --tolerance 0.3 --depth-tolerance 0.1 --passes single --frames 5 \
        --json "$out/subsample_$label.json" "$@" 2>&1 | grep -E "ms|quicker"
}
if [ -n "${GV_BASE:-}" ]; then
    (source "$GV_BASE/bench/gpu-env.sh" && subsample "$GV_BASE" base)
    source "$here/bench/gpu-env.sh"
fi
for tile in ${GV_TILES:-32}; do
    for items in ${GV_SEGMENT_ITEMS:-default}; do
        [ "$items" = default ] && items=
        subsample "$here" "tile${tile}${items:+_items$items}" --fill-tile "$tile" ${items:+--segment-items "$items"}
    done
done
echo "== presets"
ref_args=()
[ -n "${GV_REFERENCES:-}" ] && ref_args=(--reference-pixels 16384 --reference-dir "$refs" --jobs "$(nproc)")
timeout "${GV_PRESETS_S:-150}" python3 "$here/bench/bench_presets.py" --device nvidia --sizes "$sizes" \
    --frames 5 "${ref_args[@]}" ${GV_PRESET_ARGS:-} --json "$out/presets.json" 2>&1 |
    grep -E "^ *(torus|nebula) [0-9x]+ +(fast|accurate) |quicker"
