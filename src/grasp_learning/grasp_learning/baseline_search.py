"""Grid search of the scripted baseline's threshold and torque on the training objects.

    baseline_search --trials 5    # -> grasp_policy_node/grasp_policy_node/data/baseline_search.json

Every (threshold, torque) pair runs the same static, noise-free trials (the trial runner's
seeds) on each training object; the pair with the highest mean lift success (ties: the higher
shake success, then the smaller torque) becomes `BaselineParams`' default, and the whole table
is committed so the choice can be checked and redone.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from grasp_learning import trial
from grasp_learning.config import default_config
from grasp_policy_node.baseline import BaselineParams
from grasp_policy_node.scripted import ScriptedPolicy
from grasp_sim_node import objects

THRESHOLDS = (0.01, 0.02, 0.03, 0.05)  # m
TORQUES = (1.0, 1.6, 2.4)  # N m (2.4 is the motors' limit)
SRC = Path(__file__).resolve().parents[2]
DEFAULT_OUT = SRC / "grasp_policy_node" / "grasp_policy_node" / "data"  # next to baseline.py


def search(trials: int, thresholds=THRESHOLDS, torques=TORQUES, shake: bool = True) -> dict:
    cfg = default_config()
    specs = [objects.load_object(n) for n in cfg.objects]
    rows = []
    t0 = time.time()
    for thr, tq in itertools.product(thresholds, torques):
        params = BaselineParams(threshold=thr, torque=tq)
        lift, shk = {}, {}
        for spec in specs:
            res = trial.run_trials(ScriptedPolicy(trials, params), spec, "static", range(trials))
            lift[spec.name] = float(np.mean([r.success for r in res]))
            if shake:
                res = trial.run_trials(
                    ScriptedPolicy(trials, params), spec, "static", range(trials), test="shake"
                )
                shk[spec.name] = float(np.mean([r.success for r in res]))
        row = {
            "threshold": thr,
            "torque": tq,
            "lift": float(np.mean(list(lift.values()))),
            "shake": float(np.mean(list(shk.values()))) if shk else None,
            "lift_per_object": lift,
            "shake_per_object": shk,
        }
        rows.append(row)
        print(
            f"threshold {thr:.3f} m, torque {tq:.1f} N m: lift {row['lift']:.2f}"
            f" shake {row['shake']}",
            file=sys.stderr,
            flush=True,
        )
    best = max(rows, key=lambda r: (r["lift"], r["shake"] or 0.0, -r["torque"]))
    return {
        "objects": list(cfg.objects),
        "trials_per_object": trials,
        "task": "static",
        "noise": False,
        "wall_s": round(time.time() - t0, 1),
        "rows": rows,
        "best": {
            "threshold": best["threshold"],
            "torque": best["torque"],
            "lift": best["lift"],
            "shake": best["shake"],
        },
        "command": f"baseline_search --trials {trials}",
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="baseline_search", description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=5, help="static trials per object and pair")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT / "baseline_search.json")
    ap.add_argument("--no-shake", action="store_true", help="lift tests only")
    args = ap.parse_args(argv)
    if args.trials < 1:
        ap.error("--trials must be at least 1")
    result = search(args.trials, shake=not args.no_shake)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["best"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
