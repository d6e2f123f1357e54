#!/usr/bin/env bash
# Idempotent environment set-up used by `make setup` (and so by `make test` / `make demo`).
# 1. Debian packages the code needs, installed only when missing.
# 2. A virtual environment in .venv.
# 3. torch before the project: a plain `torch` requirement with no torch present would pull a
#    multi-GB CUDA build; an already installed torch (e.g. a user's CUDA build) is kept.
# 4. The project itself, editable, with the dev extras; redone only when pyproject.toml changes.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=${VENV:-.venv}
PYTHON=${PYTHON:-python3}
TORCH_SPEC=${TORCH_SPEC:-torch==2.13.0}
# Debian packages the code needs at run time (space separated): EGL with Mesa's software
# renderer for MuJoCo's offscreen rendering (PyAV, OpenCV and lzfse carry their own libraries).
APT_PACKAGES=${APT_PACKAGES:-libegl1 libegl-mesa0 libgl1-mesa-dri}

missing=()
for pkg in $APT_PACKAGES; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing Debian packages: ${missing[*]}"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi

if [ ! -x "$VENV/bin/python" ]; then
    echo "setup: creating $VENV"
    "$PYTHON" -m venv "$VENV"
    "$VENV/bin/python" -m pip install -q --upgrade pip
fi

if ! "$VENV/bin/python" -c "import torch" >/dev/null 2>&1; then
    echo "setup: installing $TORCH_SPEC"
    "$VENV/bin/python" -m pip install -q "$TORCH_SPEC"
fi

stamp="$VENV/.project-installed"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    echo "setup: installing the project (pip install -e .[dev])"
    "$VENV/bin/python" -m pip install -q -e ".[dev]"
    touch "$stamp"
fi
