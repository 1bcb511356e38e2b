"""Would backing off first help? Close-fingers trials with the wrist backed off for K steps.

The trial runner's close-fingers trials of the training objects, with `BackoffExpert`: for the
first K control steps the wrist moves straight back at full speed (fingers 1 and 2 curled,
finger 3 at the top of its range), then the policy acts unchanged (K = 0: the policy alone).
Prints the lift, recovered and clean-reopen fractions per K:

    python scripts/backoff_probe.py --steps 0 2 4 6 --first-trial 100
"""

from __future__ import annotations

import argparse

from grasp_learning import trial
from grasp_learning.evaluate import load_env_config, resolve_objects
from grasp_learning.reopen_demo import BackoffExpert
from grasp_policy_node.policy import LearnedPolicy, read_card

TRAINING = ("cube", "005_tomato_soup_can", "006_mustard_bottle", "013_apple")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="models/ppo_grasp")
    ap.add_argument("--steps", type=int, nargs="+", default=[0, 4], help="back-off lengths K")
    ap.add_argument("--trials", type=int, default=5, help="trials per object")
    ap.add_argument(
        "--first-trial",
        type=int,
        default=100,
        help="first trial index (100: apart from the gate's 0-4)",
    )
    ap.add_argument("--objects", nargs="+", default=list(TRAINING))
    args = ap.parse_args(argv)
    if min(args.steps) < 0 or args.trials < 1:
        ap.error("--steps must be >= 0 and --trials >= 1")
    cfg = load_env_config(None, read_card(args.model))
    specs = resolve_objects(args.objects)
    indices = range(args.first_trial, args.first_trial + args.trials)
    print(
        f"{args.model}: close-fingers trials {indices[0]}-{indices[-1]} of "
        f"{', '.join(s.name for s in specs)}"
    )
    for k in args.steps:
        res = []
        for spec in specs:
            res += trial.run_trials(
                BackoffExpert(LearnedPolicy(args.model), k),
                spec,
                "close_fingers",
                indices,
                config=cfg,
            )
        s = trial.summarize(res)
        print(
            f"K={k:2d} ({0.04 * k:.2f} s): lift {s['success_rate']:.0%}, recovered "
            f"{s['recovered_fraction']:.0%}, clean {s['clean_reopen_success']:.0%}, "
            f"any outer contact {s['outer_contact_fraction']:.0%}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
