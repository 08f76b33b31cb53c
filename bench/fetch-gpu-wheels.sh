#!/usr/bin/env bash
# Download the cp312 wheels the GPU machine lacks (it has no network) into .wheels/, and the
# GL loader packages (EGL through NVIDIA's vendor library, for the GL texture slots) into .gl/;
# both git-ignored and carried there by the device runner. Run here, once.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p .wheels
pip download -q --only-binary=:all: --no-deps --python-version 3.12 \
    --platform manylinux_2_28_x86_64 --platform manylinux2014_x86_64 --platform manylinux_2_17_x86_64 \
    -d .wheels pyopencl pytools platformdirs siphash24 openimageio zstandard typing_extensions \
    pytest pluggy iniconfig packaging hypothesis attrs sortedcontainers moderngl glcontext
ls -la .wheels
mkdir -p .gl /tmp/gv-apt-amd64/partial
apt_amd64=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/gv-apt-amd64)
apt-get "${apt_amd64[@]}" update -qq
(cd .gl && apt-get "${apt_amd64[@]}" download libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
ls -la .gl
