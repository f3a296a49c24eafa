#!/usr/bin/env bash
# Installs everything the project needs, once: Debian packages (libLLVM >= 16 for Dr.Jit's
# LLVM backend, the X11/GL client libraries that bpy links against), a Python 3.11 virtual
# environment in .venv, and the project with the pinned versions of requirements.lock.
# Idempotent: a second run checks and returns in about a second.
set -euo pipefail
cd "$(dirname "$0")/.."

log() { printf '[bootstrap] %s\n' "$*" >&2; }

# 1. Debian packages, only those missing.
debs=(libllvm19 libx11-6 libxrender1 libxfixes3 libxi6 libxkbcommon0 libsm6 libgl1 chromium)
missing=()
for p in "${debs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
    sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
    log "installing Debian packages: ${missing[*]}"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# 2. Python 3.11 (bpy 5.0 needs exactly 3.11).
py=""
for cand in python3.11 python3; do
    if command -v "$cand" >/dev/null && "$cand" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
        py=$(command -v "$cand"); break
    fi
done
[ -n "$py" ] || { log "Python 3.11 is required (bpy 5.0 supports no other version)"; exit 1; }

# 3. The virtual environment and the pinned packages, redone only when the pins change.
stamp=.venv/.bootstrap-stamp
want=$(cat requirements.lock pyproject.toml setup.py | sha256sum | cut -d' ' -f1)
if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    [ -x .venv/bin/python ] || { log "creating .venv with $py"; "$py" -m venv .venv; }
    log "installing pinned packages (requirements.lock)"
    pipq() { .venv/bin/python -m pip install -q --disable-pip-version-check "$@" 2>&1 \
                 | { grep -v "^WARNING: Location 'file:" || true; }; }
    pipq -r requirements.lock
    pipq --no-deps -e .
    echo "$want" > "$stamp"
fi
