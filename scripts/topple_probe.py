"""Probe: which trials end with the object knocked over, and does the policy lift those?

The reactive task's push (REACTIVE_SPEED at the centre of mass once the hand is within
REACTIVE_DISTANCE) tips tall objects onto their side. This probe runs the trial runner's trials
and records, per trial, the largest tilt of the object's body z axis from its start during the
interaction; a trial whose tilt passed `--toppled` degrees counts as toppled:

    python scripts/topple_probe.py --model runs/grasp_s1/best --task reactive

Per object: lifted / trials, toppled trials, and lifted of the toppled and of the upright ones.
"""

from __future__ import annotations

import argparse

import numpy as np

from grasp_learning import trial
from grasp_learning.evaluate import load_env_config, resolve_objects
from grasp_policy_node.policy import LearnedPolicy, read_card
from grasp_sim_node.sim import quat_to_mat


class TiltRecorder:
    """`run_trials`' on_step: the largest angle (deg) of each env's object z axis from the
    one it had after the first control step, over the interaction."""

    def __init__(self) -> None:
        self.z0: np.ndarray | None = None
        self.max_deg: np.ndarray | None = None

    def on_step(self, k: int, env, _action: np.ndarray) -> None:
        z = quat_to_mat(env.sim.object_pose()[1])[:, :, 2]
        if k == 0 or self.z0 is None:
            self.z0, self.max_deg = z, np.zeros(len(z))
        cos = np.clip((z * self.z0).sum(1), -1.0, 1.0)
        self.max_deg = np.maximum(self.max_deg, np.degrees(np.arccos(cos)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="models/ppo_grasp")
    ap.add_argument("--task", default=trial.REACTIVE, choices=trial.TASKS)
    ap.add_argument(
        "--objects", default="test", help="as grasp_eval's: train, test, all, names, meshes"
    )
    ap.add_argument("--first-trial", type=int, default=trial.GATE_UNSEEN.start)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--toppled", type=float, default=45.0, help="tilt (deg) that counts")
    args = ap.parse_args(argv)
    if args.trials < 1 or not 0.0 < args.toppled < 180.0:
        ap.error("--trials must be >= 1 and --toppled in (0, 180)")
    specs = resolve_objects(args.objects.split(","))
    cfg = load_env_config(None, read_card(args.model))
    policy = LearnedPolicy(args.model)
    indices = range(args.first_trial, args.first_trial + args.trials)
    tot = np.zeros(5, int)  # trials, lifted, toppled, lifted toppled, lifted upright
    print(f"{'object':24s} lifted  toppled  lifted of toppled / upright")
    for spec in specs:
        rec = TiltRecorder()
        res = trial.run_trials(policy, spec, args.task, indices, config=cfg, on_step=rec.on_step)
        ok = np.array([r.success for r in res])
        down = rec.max_deg > args.toppled
        row = np.array([len(res), ok.sum(), down.sum(), (ok & down).sum(), (ok & ~down).sum()])
        tot += row
        n, lifted, nd, ld, lu = row
        counts = f"{lifted:3d}/{n:<3d} {nd:4d}     {ld:3d}/{nd:<3d} / {lu:3d}/{n - nd}"
        print(f"{spec.name:24s} {counts}")
    n, lifted, nd, ld, lu = tot
    print(
        f"all: lifted {lifted}/{n}; toppled {nd}, of them lifted {ld}; upright {n - nd}, "
        f"of them lifted {lu} ({args.task}, trials {indices.start}-{indices.stop - 1})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
