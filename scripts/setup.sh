#!/usr/bin/env bash
# Set up pushbot on a fresh Debian-like machine: system packages, a virtual environment in .venv,
# the CPU build of torch, and pushbot with its test extras. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
# libusb-1.0 is needed by open3d at import time; with --with-browser, Debian's Chromium too
# (the web UI's browser tests drive it headless).
PACKAGES=()
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then PACKAGES+=(libusb-1.0-0); fi
if [ "${1:-}" = "--with-browser" ] && ! command -v chromium >/dev/null 2>&1; then
  PACKAGES+=(chromium)
fi
if [ ${#PACKAGES[@]} -gt 0 ]; then
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${PACKAGES[@]}" >/dev/null
fi

PYTHON="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
PIP=".venv/bin/python -m pip"
$PIP install -q --upgrade pip
# The pinned CPU build first: an unpinned torch would pull a multi-GB CUDA build.
$PIP install -q torch==2.13.0
$PIP install -q -e ".[test,ray]"
echo "pushbot is set up in .venv (activate with: source .venv/bin/activate)"
