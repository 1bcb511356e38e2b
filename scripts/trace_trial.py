"""Print the timeline of one trial: where the hand and the object are, what the policy does.

The trial runner's starts and seeds, batched as `grasp_eval --trials N --first-trial F` batches
them (batched inference can differ from one-by-one in the last bits, and a grasp amplifies
that), run in the learning environment for the 8 s of interaction (no lift test); one line
every `--every` policy steps for the chosen trial:

    python scripts/trace_trial.py 013_apple close_fingers 0 --model models/ppo_grasp

Columns: time (s), wrist x y z yaw (m, rad), the object's centre of mass in the palm frame (m;
x along the palm normal), its speed (m/s), how upright it is (the world z of its body z axis:
1 standing, 0 on its side), the three proximal angles (rad), the action
(normalised), whether the cameras see the object (valid), an outer-surface contact, and which of
the grasp parts touch it with an inner surface.
"""

from __future__ import annotations

import argparse

import numpy as np

from grasp_learning.env import GraspVecEnv
from grasp_learning.evaluate import load_env_config, resolve_objects
from grasp_learning.trial import REACTIVE, TASKS, prepare_trials, reactive_push
from grasp_msgs_py import hand, obs_layout
from grasp_policy_node.policy import LearnedPolicy, read_card
from grasp_sim_node.sim import quat_to_mat


def batch(index: int, trials: int, first_trial: int | None) -> list[int]:
    """The batch's trial indices: from `first_trial`, or else the block of `trials` that holds
    `index`, as the commands' ranges (10-19, 20-29, ...) batch it."""
    first = index - index % trials if first_trial is None else first_trial
    return list(range(first, first + trials))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("object", help="a YCB name, cube, or a mesh/variant as grasp_eval takes")
    ap.add_argument("task", choices=TASKS)
    ap.add_argument("index", type=int, help="trial index (the seed is fixed by it)")
    ap.add_argument("--model", default="models/ppo_grasp")
    ap.add_argument("--trials", type=int, default=10, help="the batch, as grasp_eval --trials")
    ap.add_argument(
        "--first-trial",
        type=int,
        default=None,
        help="as grasp_eval --first-trial (default: the block of --trials that holds index)",
    )
    ap.add_argument("--every", type=int, default=10, help="print every N policy steps")
    args = ap.parse_args(argv)
    if args.every < 1 or args.trials < 1:
        ap.error("--every and --trials must be >= 1")
    indices = batch(args.index, args.trials, args.first_trial)
    if args.index not in indices:
        ap.error(f"index {args.index} is not in the batch {indices[0]}-{indices[-1]}")
    e = indices.index(args.index)
    cfg = load_env_config(None, read_card(args.model))
    policy = LearnedPolicy(args.model)
    spec = resolve_objects([args.object])[0]
    env = GraspVecEnv(len(indices), cfg, objects=[spec])
    seeds = prepare_trials(env, spec.name, args.task, indices)
    push_rng = [np.random.default_rng([s, 1]) for s in seeds]  # as run_trials draws them
    pushed = np.zeros(len(indices), bool) if args.task == REACTIVE else np.ones(len(indices), bool)
    obs = env.reset()
    policy.reset(np.arange(len(indices)))
    sim = env.sim
    valid = obs_layout.SLICES["valid"]
    for k in range(cfg.max_steps):
        a = policy(obs)
        obs, _, term, _, _, c = env.advance(a)
        if not pushed.all():
            for p in reactive_push(env, ~pushed, push_rng):
                pushed[p] = True
                if p == e:
                    print(f"t={(k + 1) * cfg.control_dt:4.2f} pushed")
        if k % args.every and not term[e]:
            continue
        rot, pos = sim.palm_pose()
        rel = rot[e].T @ (sim.object_com()[e] - pos[e])
        parts = zip(hand.GRASP_PARTS, c.inner_parts[e], strict=True)
        inner = ",".join(p for p, t in parts if t) or "-"
        print(
            f"t={(k + 1) * cfg.control_dt:4.2f} wrist={np.round(sim.wrist_q()[e], 3)} "
            f"obj_palm={np.round(rel, 3)} v={np.linalg.norm(sim.object_vel()[e, :3]):.2f} "
            f"up={quat_to_mat(sim.object_pose()[1][e])[2, 2]:.2f} "
            f"prox={np.round(sim.finger_q()[e, [1, 4, 6]], 2)} a={np.round(a[e], 2)} "
            f"valid={obs[e, valid][0]:.0f} outer={int(c.outer[e])} inner={inner}"
        )
        if term[e]:
            print("ended early:", "self-collision" if c.self_collision[e] else "hand on the ground")
            break
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
