#!/usr/bin/env bash
# Installs everything Prescient needs on a fresh Debian 12 machine (run as root for the apt part):
#   - Debian: Mesa EGL/OSMesa for offscreen MuJoCo rendering on the CPU, iproute2 for network namespaces,
#     ffmpeg for the operator-view video.
#   - Python: the project in editable mode with the robot, test and LSTM extras.
# Idempotent: re-running it installs only what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libosmesa6 iproute2 ffmpeg)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
  else
    echo "setup: please install these Debian packages (as root): ${missing[*]}" >&2
  fi
fi

PY=${PYTHON:-python3}
# torch==2.13.0 is the CPU build (see README); placo is pinned to 0.10.2 in pyproject.toml.
$PY -m pip install -q --disable-pip-version-check -e ".[robot,test,lstm]"
# Make the `teleop` console script visible at once where Python is managed by pyenv (its shims need a rehash).
if command -v pyenv >/dev/null 2>&1; then pyenv rehash >/dev/null 2>&1 || true; fi
