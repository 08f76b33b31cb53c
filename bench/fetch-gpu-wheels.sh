#!/usr/bin/env bash
# Download the cp312 wheels the GPU machine lacks (it has no network) into .wheels/
# (git-ignored; carried there by the device runner). Run here, once.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p .wheels
pip download -q --only-binary=:all: --no-deps --python-version 3.12 \
    --platform manylinux_2_28_x86_64 --platform manylinux2014_x86_64 --platform manylinux_2_17_x86_64 \
    -d .wheels pyopencl pytools platformdirs siphash24 openimageio zstandard typing_extensions \
    pytest pluggy iniconfig packaging hypothesis attrs sortedcontainers
ls -la .wheels
