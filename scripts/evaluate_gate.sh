#!/usr/bin/env bash
# The training issue's gate for one learned policy, through the trial runner (grasp_eval):
#   static, noise-free, 10 trials per object on the 4 training objects (indices 0-9, the ones
#   training's evaluation selects on) and on 10 fresh indices (10-19), and on the 14 unseen
#   objects; both key initial states, 5 trials per training object (20 each).
# Each result goes to OUT/<name>.json and into the model's card (grasp_eval --record).
#
#   bash scripts/evaluate_gate.sh [MODEL_DIR (models/ppo_grasp)] [OUT (results/<model name>)]
set -euo pipefail

REPO="$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)"
MODEL="${1:-models/ppo_grasp}"
OUT="${2:-results/$(basename "$MODEL")}"
cd "$REPO"
if [[ ! -f "$MODEL/policy.json" ]]; then
    echo "evaluate_gate: no model card $MODEL/policy.json" >&2
    exit 2
fi
mkdir -p "$OUT"
export PATH="$REPO/.venv/bin:$PATH"

ev() {  # name, then grasp_eval arguments
    local name="$1"
    shift
    echo "== $name: grasp_eval $*" >&2
    grasp_eval --policy learned --model "$MODEL" "$@" --out "$OUT/$name.json" --record \
        | tee "$OUT/$name.txt"
}
ev train_static --objects train --tasks static --trials 10
ev train_static_fresh --objects train --tasks static --trials 10 --first-trial 10
ev test_static --objects test --tasks static --trials 10
ev train_key_states --objects train --tasks close_fingers,shallow_grasp --trials 5
