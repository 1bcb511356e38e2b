#!/usr/bin/env bash
# Run the main job: setup, then the whole stack (sim, perception, policy) with the default
# parameter file. Extra args go to grasp_launch.
set -euo pipefail

REPO="$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"

bash scripts/setup.sh

export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"  # the demo's own domain, never the default 0
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PATH="$REPO/.venv/bin:$PATH"

# grasp_launch (grasp_msgs_py.launcher) reads the default parameter file itself; until the
# launcher module exists, fall back to the scripted baseline demo.
if .venv/bin/python -c 'import grasp_msgs_py.launcher' 2>/dev/null; then
    exec grasp_launch --headless "$@"
else
    echo "[demo] grasp_launch not available yet: running python -m grasp_sim_node.baseline_demo" >&2
    exec .venv/bin/python -m grasp_sim_node.baseline_demo "$@"
fi
