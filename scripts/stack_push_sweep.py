"""The launcher's push demo over many scenarios, through the three-node stack.

Starts sim_node, perception_node and policy_node (config/stack.yaml, lockstep on commands,
uncapped), then runs `launcher.run_demo` for each seed and push direction: a carried object,
a push armed in the simulator (fired once the hand is within 2 cm, the trial runner's trigger),
then the lift test. The stack is deterministic for a given scenario, so each runs once. Prints
one line per scenario and the fractions lifted and re-secured (a secured grasp after the push,
then a lift that succeeds):

    python scripts/stack_push_sweep.py --policy learned --model models/ppo_grasp --seeds 1 2 3 4 5 6
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from grasp_msgs_py import contract
from grasp_msgs_py.launcher import DemoOptions, StackClient, run_demo, start_node, stop_children

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", choices=("learned", "scripted"), default="learned")
    ap.add_argument("--model", default="models/ppo_grasp")
    ap.add_argument("--object", default=DemoOptions.object)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    ap.add_argument(
        "--angles",
        type=float,
        nargs="+",
        default=[90.0, -90.0],
        help="push directions in the palm frame (deg; 90 = towards finger 3)",
    )
    ap.add_argument("--domain-id", type=int, default=44)
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    args = ap.parse_args(argv)
    model = Path(args.model).resolve()
    if args.policy == "learned" and not (model / "policy.json").is_file():
        ap.error(f"--model {args.model}: no policy.json there")
    os.environ.update(
        {k: v for k, v in contract.ros_env(args.domain_id).items() if k.startswith("ROS_")}
    )
    overrides = {
        "sim_node": ["real_time_factor:=0.0"],
        "perception_node": [],
        "policy_node": [f"policy:={args.policy}", f"model_dir:={model}"],
    }
    children = [
        start_node(exe, args.domain_id, REPO / "config" / "stack.yaml", ov, keep=None)
        for exe, ov in overrides.items()
    ]
    client = StackClient(domain_id=args.domain_id, name="stack_push_sweep")
    rows = []
    try:
        client.wait_ready(90.0)
        print(
            f"{args.policy} ({model if args.policy == 'learned' else 'baseline'}), "
            f"{args.object} carried, push {DemoOptions.push_speed:g} m/s"
        )
        for seed in args.seeds:
            for angle in args.angles:
                opt = DemoOptions(object=args.object, seed=seed, push_angle=angle)
                out = run_demo(client, opt, lambda _line: None)
                lift, push = out["lift"], out["push"]
                sa = lift["secured_at"]
                row = {
                    "seed": seed,
                    "angle": angle,
                    "push_t": push["t"],
                    "push_distance": push["distance"],
                    "secured_at": sa,
                    "lift": bool(lift["success"]),
                    "reason": lift["reason"],
                    "recovered": bool(lift["success"]) and sa is not None,
                }
                rows.append(row)
                print(
                    f"seed {seed} angle {angle:+5.0f}: push at {push['t']:.2f} s "
                    f"({push['distance'] * 100:.1f} cm), secured "
                    + (f"at {sa:.2f} s" if sa is not None else "never")
                    + f", lift {'ok' if row['lift'] else lift['reason']}",
                    flush=True,
                )
    finally:
        client.close()
        stop_children(children, 5.0, print)
    n = len(rows)
    lifted = sum(r["lift"] for r in rows)
    recovered = sum(r["recovered"] for r in rows)
    print(f"{n} scenarios: lift {lifted}/{n}, secured after the push and lifted {recovered}/{n}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {"policy": args.policy, "model": args.model, "object": args.object, "rows": rows},
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
