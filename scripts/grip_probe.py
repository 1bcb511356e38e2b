"""Probe: would a firmer final grip keep the objects the learned policies drop in the lift?

Most failed unseen static trials are drops during the lift or its shake, with the fingers held
at the policy's last targets (the lift test freezes them). This probe wraps a policy: over the
last `--last` seconds of the interaction, in the envs whose object touches the hand, the
finger-flexion actions of the fingers in `--fingers` go to 1 (the top of their action range,
finger 3's cap included); wrist and spread stay the policy's. Unwrapped and wrapped runs share
the trials:

    python scripts/grip_probe.py --model runs/grasp_s1/best --tests lift,shake

It is a diagnostic layer, never shipped: what it shows is what a reward must teach.
"""

from __future__ import annotations

import argparse

import numpy as np

from grasp_learning import trial
from grasp_learning.evaluate import load_env_config, resolve_objects
from grasp_msgs_py import actions
from grasp_policy_node.policy import LearnedPolicy, read_card

FINGER_ACTIONS = {f: actions.ACTION_NAMES.index(f) for f in ("f1", "f2", "f3")}  # flexion


class CloseAtTheEnd:
    """The policy, with the chosen fingers' actions at 1 from control step `from_step` on
    in the envs whose object touches the hand at the step before."""

    def __init__(self, inner, from_step: int, fingers: list[int]):
        self.inner, self.from_step, self.fingers = inner, from_step, fingers
        self.k = 0
        self.touching: np.ndarray | None = None

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        self.inner.reset(env_ids)
        self.k, self.touching = 0, None

    def on_step(self, k: int, env, _action: np.ndarray) -> None:
        self.k = k + 1
        self.touching = env.last_contacts.geom_counts.sum(1) > 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        a = np.array(self.inner(obs), dtype=float)
        if self.touching is not None and self.k >= self.from_step:
            for i in self.fingers:
                a[self.touching, i] = 1.0
        return a


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="models/ppo_grasp")
    ap.add_argument("--task", default="static", choices=trial.TASKS)
    ap.add_argument("--tests", default="lift,shake", help="lift, shake or both, comma-separated")
    ap.add_argument(
        "--objects", default="test", help="as grasp_eval's: train, test, all, names, meshes"
    )
    ap.add_argument("--first-trial", type=int, default=trial.GATE_UNSEEN.start)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--last", type=float, default=1.0, help="seconds before the interaction ends")
    ap.add_argument("--fingers", default="f1,f2,f3", help="comma-separated of f1, f2, f3")
    args = ap.parse_args(argv)
    tests = args.tests.split(",")
    fingers = args.fingers.split(",")
    if args.trials < 1 or args.last <= 0.0:
        ap.error("--trials must be >= 1 and --last > 0")
    if bad := [t for t in tests if t not in ("lift", "shake")]:
        ap.error(f"--tests: unknown {bad}; known: lift, shake")
    if bad := [f for f in fingers if f not in FINGER_ACTIONS]:
        ap.error(f"--fingers: unknown {bad}; known: {', '.join(FINGER_ACTIONS)}")
    specs = resolve_objects(args.objects.split(","))
    cfg = load_env_config(None, read_card(args.model))
    from_step = max(0, cfg.max_steps - round(args.last / cfg.control_dt))
    policy = LearnedPolicy(args.model)
    idx = [FINGER_ACTIONS[f] for f in fingers]
    indices = range(args.first_trial, args.first_trial + args.trials)
    labels = ("policy", f"{'+'.join(fingers)} closed")
    totals = {(label, t): 0 for label in labels for t in tests}
    for spec in specs:
        name = spec.name
        row = []
        for label in labels:
            for test in tests:
                wrapped = CloseAtTheEnd(policy, from_step, idx) if label != "policy" else None
                res = trial.run_trials(
                    wrapped or policy,
                    spec,
                    args.task,
                    indices,
                    test=test,
                    config=cfg,
                    on_step=wrapped.on_step if wrapped else None,
                )
                ok = sum(r.success for r in res)
                totals[label, test] += ok
                row.append(f"{label} {test} {ok}/{len(res)}")
        print(f"{name:24s} " + "  ".join(row), flush=True)
    n = len(specs) * args.trials
    for (label, test), ok in totals.items():
        print(f"all: {label:16s} {args.task} {test} {ok}/{n} ({100 * ok / n:.0f} %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
