#!/usr/bin/env bash
# Create .venv (if missing) and install viewil with every extra a simulation user needs ('all': sim, explore,
# residual, ray, host) and its test tools ('dev'). The core alone is `pip install viewil` (numpy, pydantic, rich,
# matplotlib); see pyproject.toml for the extras.
# torch is pinned first: on these machines torch==2.13.0 is the CPU build from local disk, while an unpinned torch
# would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q torch==2.13.0
.venv/bin/python -m pip install -q -e '.[all,dev,realsense]'
# the mediapipe hand detector's tests run on the real package; mediapipe 1.5.0 declares opencv-contrib-python, which
# would replace the opencv-python-headless above, so it goes in without its declared dependencies, naming those it uses
.venv/bin/python -m pip install -q --no-deps 'mediapipe==1.5.0' 'absl-py~=2.3' 'flatbuffers~=25.9' 'sounddevice~=0.5' certifi
# pyrealsense2 loads the system's libusb-1.0 (Debian: libusb-1.0-0); without it the RealSense tests are skipped
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    { apt-get update -qq && apt-get install -y -qq libusb-1.0-0 >/dev/null; } || echo "setup.sh: could not install libusb-1.0-0" >&2
fi
