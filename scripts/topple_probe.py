"""Probe: which trials end with the object knocked over, and does the policy lift those?

The reactive task's push (REACTIVE_SPEED at the centre of mass once the hand is within
REACTIVE_DISTANCE) tips tall objects onto their side. This probe runs the trial runner's trials
and records, per trial, the largest tilt of the object's body z axis from its start during the
interaction; a trial whose tilt passed `--toppled` degrees counts as toppled:

    python scripts/topple_probe.py --model runs/grasp_s1/best --task reactive
    python scripts/topple_probe.py --model still --task slide   # what falls with no hand moving

Per object: lifted / trials, toppled trials, and lifted of the toppled and of the upright ones.
`--model still` is an open hand that never moves (the zero action): what the start itself
knocks over (a reactive push never fires for it: the hand never comes close). `--push-speeds`
pushes each object alone instead, far from the hand, as the reactive push does (a velocity
change at the centre of mass, `reactive.push_vector`'s random horizontal directions) at each
speed, and counts the falls:

    python scripts/topple_probe.py --push-speeds 0.25,0.5,0.75,1.25
"""

from __future__ import annotations

import argparse

import numpy as np

from grasp_learning import trial
from grasp_learning.evaluate import load_env_config, resolve_objects
from grasp_msgs_py import actions, hand
from grasp_msgs_py.services import REACTIVE_SPEED
from grasp_policy_node.policy import LearnedPolicy, read_card
from grasp_sim_node import reactive
from grasp_sim_node.sim import GraspSim, body_z, tilt


class StillHand:
    """The zero action: an open hand with zero spread and a wrist that does not move."""

    def reset(self, env_ids=None) -> None:
        pass

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros((len(obs), actions.ACTION_SIZE))


class TiltRecorder:
    """`run_trials`' on_step: the largest angle (deg) of each env's object z axis from the
    one it had after the first control step, over the interaction."""

    def __init__(self) -> None:
        self.z0: np.ndarray | None = None
        self.max_deg: np.ndarray | None = None

    def on_step(self, k: int, env, _action: np.ndarray) -> None:
        self.record(k, env.sim)

    def record(self, k: int, sim) -> None:
        """After control step k of the simulation `sim` (a new batch at k = 0)."""
        z = body_z(sim.object_pose()[1])
        if k == 0 or self.z0 is None:
            self.z0, self.max_deg = z, np.zeros(len(z))
        self.max_deg = np.maximum(self.max_deg, np.degrees(tilt(z, self.z0)))


PUSH_SETTLE_STEPS = 5  # control steps before the push
PUSH_WATCH_STEPS = 60  # control steps (2.4 s) watched after it


def pushed_alone(spec, speed: float, n: int, seed: int = 0) -> np.ndarray:
    """Largest tilt (deg) of `n` copies of the object, each at a random yaw 0.45 m in front of
    the palm, pushed once at `speed` m/s in a random horizontal direction; the hand stays open
    and still."""
    rng = np.random.default_rng(seed)
    sim = GraspSim([spec], n)
    _rot, pos = hand.palm_pose_world(np.zeros(4))
    sim.reset(
        np.arange(n),
        np.zeros(n, int),
        np.tile(pos[:2] + np.array([0.45, 0.0]), (n, 1)),
        rng.uniform(0.0, 2.0 * np.pi, n),
    )
    rec, still = TiltRecorder(), (np.zeros((n, 3)), np.zeros((n, 4)))
    for k in range(PUSH_SETTLE_STEPS + PUSH_WATCH_STEPS):
        if k == PUSH_SETTLE_STEPS:
            dv = np.array([reactive.push_vector(rng) for _ in range(n)])
            sim.push(np.arange(n), dv * speed / REACTIVE_SPEED)
        sim.set_command(*still)
        sim.step()
        rec.record(k, sim)
    return rec.max_deg


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="models/ppo_grasp", help="a policy folder, or still")
    ap.add_argument("--task", default=trial.REACTIVE, choices=trial.TASKS)
    ap.add_argument(
        "--objects", default="test", help="as grasp_eval's: train, test, all, names, meshes"
    )
    ap.add_argument("--first-trial", type=int, default=trial.GATE_UNSEEN.start)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--toppled", type=float, default=45.0, help="tilt (deg) that counts")
    ap.add_argument(
        "--push-speeds", help="comma-separated m/s: push each object alone, --trials times each"
    )
    args = ap.parse_args(argv)
    if args.trials < 1 or not 0.0 < args.toppled < 180.0:
        ap.error("--trials must be >= 1 and --toppled in (0, 180)")
    specs = resolve_objects(args.objects.split(","))
    if args.push_speeds is not None:
        try:
            speeds = [float(v) for v in args.push_speeds.split(",")]
        except ValueError:
            ap.error(f"--push-speeds: not comma-separated numbers: {args.push_speeds!r}")
        if not speeds or any(v <= 0.0 for v in speeds):
            ap.error("--push-speeds must be positive")
        print(f"{'object':24s} " + " ".join(f"{v:>8g}" for v in speeds) + "  m/s: toppled of")
        for spec in specs:
            down = [int((pushed_alone(spec, v, args.trials) > args.toppled).sum()) for v in speeds]
            print(f"{spec.name:24s} " + " ".join(f"{d:>8d}" for d in down) + f"  {args.trials}")
        return 0
    still = args.model == "still"
    cfg = load_env_config(None, None if still else read_card(args.model))
    policy = StillHand() if still else LearnedPolicy(args.model)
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
