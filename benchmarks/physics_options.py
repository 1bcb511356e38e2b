"""What cheaper physics settings would buy, and cost: env steps/s, or grasp trials, per variant.

MuJoCo combines two geoms' condim by the maximum unless one has a higher `priority`, so hand
geoms with priority 1 and condim 3 (or 4) make every hand-object contact pure sliding friction
(or sliding + torsional) while round objects keep condim 6 against the ground. The solver
variants loosen the Newton solver's tolerance (1e-8 -> 1e-6) or cap its iterations (100 -> 10).
"multi-contact off" keeps one contact per pair of convex geoms (MuJoCo's multiccd off), the
largest saving `physics_profile.py` finds. Each changes the simulation, which is why the project
does not use them; this measures the gain. Each variant runs the scripted baseline in a
`GraspVecEnv` for whole episodes; variants alternate, repeated.

`--eval VARIANT -- ARGS` measures the cost instead: `grasp_eval ARGS` (the trial runner) with
every model patched by the variant, e.g. the shipped policy on the unseen objects:

    python benchmarks/physics_options.py [--n-envs 128] [--steps 200] [--repeats 2]
    python benchmarks/physics_options.py --eval "multi-contact off" -- --policy learned \
        --objects test --tasks static --trials 10
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager

import mujoco
import numpy as np

from grasp_learning.env import GraspVecEnv
from grasp_policy_node.scripted import ScriptedPolicy
from grasp_sim_node import scene
from grasp_sim_node import sim as simmod


def hand_condim(condim: int) -> Callable[[mujoco.MjModel], None]:
    def patch(m: mujoco.MjModel) -> None:
        for g in scene.HAND_GEOMS:
            i = m.geom(g.name).id
            m.geom_priority[i], m.geom_condim[i] = 1, condim

    return patch


def solver(tolerance: float | None = None, iterations: int | None = None):
    def patch(m: mujoco.MjModel) -> None:
        if tolerance is not None:
            m.opt.tolerance = tolerance
        if iterations is not None:
            m.opt.iterations = iterations

    return patch


def multi_contact_off(m: mujoco.MjModel) -> None:
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MULTICCD


Patch = Callable[[mujoco.MjModel], None]
VARIANTS: dict[str, Patch | None] = {
    "default (as simulated)": None,
    "hand condim 3": hand_condim(3),
    "hand condim 4": hand_condim(4),
    "solver tolerance 1e-6": solver(tolerance=1e-6),
    "solver iterations 10": solver(iterations=10),
    "multi-contact off": multi_contact_off,
}


@contextmanager
def patched_models(patch: Patch | None):
    """Every model `scene.build_models` makes inside the block gets the variant's patch."""
    build = simmod.scene.build_models

    def patched(objs):
        models = build(objs)
        for m in models if patch is not None else ():
            patch(m)
        return models

    simmod.scene.build_models = patched
    try:
        yield
    finally:
        simmod.scene.build_models = build


def run(n_envs: int, steps: int, patch: Patch | None) -> tuple[float, float]:
    """(env steps/s, physics us per env step) of one variant."""
    with patched_models(patch):
        env = GraspVecEnv(n_envs, seed=0)
    policy = ScriptedPolicy(n_envs)
    obs = env.reset()
    policy.reset()
    physics = 0.0
    step = env.sim.step

    def timed(*a, **k):
        nonlocal physics
        t = time.perf_counter()
        step(*a, **k)
        physics += time.perf_counter() - t

    env.sim.step = timed
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(policy(obs))
        policy.reset(np.flatnonzero(term | trunc))
    wall = time.perf_counter() - t0
    return n_envs * steps / wall, physics / (n_envs * steps) * 1e6


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    split = argv.index("--") if "--" in argv else len(argv)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-envs", type=int, default=128)
    ap.add_argument("--steps", type=int, default=200, help="vector steps per variant (200 = 8 s)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument(
        "--eval",
        metavar="VARIANT",
        choices=list(VARIANTS),
        help="run grasp_eval with the arguments after -- on this variant",
    )
    args = ap.parse_args(argv[:split])
    if args.eval is not None:
        from grasp_learning import evaluate

        print(f"grasp_eval with physics variant {args.eval!r}", flush=True)
        with patched_models(VARIANTS[args.eval]):
            return evaluate.main(argv[split + 1 :])
    if split < len(argv):
        ap.error("arguments after -- go to grasp_eval, with --eval VARIANT")
    if args.n_envs < 1 or args.steps < 1 or args.repeats < 1:
        ap.error("--n-envs, --steps and --repeats must be >= 1")
    rows: dict[str, list[tuple[float, float]]] = {k: [] for k in VARIANTS}
    print(f"load average {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs) before", flush=True)
    for _ in range(args.repeats):
        for name, patch in VARIANTS.items():
            rows[name].append(run(args.n_envs, args.steps, patch))
            print(f"  {name}: {rows[name][-1][0]:.0f} env steps/s", flush=True)
    base = np.mean([r[0] for r in rows["default (as simulated)"]])
    print(f"\n{args.n_envs} envs, {args.steps} steps, mean of {args.repeats}")
    print(f"{'variant':24s} {'env steps/s':>11s} {'physics us/step':>15s} {'vs default':>10s}")
    for name, r in rows.items():
        rate, phys = np.mean([x[0] for x in r]), np.mean([x[1] for x in r])
        print(f"{name:24s} {rate:11.0f} {phys:15.0f} {rate / base:10.2f}")
    print(f"load average {os.getloadavg()[0]:.2f} after")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
