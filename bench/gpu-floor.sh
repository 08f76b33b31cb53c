#!/usr/bin/env bash
# One device call on what bounds a pass that does not fill the GPU: the render kernel's
# compiler report and machine code (its size, from NVIDIA's PTX through ptxas and cuobjdump),
# the time of each of the fast preset's passes against max_steps at GV_SIZES (1920x1080 and
# 3840x2160), then, where Nsight Compute can see OpenCL launches, its warp-state report of the
# render launches of one fast frame at 1920x1080; with GV_BASE, another commit's presets, and
# with GV_VARIANTS, build options against each other. Results under $OUT.
#   bash bench/gpu-floor.sh    (after bench/fetch-gpu-wheels.sh here; carry .wheels)
here=$(cd "$(dirname "$0")/.." && pwd)
out=${OUT:-$here/gpu-results}
mkdir -p "$out"
source "$here/bench/gpu-env.sh"
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv,noheader | tee "$out/gpu.txt"
export PATH=$PATH:/usr/local/cuda/bin$(printf ":%s" /opt/nvidia/nsight-compute/*/)
# with GV_BASE=DIR (an export of another commit, carried too), that commit's presets first
if [ -n "${GV_BASE:-}" ]; then
    (source "$GV_BASE/bench/gpu-env.sh" && timeout "${GV_BASE_S:-150}" python3 "$GV_BASE/bench/bench_presets.py" \
        --device nvidia --sizes "${GV_VARIANT_SIZES:-1920x1080}" --frames 5 --json "$out/base.json" 2>&1 |
        grep -E "^ *(torus|nebula) [0-9x]+ +(fast|accurate) |quicker" | sed 's/^/base: /')
    source "$here/bench/gpu-env.sh"
fi
# build options against each other at 1920x1080 (bench/gpu-variants.sh), e.g.
# GV_VARIANTS='"" "-cl-nv-maxrregcount=64"'
if [ -n "${GV_VARIANTS:-}" ]; then
    eval "set -- $GV_VARIANTS"
    OUT=$out GV_SIZES=${GV_VARIANT_SIZES:-1920x1080} bash "$here/bench/gpu-variants.sh" "$@"
fi
timeout 100 python3 "$here/bench/kernel_report.py" --device nvidia --out "$out" --report-only 2>&1 |
    tee "$out/report.txt"
for ptx in render render_split render_specialized render_split_specialized render_fill; do
    [ -f "$out/$ptx.ptx" ] || continue
    if ptxas -arch=sm_90 -v "$out/$ptx.ptx" -o "/tmp/$ptx.cubin" 2>"/tmp/$ptx.ptxas"; then
        n=$(cuobjdump -sass "/tmp/$ptx.cubin" | grep -cE '^\s+/\*[0-9a-f]{4,}\*/')
        echo "$ptx: $n SASS instructions; $(grep -E 'registers|spill' "/tmp/$ptx.ptxas" | tr -s ' ' | tr '\n' ' ')"
    else
        echo "$ptx: ptxas failed: $(tail -2 "/tmp/$ptx.ptxas")"
    fi
done 2>&1 | tee "$out/sass.txt"
rm -f "$out"/*.ptx  # the files that come back are few
timeout "${GV_REPORT_S:-200}" python3 "$here/bench/kernel_report.py" --device nvidia --timing-only \
    --sizes "${GV_SIZES:-1920x1080,3840x2160}" --views 1 --passes --frames 5 2>&1 |
    tee -a "$out/report.txt"
if command -v ncu >/dev/null; then
    python3 "$here/bench/one_frame.py" --device nvidia | tee "$out/frame.txt"
    read -r skip count < <(sed -n 's/^SKIP \([0-9]*\) COUNT \([0-9]*\).*/\1 \2/p' "$out/frame.txt")
    timeout "${GV_NCU_S:-200}" ncu --target-processes all -k regex:render --launch-skip "${skip:-0}" \
        --launch-count "${count:-4}" --section LaunchStats --section Occupancy --section WarpStateStats \
        --section SchedulerStats --section MemoryWorkloadAnalysis -o "$out/ncu" \
        python3 "$here/bench/one_frame.py" --device nvidia >"$out/ncu_run.txt" 2>&1
    tail -5 "$out/ncu_run.txt"
    if [ -f "$out/ncu.ncu-rep" ]; then
        ncu -i "$out/ncu.ncu-rep" --page details --print-units base >"$out/ncu.txt" 2>&1
        grep -E "render|Warp Cycles|Stall|Issued|Eligible|Active Warps|Occupancy|Registers|Duration|Grid Size|Block Size|Hit Rate|Waves" "$out/ncu.txt" | head -150
    fi
fi
