"""Probe: does a still wrist turn the policy's lifts into secured grasps?

The gate's recovery lines count a lift only after a secured grasp (the object still in the hand,
under 1 cm/s relative to it, for 0.3 s). The learned policies keep moving the wrist while they
hold, so about half their lifts are never secured. This probe wraps a policy: while the secured
contact condition holds (inner contacts on two grasp parts, one of them finger 3 or the palm;
`grasp_sim_node.grasp_state.secured_contacts`), its wrist command is zeroed after `--after`
control steps of it; fingers are the policy's. Unwrapped and wrapped runs share the trials:

    python scripts/hold_probe.py --model models/ppo_grasp --task close_fingers

It is a diagnostic layer, never shipped: what it shows is what a reward must teach.
"""

from __future__ import annotations

import argparse

import numpy as np

from grasp_learning import trial
from grasp_learning.evaluate import load_env_config, resolve_objects
from grasp_policy_node.policy import LearnedPolicy, read_card
from grasp_sim_node.grasp_state import secured_contacts


class StillWhileHeld:
    """The policy, with its wrist command zeroed once secured contacts held `after` steps."""

    def __init__(self, inner, after: int):
        self.inner, self.after = inner, after
        self.count: np.ndarray | None = None

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        self.inner.reset(env_ids)
        self.count = None

    def on_step(self, _k: int, env, _action: np.ndarray) -> None:
        held = secured_contacts(env.last_contacts.inner_parts)
        self.count = np.where(held, (0 if self.count is None else self.count) + 1, 0)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        a = np.array(self.inner(obs), dtype=float)
        if self.count is not None:
            a[self.count >= self.after, :3] = 0.0  # vx, vy, wyaw
        return a


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="models/ppo_grasp")
    ap.add_argument("--task", default="close_fingers", choices=trial.TASKS)
    ap.add_argument(
        "--objects", default="test", help="as grasp_eval's: train, test, all, names, meshes"
    )
    ap.add_argument("--first-trial", type=int, default=trial.GATE_UNSEEN.start)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--after", type=int, default=2, help="control steps of secured contacts")
    args = ap.parse_args(argv)
    if args.trials < 1 or args.after < 1:
        ap.error("--trials and --after must be >= 1")
    specs = resolve_objects(args.objects.split(","))
    cfg = load_env_config(None, read_card(args.model))
    policy = LearnedPolicy(args.model)
    indices = range(args.first_trial, args.first_trial + args.trials)
    totals = {"policy": [0, 0, 0], "still while held": [0, 0, 0]}
    for spec in specs:
        name = spec.name
        for label in totals:
            wrapped = StillWhileHeld(policy, args.after) if label != "policy" else None
            res = trial.run_trials(
                wrapped or policy,
                spec,
                args.task,
                indices,
                config=cfg,
                on_step=wrapped.on_step if wrapped else None,
            )
            lifted = sum(r.success for r in res)
            secured = sum(r.success and r.secured_at is not None for r in res)
            rec = sum(r.recovery_time is not None for r in res)
            t = totals[label]
            t[0], t[1], t[2] = t[0] + lifted, t[1] + secured, t[2] + rec
            print(
                f"{name:24s} {label:17s} lift {lifted}/{len(res)} secured {secured} "
                f"recovered {rec}",
                flush=True,
            )
    n = len(specs) * args.trials
    for label, (lifted, secured, rec) in totals.items():
        print(f"all: {label:17s} lift {lifted}/{n} secured lifts {secured} recovered {rec}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
