#!/usr/bin/env bash
# Idempotent set-up: Debian packages (as root), .venv, CPU torch, the package
# (editable) with its test extra. Re-running when nothing changed takes about a second.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PYTHON=${PYTHON:-python3}
STAMP="$VENV/.maslam-installed"

log() { printf '[setup] %s\n' "$*"; }

# 1. Python >= 3.11
if ! "$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' 2>/dev/null; then
  echo "[setup] error: Python >= 3.11 is required (PYTHON=$PYTHON)." >&2
  exit 1
fi

# 2. Debian packages: open3d needs libusb-1.0 at import time.
DEB_PKGS=(libusb-1.0-0)
missing=()
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1\.0\.so\.0'; then missing+=(libusb-1.0-0); fi
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    log "installing Debian packages: ${missing[*]}"
    (apt-get install -y -q "${missing[@]}" >/dev/null 2>&1) || {
      apt-get update -q >/dev/null && apt-get install -y -q "${missing[@]}" >/dev/null; }
  else
    echo "[setup] error: missing Debian packages; run: sudo apt-get install -y ${DEB_PKGS[*]}" >&2
    exit 1
  fi
fi

# 3. The virtual environment.
if [ ! -x "$VENV/bin/python" ]; then
  log "creating $VENV"
  "$PYTHON" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --upgrade pip
fi
PIP=("$VENV/bin/python" -m pip)

# 4. CPU torch before the package, so pip never pulls a CUDA build.
if ! "$VENV/bin/python" -c 'import torch' 2>/dev/null; then
  log "installing torch (CPU build)"
  "${PIP[@]}" install -q "torch==2.13.0"
fi

# 5. The package, re-installed only when pyproject.toml changed.
if [ ! -f "$STAMP" ] || [ pyproject.toml -nt "$STAMP" ]; then
  log "installing ma-slam (editable) with the test extra"
  "${PIP[@]}" install -q -e ".[test]"
  touch "$STAMP"
fi
log "ready: $VENV"
