"""Probe: which trials end with the object out of the cameras' view, and where it went.

A pushed or sliding object that leaves both cameras' frames leaves the policy blind: its state S
holds no object point (the `valid` entry 0), and it drives on with what it last saw. This probe
runs the trial runner's trials and records, per trial, whether the perceived cloud was empty
over the last `--blind-s` seconds of the interaction and how far the object's centre ended from
its start:

    python scripts/view_probe.py --model runs/grasp_s1/best --task reactive
    python scripts/view_probe.py --model runs/grasp_s1/best --task slide --objects 054_softball

Per object: lifted / trials, trials that ended out of view (and of them lifted), and the median
distance the object travelled. The rig is `grasp_sim_node.cameras.DEFAULT_CAMERAS`.
"""

from __future__ import annotations

import argparse

import numpy as np

from grasp_learning import trial
from grasp_learning.evaluate import load_env_config, resolve_objects
from grasp_msgs_py import obs_layout
from grasp_policy_node.policy import LearnedPolicy, read_card


class ViewRecorder:
    """`run_trials`' on_step: for each env, the last control step whose state S held an object
    point, and the object's start and latest position (x, y)."""

    def __init__(self) -> None:
        self.last_seen: np.ndarray | None = None
        self.start: np.ndarray | None = None
        self.end: np.ndarray | None = None

    def on_step(self, k: int, env, _action: np.ndarray) -> None:
        xy = env.sim.object_com()[:, :2]
        if k == 0 or self.start is None:
            self.start, self.last_seen = xy.copy(), np.zeros(len(xy), int)
        seen = env.obs[:, obs_layout.SLICES["valid"]][:, 0] > 0
        self.last_seen = np.where(seen, k, self.last_seen)
        self.end = xy.copy()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="models/ppo_grasp", help="a policy folder")
    ap.add_argument("--task", default=trial.REACTIVE, choices=trial.TASKS)
    ap.add_argument(
        "--objects", default="test", help="as grasp_eval's: train, test, all, names, meshes"
    )
    ap.add_argument("--first-trial", type=int, default=trial.GATE_UNSEEN.start)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument(
        "--blind-s", type=float, default=1.0, help="seconds without an object point that count"
    )
    args = ap.parse_args(argv)
    if args.trials < 1 or not args.blind_s > 0.0:
        ap.error("--trials must be >= 1 and --blind-s > 0")
    specs = resolve_objects(args.objects.split(","))
    cfg = load_env_config(None, read_card(args.model))
    policy = LearnedPolicy(args.model)
    blind_steps = int(round(args.blind_s / cfg.control_dt))
    indices = range(args.first_trial, args.first_trial + args.trials)
    tot = np.zeros(4, int)  # trials, lifted, out of view, lifted out of view
    print(f"{'object':24s} lifted  out of view (lifted)  travel m (median)")
    for spec in specs:
        rec = ViewRecorder()
        res = trial.run_trials(policy, spec, args.task, indices, config=cfg, on_step=rec.on_step)
        ok = np.array([r.success for r in res])
        out = rec.last_seen < cfg.max_steps - blind_steps
        travel = np.linalg.norm(rec.end - rec.start, axis=1)
        row = np.array([len(res), ok.sum(), out.sum(), (ok & out).sum()])
        tot += row
        n, lifted, nout, lout = row
        print(
            f"{spec.name:24s} {lifted:3d}/{n:<3d} {nout:4d} ({lout}){'':14s}{np.median(travel):.2f}"
        )
    n, lifted, nout, lout = tot
    print(
        f"all: lifted {lifted}/{n}; out of view for the last {args.blind_s:g} s {nout}, of them "
        f"lifted {lout} ({args.task}, trials {indices.start}-{indices.stop - 1})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
