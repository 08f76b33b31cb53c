#!/usr/bin/env bash
# Idempotent set-up of everything gv needs on a fresh Debian/Ubuntu machine:
# Debian packages (PoCL, OpenVDB's Python binding, Mesa EGL, Chromium: the HTML report's
# browser test drives it through Playwright, whose own browser downloads are not used), then a
# virtual environment made from Debian's interpreter with system site packages (so `pyopenvdb`
# is visible), then the pinned setuptools and gv itself in editable mode with pinned versions,
# built by that setuptools (no build isolation). Re-running it does nothing new.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=${GV_VENV:-.venv}
APT_PACKAGES=(python3-venv pocl-opencl-icd python3-openvdb libopenvdb-tools libegl1 libegl-mesa0 libgl1-mesa-dri chromium)

missing=()
for pkg in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing Debian packages: ${missing[*]}"
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO=sudo
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# Debian's interpreter: pyopenvdb is built for it and for NumPy 1.x.
if [ ! -x "$VENV/bin/python" ]; then
    echo "setup: creating $VENV"
    /usr/bin/python3 -m venv --system-site-packages "$VENV"
fi

stamp="$VENV/.gv-installed"
want=$(cat pyproject.toml constraints.txt | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "setup: installing gv and its pinned dependencies into $VENV"
    # The venv's own setuptools builds gv (Debian's venv brings 66, too old for pyproject's
    # build-system.requires); pip checks that it satisfies them.
    "$VENV/bin/python" -m pip install -q -c constraints.txt --upgrade pip setuptools
    "$VENV/bin/python" -m pip install -q -c constraints.txt --no-build-isolation --check-build-dependencies -e ".[dev]"
    echo "$want" >"$stamp"
fi
