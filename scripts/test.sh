#!/usr/bin/env bash
# Run the test suite (sets up first when the venv is missing).
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/pytest ] || bash scripts/setup.sh
export MUJOCO_GL="${MUJOCO_GL:-egl}"
exec .venv/bin/python -m pytest -q -p no:cacheprovider "$@"
