"""Does a policy carry objects better when it acts during the lift, or with frozen targets?

Runs the trial runner's static starts (its seeds, 8 s of interaction) in the learning
environment with a training lift phase, once with the policy acting during the rise
(`lift_frozen` false) and once with the lift test's frozen targets (`lift_frozen` true), and
prints per object how many objects are still carried at the end (lag behind the hand < 2 cm):

    python scripts/lift_phase_probe.py --model models/ppo_grasp \
        --objects 017_orange 056_tennis_ball 055_baseball 013_apple --trials 10
"""

from __future__ import annotations

import argparse

import numpy as np

from grasp_learning.config import EnvConfig
from grasp_learning.env import GraspVecEnv
from grasp_learning.evaluate import load_env_config, resolve_objects
from grasp_learning.trial import prepare_trials
from grasp_policy_node.policy import LearnedPolicy, read_card

CARRIED_LAG = 0.02  # m


def lags(policy: LearnedPolicy, spec, cfg: EnvConfig, trials: int) -> np.ndarray:
    """Lag of the object behind the hand (m) at the end of the lift phase, one per trial."""
    env = GraspVecEnv(trials, cfg, objects=[spec])
    prepare_trials(env, spec.name, "static", list(range(trials)))
    obs = env.reset()
    policy.reset(np.arange(trials))
    for _ in range(cfg.max_steps + cfg.lift_steps - 1):  # the last step would auto-reset
        obs, *_ = env.advance(policy(obs))
    sim = env.sim
    hand_rise = sim.wrist_q()[:, 2] - env.lift_ref[:, 0]
    return hand_rise - (sim.object_com()[:, 2] - env.lift_ref[:, 1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="models/ppo_grasp")
    ap.add_argument(
        "--objects",
        nargs="+",
        default=["017_orange", "056_tennis_ball", "055_baseball", "013_apple"],
    )
    ap.add_argument("--trials", type=int, default=10, help="static trials per object (0..n-1)")
    ap.add_argument("--lift-seconds", type=float, default=4.0, help="length of the lift phase")
    args = ap.parse_args(argv)
    if args.trials < 1 or args.lift_seconds <= 0:
        ap.error("--trials must be >= 1 and --lift-seconds > 0")
    base = load_env_config(None, read_card(args.model)).to_dict()
    policy = LearnedPolicy(args.model)
    print(
        f"policy {args.model}; {args.lift_seconds:g} s lift phase; carried = lag < "
        f"{CARRIED_LAG * 100:g} cm; trials 0-{args.trials - 1} of the static task"
    )
    print(f"{'object':22s} {'acting':>8s} {'frozen':>8s}")
    for spec in resolve_objects(args.objects):
        row = []
        for frozen in (False, True):
            cfg = EnvConfig.from_dict(
                {**base, "lift_seconds": args.lift_seconds, "lift_frozen": frozen}
            )
            row.append(int((lags(policy, spec, cfg, args.trials) < CARRIED_LAG).sum()))
        print(f"{spec.name:22s} {row[0]:>5d}/{args.trials} {row[1]:>5d}/{args.trials}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
