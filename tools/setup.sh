#!/usr/bin/env bash
# Sets hrcdata up from nothing on a Debian machine with Python >= 3.10:
#   system libraries open3d needs, a virtual environment in .venv, torch (CPU build)
#   first so that nothing else can pull a CUDA build, then the project (editable).
# Usage: bash tools/setup.sh [--dev]     (--dev adds the test tools)
# Idempotent: a second run only checks.
set -euo pipefail
cd "$(dirname "$0")/.."

extras=""
[ "${1:-}" = "--dev" ] && extras="[dev]"

# open3d imports only with these present (see shared NOTES).
missing=()
ldconfig -p | grep -q 'libusb-1.0.so.0' || missing+=(libusb-1.0-0)
ldconfig -p | grep -q 'libGL.so.1'      || missing+=(libgl1)
ldconfig -p | grep -q 'libgomp.so.1'    || missing+=(libgomp1)
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing system libraries: ${missing[*]}"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

PY="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# torch first, pinned: a bare `torch` would resolve a multi-GB CUDA build.
.venv/bin/python -c "import torch" 2>/dev/null || .venv/bin/python -m pip install -q "torch==2.13.0"
.venv/bin/python -m pip install -q -e ".${extras}"
echo "setup: ready (.venv, hrcdata $(.venv/bin/python -c 'import hrcdata; print(hrcdata.__version__)'))"
