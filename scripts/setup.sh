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
.venv/bin/python -m pip install -q -e '.[all,dev]'
