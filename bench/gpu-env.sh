#!/usr/bin/env bash
# Source this on the GPU machine (no network, Python 3.12, NumPy 2): it registers NVIDIA's
# OpenCL driver, unpacks the carried GL loaders (.gl/) for EGL, installs the carried wheels
# (.wheels/; both from bench/fetch-gpu-wheels.sh) into /tmp/gvpy and makes `import gv` work
# from this checkout without building anything.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
mkdir -p /etc/OpenCL/vendors
[ -f /etc/OpenCL/vendors/nvidia.icd ] || echo /usr/local/nvidia/lib64/libnvidia-opencl.so.1 >/etc/OpenCL/vendors/nvidia.icd
# EGL (moderngl's headless GL) needs the GL loaders, which the machine lacks; its NVIDIA
# vendor file is there
if [ -d "$here/.gl" ] && [ ! -f /tmp/gv-gl-unpacked ]; then
    for f in "$here"/.gl/*.deb; do dpkg -x "$f" /; done
    ldconfig && touch /tmp/gv-gl-unpacked
fi
# the GL texture slots' tests run where the loaders are (tests/conftest.py's --gpu-selection)
[ -f /tmp/gv-gl-unpacked ] && export GV_GL_LOADERS=1
nvidia_egl=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
[ -f "$nvidia_egl" ] && export __EGL_VENDOR_LIBRARY_FILENAMES=$nvidia_egl
if [ ! -d /tmp/gvpy/pyopencl ]; then
    python3 -m pip install -q --no-index --no-deps --target /tmp/gvpy "$here"/.wheels/*.whl
fi
# gv's sub-packages are top-level folders of the repo: mirror the installed layout.
gv_mirror() {  # gv_mirror CHECKOUT DEST: the package of a checkout, importable from DEST
    rm -rf "$2" && mkdir -p "$2" && cp -r "$1/gv" "$2/gv"
    for d in tools runtime kernels pipelines; do ln -s "$1/$d" "$2/gv/$d"; done
}
gv_mirror "$here" /tmp/gvsrc
export PYTHONPATH=/tmp/gvsrc:/tmp/gvpy${PYTHONPATH:+:$PYTHONPATH}
export GV_DEVICE=${GV_DEVICE:-nvidia}
# python -m puts the working directory first on sys.path, where the bare gv/ folder would
# shadow the mirrored package above
export PYTHONSAFEPATH=1
set +e +u
