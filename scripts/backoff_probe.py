"""Would backing off first, and staying back while the fingers open, give clean reopens?

The trial runner's close-fingers trials with `reopen_demo.BackoffExpert` around a policy: for
the first K control steps the wrist moves straight back at full speed (fingers 1 and 2 curled,
finger 3 at the top of its range), then the policy acts unchanged (K = 0: the policy alone).
With `--open-still` each K also runs a second way: after the back-off the wrist stays still and
the fingers open until every proximal joint is below 0.5 rad (the trial runner's end of
reopening), then the policy acts. The rate-limited fingers take about 0.7 s to reopen from a
close-fingers start. Prints the lift, recovered and clean-reopen fractions per variant:

    python scripts/backoff_probe.py --model models/ppo_grasp --steps 0 2 --open-still \\
        --objects test --first-trial 20 --trials 5
"""

from __future__ import annotations

import argparse

from grasp_learning import trial
from grasp_learning.evaluate import load_env_config, resolve_objects
from grasp_learning.reopen_demo import BackoffExpert
from grasp_msgs_py.contract import N_SUBSTEPS, PHYSICS_DT
from grasp_msgs_py.services import CLOSE_FINGERS
from grasp_policy_node.policy import LearnedPolicy, read_card


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="models/ppo_grasp")
    ap.add_argument("--steps", type=int, nargs="+", default=[0, 2], help="back-off lengths K")
    ap.add_argument(
        "--open-still",
        action="store_true",
        help="each K also with the wrist still while the fingers reopen",
    )
    ap.add_argument("--trials", type=int, default=5, help="trials per object")
    ap.add_argument(
        "--first-trial",
        type=int,
        default=trial.SELECTION_KEY_STATES.start,
        help="first trial index (default: the selection's key-state range)",
    )
    ap.add_argument("--objects", nargs="+", default=["train"], help="train, test, names, meshes")
    args = ap.parse_args(argv)
    if min(args.steps) < 0 or args.trials < 1:
        ap.error("--steps must be >= 0 and --trials >= 1")
    cfg = load_env_config(None, read_card(args.model))
    specs = resolve_objects(args.objects)
    indices = range(args.first_trial, args.first_trial + args.trials)
    print(
        f"{args.model}: close-fingers trials {indices[0]}-{indices[-1]} of "
        f"{', '.join(s.name for s in specs)}",
        flush=True,
    )
    variants = [(k, False) for k in args.steps]
    if args.open_still:
        variants += [(k, True) for k in args.steps]
    for k, still in variants:
        res = []
        for spec in specs:
            expert = BackoffExpert(LearnedPolicy(args.model), k, open_still=still)
            res += trial.run_trials(expert, spec, CLOSE_FINGERS, indices, config=cfg)
        s = trial.summarize(res)
        way = ", then still while reopening" if still else ""
        back = PHYSICS_DT * N_SUBSTEPS * k
        print(
            f"K={k:2d} ({back:.2f} s{way}): lift {s['success_rate']:.0%}, recovered "
            f"{s['recovered_fraction']:.0%}, clean {s['clean_reopen_success']:.0%}, "
            f"any outer contact {s['outer_contact_fraction']:.0%}, recovery "
            f"{s['recovery_time_mean'] or float('nan'):.2f} s (n {s['n']})",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
