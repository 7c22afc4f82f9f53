#!/usr/bin/env bash
# Idempotent setup on a fresh Debian machine: the GL libraries MuJoCo renders offscreen with,
# .venv, torch 2.13.0 (CPU) first, then the project with its dev extras. A rerun with nothing to
# do only checks, which takes seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-python3}

# MuJoCo renders offscreen on the CPU through EGL and Mesa (llvmpipe).
gl_packages=(libegl1 libegl-mesa0 libgl1-mesa-dri)
if command -v dpkg-query >/dev/null 2>&1; then
    missing=()
    for pkg in "${gl_packages[@]}"; do
        dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" \
            || missing+=("$pkg")
    done
    if [ ${#missing[@]} -gt 0 ]; then
        sudo=""
        [ "$(id -u)" -eq 0 ] || sudo=sudo
        echo "setup: installing ${missing[*]}"
        $sudo apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}"
    fi
else
    echo "setup: not a Debian system; make sure EGL/Mesa (${gl_packages[*]}) is installed" >&2
fi

[ -x .venv/bin/python ] || "$python" -m venv .venv

# torch first and pinned: an unpinned torch pulled in by a dependency is a multi-GB CUDA build.
if ! .venv/bin/python -c "import sys, torch; sys.exit(torch.__version__.split('+')[0] != '2.13.0')" \
    2>/dev/null; then
    .venv/bin/pip install -q torch==2.13.0
fi

# Reinstall the project only when its metadata changed (the code is an editable install).
stamp=.venv/.sce-setup-stamp
digest=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$digest" ]; then
    .venv/bin/pip install -q -e ".[dev]"
    echo "$digest" >"$stamp"
fi
