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

# open3d imports only with these present (see shared NOTES). ldconfig's list is read
# once: `ldconfig -p | grep -q` under pipefail fails at random (grep exits early,
# ldconfig gets SIGPIPE) and would report a present library as missing.
libs=$(ldconfig -p)
missing=()
grep -q 'libusb-1.0.so.0' <<<"$libs" || missing+=(libusb-1.0-0)
grep -q 'libGL.so.1'      <<<"$libs" || missing+=(libgl1)
grep -q 'libgomp.so.1'    <<<"$libs" || missing+=(libgomp1)
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing system libraries: ${missing[*]}"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

PY="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# torch first, and only a CPU build: a bare `torch` from PyPI is a multi-GB CUDA build.
# `+cpu` names the CPU wheel exactly; it comes from a local wheel folder where the
# machine has one (pip's find-links), else from PyTorch's CPU index.
if ! .venv/bin/python -c "import torch" 2>/dev/null; then
    .venv/bin/python -m pip install -q "torch==2.13.0+cpu" 2>/dev/null \
        || .venv/bin/python -m pip install -q "torch==2.13.0" --index-url https://download.pytorch.org/whl/cpu
fi
.venv/bin/python -m pip install -q -e ".${extras}"
echo "setup: ready (.venv, hrcdata $(.venv/bin/python -c 'import hrcdata; print(hrcdata.__version__)'))"
