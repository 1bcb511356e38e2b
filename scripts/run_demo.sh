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

# The three nodes as separate processes with src/grasp_bringup/config/stack.yaml: a carried
# object, a push through /grasp/disturb once the hand is close, a secured re-grasp, the lift test
# through /grasp/lift_test.
# The learned policy in models/ppo_grasp is used when present, else the scripted baseline.
exec grasp_launch --headless --scenario demo "$@"
