#!/usr/bin/env bash
# One device call comparing build options of the kernels (GV_CL_OPTIONS, gv/cl/programs.py):
# for each variant the render kernel's compiler report (registers, stack, spills) and the
# presets' times. Results under $OUT.
#   bash bench/gpu-variants.sh "" "-cl-nv-maxrregcount=96" "-cl-nv-maxrregcount=64"
here=$(cd "$(dirname "$0")/.." && pwd)
source "$here/bench/gpu-env.sh"
out=${OUT:-$here/gpu-results}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
n=0
for options in "$@"; do
    n=$((n + 1))
    echo "== variant $n: GV_CL_OPTIONS='$options'"
    GV_CL_OPTIONS="$options" timeout 60 python3 "$here/bench/kernel_report.py" --device nvidia --sizes 64x64 \
        --frames 3 2>&1 | grep -E "registers|stack frame|private"
    GV_CL_OPTIONS="$options" timeout "${GV_VARIANT_S:-120}" python3 "$here/bench/bench_presets.py" --device nvidia \
        --sizes "${GV_SIZES:-64x64,512x512,1920x1080,3840x2160}" --frames 5 --json "$out/presets_$n.json" 2>&1 |
        grep -E "^ *(torus|nebula) [0-9x]+ +(fast|accurate) |quicker"
done
