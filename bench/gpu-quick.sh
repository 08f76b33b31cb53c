#!/usr/bin/env bash
# The short GPU run (a few minutes of device time): kernels checked on NVIDIA, then the
# render, noise and instancing benchmarks at the target sizes. Each step has a time limit
# so that a slow one cannot eat the others' share; results go to $OUT.
here=$(cd "$(dirname "$0")/.." && pwd)
source "$here/bench/gpu-env.sh"
out=${OUT:-$here/gpu-results}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
timeout 40 python3 -m pytest -q -p no:cacheprovider -p gv.testing --gpu-selection tests/test_device.py 2>&1 | tail -3
cd "$here/bench" || exit 1
timeout 100 python3 bench_render.py --device nvidia --sizes 512x512,1920x1080 --frames 10 --json "$out/render.json" 2>&1 | tail -30
timeout 40 python3 bench_noise.py --device nvidia --size 128 --repeat 2 --json "$out/noise.json" 2>&1 | tail -25
timeout 50 python3 bench_instancing.py --device nvidia --counts 1,27,10000 --frames 5 --json "$out/instancing.json" 2>&1 | tail -15
