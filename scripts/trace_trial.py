"""Print the timeline of one trial: where the hand and the object are, what the policy does.

The trial runner's start for (object, task, index) and its seed, run in the learning
environment for the 8 s of interaction (no lift test), one line every `--every` policy steps:

    python scripts/trace_trial.py 013_apple close_fingers 0 --model models/ppo_grasp

Columns: time (s), wrist x y z yaw (m, rad), the object's centre of mass in the palm frame (m;
x along the palm normal), its speed (m/s), the three proximal angles (rad), the action
(normalised), whether the cameras see the object (valid), an outer-surface contact, and which of
the grasp parts touch it with an inner surface.
"""

from __future__ import annotations

import argparse

import numpy as np

from grasp_learning.env import GraspVecEnv
from grasp_learning.evaluate import load_env_config, resolve_objects
from grasp_learning.trial import TASKS, trial_seed
from grasp_msgs_py import hand, obs_layout
from grasp_policy_node.policy import LearnedPolicy, read_card

KINDS = {"close_fingers": "close_fingers", "shallow_grasp": "shallow_grasp"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("object", help="a YCB name, cube, or a mesh/variant as grasp_eval takes")
    ap.add_argument("task", choices=[t for t in TASKS if t != "reactive"])
    ap.add_argument("index", type=int, help="trial index (the seed is fixed by it)")
    ap.add_argument("--model", default="models/ppo_grasp")
    ap.add_argument("--every", type=int, default=10, help="print every N policy steps")
    args = ap.parse_args(argv)
    if args.every < 1:
        ap.error("--every must be >= 1")
    cfg = load_env_config(None, read_card(args.model))
    policy = LearnedPolicy(args.model)
    spec = resolve_objects([args.object])[0]
    env = GraspVecEnv(1, cfg, objects=[spec])
    env.rngs[0] = np.random.default_rng(trial_seed(spec.name, args.task, args.index))
    motion = args.task if args.task in ("slide", "carried") else "static"
    env.force_start(0, obj=0, kind=KINDS.get(args.task, "normal"), motion=motion)
    obs = env.reset()
    policy.reset(np.arange(1))
    sim = env.sim
    valid = obs_layout.SLICES["valid"]
    for k in range(cfg.max_steps):
        a = policy(obs)
        obs, _, term, _, _, c = env.advance(a)
        if k % args.every and not term[0]:
            continue
        rot, pos = sim.palm_pose()
        rel = rot[0].T @ (sim.object_com()[0] - pos[0])
        parts = zip(hand.GRASP_PARTS, c.inner_parts[0], strict=True)
        inner = ",".join(p for p, t in parts if t) or "-"
        print(f"t={(k + 1) * cfg.control_dt:4.2f} wrist={np.round(sim.wrist_q()[0], 3)} "
              f"obj_palm={np.round(rel, 3)} v={np.linalg.norm(sim.object_vel()[0, :3]):.2f} "
              f"prox={np.round(sim.finger_q()[0, [1, 4, 6]], 2)} a={np.round(a[0], 2)} "
              f"valid={obs[0, valid][0]:.0f} outer={int(c.outer[0])} inner={inner}")  # fmt: skip
        if term[0]:
            print("ended early:", "self-collision" if c.self_collision[0] else "hand on the ground")
            break
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
