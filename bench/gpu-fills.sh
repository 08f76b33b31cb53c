#!/usr/bin/env bash
# One device call on the fast preset's large frames: its fills with tiles of 16 and of 32
# pixels a work group, and first passes of stride 4 and 8, pass by pass (bench_subsample.py);
# then the presets as committed and with both variants, the variant judged against the
# carried references (.refs/). Results under $OUT.
#   bash bench/gpu-fills.sh    (after bench/fetch-gpu-wheels.sh here; carry .wheels, .refs)
here=$(cd "$(dirname "$0")/.." && pwd)
out=${OUT:-$here/gpu-results}
refs=${GV_REFS:-$here/.refs}
mkdir -p "$out" "$refs"
source "$here/bench/gpu-env.sh"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
timeout 90 python3 -m pytest -q -p no:cacheprovider "$here/tests/test_subsample.py" 2>&1 | tail -2
for tile in 16 32; do
    echo "== fills: tiles of $tile"
    timeout "${GV_SUBSAMPLE_S:-110}" python3 "$here/bench/bench_subsample.py" --device nvidia \
        --sizes "${GV_SIZES:-2560x1440,3840x2160}" --subsample 4,8 --tolerance 0.3 --depth-tolerance 0.1 \
        --passes single --frames 3 --fill-tile "$tile" --json "$out/subsample_$tile.json" 2>&1 | grep -E "ms|quicker"
done
echo "== presets as committed"
timeout "${GV_PRESETS_S:-120}" python3 "$here/bench/bench_presets.py" --device nvidia --sizes 1920x1080,3840x2160 \
    --frames 5 --json "$out/presets_base.json" 2>&1 | grep -E "^ *(torus|nebula) [0-9x]+ +(fast|accurate) |quicker"
echo "== presets, tiles of 32, stride 8 where its first pass has ${GV_COARSER:-900} rays a unit"
timeout "${GV_PRESETS_S:-150}" python3 "$here/bench/bench_presets.py" --device nvidia --sizes 1920x1080,3840x2160 \
    --frames 5 --fill-tile 32 --coarser-first-pass "${GV_COARSER:-900}" --reference-pixels 16384 \
    --reference-dir "$refs" --jobs "$(nproc)" --json "$out/presets_variant.json" 2>&1 |
    grep -E "^ *(torus|nebula) [0-9x]+ +(fast|accurate) |quicker|dB"
