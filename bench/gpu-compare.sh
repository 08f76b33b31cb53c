#!/usr/bin/env bash
# One GPU call that measures this checkout against an older commit, side by side on one
# machine: the tests of tests/conftest.py's GPU_FILES on the NVIDIA device, then each
# benchmark run by the old code and by this code in turn. The old code is an export of a
# commit into the git-ignored .old/ (`rm -rf .old && mkdir .old && git archive COMMIT | tar -x -C .old`),
# carried with .wheels/ (bench/fetch-gpu-wheels.sh).
#   bash bench/gpu-compare.sh [step names...]    (default: all; names as in the log)
# The log goes to $OUT (or ./gpu-results), with each step's exit code and seconds last.
here=$(cd "$(dirname "$0")/.." && pwd)
source "$here/bench/gpu-env.sh"
old=${GV_OLD:-$here/.old}
[ -d "$old/gv" ] && gv_mirror "$old" /tmp/gvold
wip=${GV_WIP:-$here/.wip}  # optional: a third tree (work in progress) for the render steps
[ -d "$wip/gv" ] && gv_mirror "$wip" /tmp/gvwip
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
old_py=(env PYTHONPATH=/tmp/gvold:/tmp/gvpy python3)  # the old code's interpreter (timeout runs it)
have_old() { [ -d /tmp/gvold ]; }
wip_py=(env PYTHONPATH=/tmp/gvwip:/tmp/gvpy python3)
have_wip() { [ -d /tmp/gvwip ]; }
{
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
step "${GV_TESTS_S:-150}" tests python3 -m pytest -q -p no:cacheprovider -p gv.testing --gpu-selection
cd "$here/bench" || exit 1
have_old && step 30 bake_old "${old_py[@]}" "$old/bench/bench_bake.py" --device nvidia --resolution 512
step 30 bake python3 bench_bake.py --device nvidia --resolution 512
step 70 bake_2048 python3 bench_bake.py --device nvidia --resolution 2048
step 40 bake_closeup python3 bench_bake.py --device nvidia --for-scene closeup_torus.toml
have_old && step 25 render_old "${old_py[@]}" "$old/bench/bench_render.py" --device nvidia --frames 20 --filters hw
step 25 render python3 bench_render.py --device nvidia --frames 20 --filters hw
have_wip && step 30 render_wip "${wip_py[@]}" "$wip/bench/bench_render.py" --device nvidia --frames 20 --filters hw
step 80 out_of_core python3 bench_out_of_core.py --device nvidia --size 1920x1080
step 45 forest python3 bench_instancing.py --device nvidia --counts 1000000 --object torus --depth 5 \
    --cache-mb 1024 --frames 10
if [ -n "${GV_PRESETS:-}" ]; then  # the presets too (a longer call)
    have_old && step 35 presets_old "${old_py[@]}" "$old/bench/bench_presets.py" --device nvidia --sizes 1920x1080 --frames 5
    step 35 presets python3 bench_presets.py --device nvidia --sizes 1920x1080 --frames 5
fi
echo "== summary"
printf '%s\n' "${summary[@]}"
} 2>&1 | tee "$out/log.txt"
