#!/usr/bin/env bash
# Sets hrcdata up from nothing on a Debian machine with Python >= 3.10:
#   system libraries open3d needs, a virtual environment in .venv, torch (CPU build)
#   first so that nothing else can pull a CUDA build, then the project (editable).
# Usage: bash tools/setup.sh [--dev] [--extras LIST]
#   --dev           the test tools (with the export libraries, whose round trips the tests run)
#   --extras LIST   comma-separated optional parts:
#                   export     Minari and Hugging Face datasets (hrcdata export --format minari|hf)
#                   imitation  imitation 1.0.1 in an environment of its own, .venv/imitation (it pins
#                              gymnasium ~0.29, which cannot share .venv with PettingZoo), with the same
#                              CPU torch (hrcdata export --format imitation)
#                   dask       the Dask executor (--executor dask)
# Idempotent: a second run only checks.
set -euo pipefail
cd "$(dirname "$0")/.."

usage="usage: bash tools/setup.sh [--dev] [--extras export,imitation,dask]"
pip_extras=()
imitation=0
while [ $# -gt 0 ]; do
    case "$1" in
        --dev) pip_extras+=(dev) ;;
        --extras|--extras=*)
            if [ "$1" = "--extras" ]; then
                [ $# -ge 2 ] || { echo "setup: --extras needs a list; $usage" >&2; exit 2; }
                shift; list="$1"
            else
                list="${1#--extras=}"
            fi
            IFS=, read -ra names <<<"$list"
            for name in "${names[@]}"; do
                case "$name" in
                    export|dask) pip_extras+=("$name") ;;
                    imitation) imitation=1 ;;
                    *) echo "setup: unknown extra '$name' (export, imitation, dask); $usage" >&2; exit 2 ;;
                esac
            done ;;
        *) echo "setup: unknown option '$1'; $usage" >&2; exit 2 ;;
    esac
    shift
done
extras=""
[ ${#pip_extras[@]} -gt 0 ] && extras="[$(IFS=,; echo "${pip_extras[*]}")]"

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
cpu_torch() {  # cpu_torch PYTHON: install the pinned CPU torch into PYTHON's environment
    if ! "$1" -c "import torch" 2>/dev/null; then
        "$1" -m pip install -q "torch==2.13.0+cpu" 2>/dev/null \
            || "$1" -m pip install -q "torch==2.13.0" --index-url https://download.pytorch.org/whl/cpu
    fi
}
cpu_torch .venv/bin/python
.venv/bin/python -m pip install -q -e ".${extras}"
if [ "$imitation" = 1 ]; then
    # Its own environment, inside .venv (ignored by git, removed with it); hrcdata runs its
    # writer there as a script (datasets/exports/imitation_worker.py), so hrcdata itself is
    # not installed in it.
    imi=.venv/imitation
    if ! "$imi/bin/python" -I -c "import imitation" 2>/dev/null; then
        echo "setup: making imitation's own environment in $imi (imitation 1.0.1, CPU torch)"
        [ -x "$imi/bin/python" ] || "$PY" -m venv "$imi"
        "$imi/bin/python" -m pip install -q --upgrade pip
        cpu_torch "$imi/bin/python"
        "$imi/bin/python" -m pip install -q "imitation==1.0.1"
    fi
    echo "setup: imitation $("$imi/bin/python" -I -c 'import imitation; print(imitation.__version__)') in $imi"
fi
echo "setup: ready (.venv, hrcdata $(.venv/bin/python -c 'import hrcdata; print(hrcdata.__version__)'))"
