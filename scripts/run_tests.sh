#!/usr/bin/env bash
# The project's test command: setup, lint, then pytest on tests/. Extra args go to pytest,
# e.g. scripts/run_tests.sh -m 'not slow' -k layout
set -euo pipefail

REPO="$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"

bash scripts/setup.sh

# ROS traffic stays on this host (each test picks its own ROS_DOMAIN_ID); MuJoCo renders via EGL
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MUJOCO_GL=egl
export PATH="$REPO/.venv/bin:$PATH"  # the workspace executables, as after 'source .venv/bin/activate'

echo "[tests] ruff check + ruff format --check"
.venv/bin/ruff check .
.venv/bin/ruff format --check .

echo "[tests] pytest tests/ $*"
rc=0
.venv/bin/python -m pytest tests/ "$@" || rc=$?
if ((rc == 5)); then
    echo "[tests] ERROR: pytest collected no tests (exit 5): treated as a failure" >&2
    exit 1
fi
exit "$rc"
