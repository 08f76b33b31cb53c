#!/usr/bin/env bash
# One GPU call that measures this checkout against an older commit, side by side on one
# machine: the tests of tests/conftest.py's GPU_FILES on the NVIDIA device, then each
# benchmark run by the old code and by this code in turn. The old code is an export of a
# commit into the git-ignored .old/ (`rm -rf .old && mkdir .old && git archive COMMIT | tar -x -C .old`),
# carried with .wheels/ (bench/fetch-gpu-wheels.sh).
#   bash bench/gpu-compare.sh [step names...]    (default: all; names as in the log)
# The log goes to $OUT (or ./gpu-results), with a table of the wall times of each step last.
here=$(cd "$(dirname "$0")/.." && pwd)
source "$here/bench/gpu-env.sh"
old=${GV_OLD:-$here/.old}
[ -d "$old/gv" ] && gv_mirror "$old" /tmp/gvold
out=${OUT:-$here/gpu-results}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
only=" $* "
summary=()
step() {  # step SECONDS NAME COMMAND...
    local limit=$1 name=$2; shift 2
    [ "$only" = "  " ] || [[ "$only" == *" $name "* ]] || return 0
    echo "== $name (limit ${limit}s)"
    local t0=$SECONDS
    timeout "$limit" "$@"; local rc=$?
    echo "== $name: rc=$rc in $((SECONDS - t0))s"
    summary+=("$name rc=$rc $((SECONDS - t0))s")
}
old_py() {  # the old code's interpreter set-up, for one command
    PYTHONPATH=/tmp/gvold:/tmp/gvpy python3 "$@"
}
{
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
step "${GV_TESTS_S:-150}" tests python3 -m pytest -q -p no:cacheprovider -p gv.testing --gpu-selection -x
cd "$here/bench" || exit 1
if [ -d /tmp/gvold ]; then
    step 90 bake_old old_py "$old/bench/bench_bake.py" --device nvidia --resolution 512
fi
step 60 bake python3 bench_bake.py --device nvidia --resolution 512
step 150 bake_2048 python3 bench_bake.py --device nvidia --resolution 2048
if [ -d /tmp/gvold ]; then
    step 150 bake_2048_old old_py "$old/bench/bench_bake.py" --device nvidia --resolution 2048
    step 60 render_old old_py "$old/bench/bench_render.py" --device nvidia --frames 20 --filters hw,sw
fi
step 60 render python3 bench_render.py --device nvidia --frames 20 --filters hw,sw
if [ -f bench_out_of_core.py ]; then
    step 240 out_of_core python3 bench_out_of_core.py --device nvidia --size 1920x1080
fi
if [ -d /tmp/gvold ]; then
    step 80 presets_old old_py "$old/bench/bench_presets.py" --device nvidia --sizes 1920x1080 --frames 5
fi
step 80 presets python3 bench_presets.py --device nvidia --sizes 1920x1080 --frames 5
echo "== summary"
printf '%s\n' "${summary[@]}"
} 2>&1 | tee "$out/log.txt"
