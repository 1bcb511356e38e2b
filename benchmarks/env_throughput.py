"""Full `GraspVecEnv` steps per second against physics alone on the same scenes and commands.

One env step = action filter -> PD targets -> 20 substeps -> both ray-cast cameras ->
perception (segmentation, dense cloud, key points, d/V, down-sampling) -> reward -> auto-reset.
The scripted baseline drives the envs (training objects, the default start mix, static), so the
scenes go through reaching, contact and grasping. Stages are timed by wrapping the env's
`sim.step`, `sim.cast`, `sim.contacts`, `perception.process`, the reward terms and `reset_envs`
(exclusive times: a reset's own cast counts as cast); "python" is the rest of `env.step`.

Physics alone: the batch state just before each of the run's `sim.step` calls is recorded, then
each is restored (untimed) and `GraspSim.step` timed again: the same scenes, the same commands.

Two workers (`--workers`, on by default for even N): the same N envs as `ParallelVecEnv`, two
processes of N/2 envs with one MuJoCo thread each (the form training uses with `n_workers: 2`;
the same episodes), timed over the same number of steps, policy included; compared with the
physics alone of the one-process run.

The machine probe (`machine_probe.py`: one fixed `mj_step` workload on one core and on both at
once) is printed and recorded before and after, so that runs of different hours or machines can
be told apart from changes of the code.

`--substeps N` is a what-if, not a setting of the stack: the env at another policy rate (10: 50
Hz, half the physics per step), to tell what a different control rate would buy before anyone
retrains for it. Use twice the steps at 10 substeps to cover the same whole episodes.

    python benchmarks/env_throughput.py [--n-envs 8 16 32] [--steps 100] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from machine_probe import describe, probe  # benchmarks/machine_probe.py
from parallel_env import rate as worker_rate  # benchmarks/parallel_env.py

from grasp_learning import env as envmod
from grasp_learning.config import default_config
from grasp_learning.env import GraspVecEnv
from grasp_learning.machine import cpu_model
from grasp_policy_node.scripted import ScriptedPolicy

STAGES = ("physics", "cast", "contacts", "perception", "reward", "reset")


class StageTimer:
    """Exclusive wall time per stage of nested, wrapped calls."""

    def __init__(self) -> None:
        self.total = dict.fromkeys(STAGES, 0.0)
        self.calls = dict.fromkeys(STAGES, 0)
        self._stack: list[float] = []  # time spent in children of each open call

    def wrap(self, stage: str, fn: Callable) -> Callable:
        def timed(*args, **kwargs):
            self._stack.append(0.0)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                children = self._stack.pop()
                self.total[stage] += dt - children
                self.calls[stage] += 1
                if self._stack:
                    self._stack[-1] += dt

        return timed

    def reset(self) -> None:
        self.total = dict.fromkeys(STAGES, 0.0)
        self.calls = dict.fromkeys(STAGES, 0)


def snapshot(sim) -> dict:
    """Everything `GraspSim.step` reads: the batch state and each env's object (its model)."""
    return {"state": sim.batch.state.copy(), "active": sim.active.copy()}


def restore(sim, snap: dict) -> None:
    sim.batch.state[:] = snap["state"]
    sim.active[:] = snap["active"]
    sim.use_models()


def instrument(env: GraspVecEnv, timer: StageTimer, snapshots: list) -> Callable[[], None]:
    """Wrap the env's stages (instance attributes; the reward function in the env's module);
    returns the function that undoes the module patch."""
    sim = env.sim
    step = sim.step

    def recorded_step(*args, **kwargs):
        if not args and not kwargs:  # the env's control step (not a key state's closing)
            snapshots.append(snapshot(sim))
        return step(*args, **kwargs)

    sim.step = timer.wrap("physics", recorded_step)
    sim.cast = timer.wrap("cast", sim.cast)
    sim.contacts = timer.wrap("contacts", sim.contacts)
    env.perception.process = timer.wrap("perception", env.perception.process)
    env.reset_envs = timer.wrap("reset", env.reset_envs)
    terms, total = envmod.reward.reward_terms, envmod.reward.total_reward
    envmod.reward.reward_terms = timer.wrap("reward", terms)
    envmod.reward.total_reward = timer.wrap("reward", total)

    def undo() -> None:
        envmod.reward.reward_terms, envmod.reward.total_reward = terms, total

    return undo


def run(
    n_envs: int,
    steps: int,
    warmup: int,
    seed: int,
    nthread: int | None = None,
    substeps: int | None = None,
) -> dict:
    cfg = default_config()
    if nthread is not None:
        cfg.nthread = nthread
    if substeps is not None:
        cfg.n_substeps = substeps
    env = GraspVecEnv(n_envs, cfg, seed=seed)
    policy = ScriptedPolicy(n_envs)
    obs = env.reset()
    policy.reset()
    for _ in range(warmup):
        obs, *_ = env.step(policy(obs))
    timer, snaps = StageTimer(), []
    undo = instrument(env, timer, snaps)
    try:
        wall, resets = 0.0, 0
        for _ in range(steps):
            act = policy(obs)
            t0 = time.perf_counter()
            obs, _, term, trunc, _ = env.step(act)
            wall += time.perf_counter() - t0
            done = np.flatnonzero(term | trunc)
            resets += len(done)
            policy.reset(done)
    finally:
        undo()
    # physics alone: GraspSim.step from each recorded state (the env's own sim and commands)
    sim, step = env.sim, type(env.sim).step
    physics_only = 0.0
    for s in snaps:
        restore(sim, s)
        t0 = time.perf_counter()
        step(sim)
        physics_only += time.perf_counter() - t0
    stages = dict(timer.total)
    stages["python"] = wall - sum(stages.values())
    dt = sim.control_dt
    env_rate = n_envs * steps / wall
    phys_rate = n_envs * steps / physics_only
    return {
        "n_envs": n_envs,
        "steps": steps,
        "resets": resets,
        "wall_s": wall,
        "env_steps_per_s": env_rate,
        "physics_steps_per_s": phys_rate,
        "env_sim_s_per_s": env_rate * dt,
        "physics_sim_s_per_s": phys_rate * dt,
        "ratio": env_rate / phys_rate,
        "stage_us_per_env_step": {k: v / (n_envs * steps) * 1e6 for k, v in stages.items()},
        "stage_fraction": {k: v / wall for k, v in stages.items()},
        "physics_only_us_per_env_step": physics_only / (n_envs * steps) * 1e6,
        "loadavg": list(os.getloadavg()),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-envs", type=int, nargs="+", default=[8, 16, 32])
    ap.add_argument("--steps", type=int, default=100, help="timed vector steps per N")
    ap.add_argument("--warmup", type=int, default=10, help="untimed vector steps first")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, metavar="OUT", help="write the numbers here")
    ap.add_argument(
        "--no-workers", dest="workers", action="store_false", help="skip the two-worker form"
    )
    ap.add_argument(
        "--nthread",
        type=int,
        default=None,
        help="MuJoCo threads of the one-process form (default: the config's, 2)",
    )
    ap.add_argument(
        "--substeps",
        type=int,
        default=None,
        help="what-if: 2 ms PD substeps per env step, another policy rate (default: "
        "the config's 20, 25 Hz, which the shipped policy runs at)",
    )
    args = ap.parse_args(argv)
    if any(n < 1 for n in args.n_envs):
        ap.error("--n-envs: each count must be >= 1")
    if args.steps < 1 or args.warmup < 0:
        ap.error("--steps must be >= 1 and --warmup >= 0")
    if args.nthread is not None and args.nthread < 1:
        ap.error(f"--nthread must be >= 1, got {args.nthread}")
    if args.substeps is not None and args.substeps < 1:
        ap.error(f"--substeps must be >= 1, got {args.substeps}")
    shipped, what_if = default_config(), default_config()
    if args.substeps is not None:
        what_if.n_substeps = args.substeps
    substeps = what_if.n_substeps
    load0 = os.getloadavg()
    cpu = cpu_model()
    print(
        f"load average {' '.join(f'{x:.2f}' for x in load0)} ({os.cpu_count()} CPUs: {cpu}) before",
        flush=True,
    )
    probe0 = probe()
    print(f"{describe(probe0)} before", flush=True)
    if substeps != shipped.n_substeps:
        print(
            f"what-if: {substeps} substeps per env step ({1 / what_if.control_dt:.4g} Hz policy; "
            f"the shipped policy runs at {shipped.n_substeps})",
            flush=True,
        )
    rows = []
    for n in args.n_envs:
        rows.append(run(n, args.steps, args.warmup, args.seed, args.nthread, substeps))
        r = rows[-1]
        if args.workers and n % 2 == 0:
            r["workers_env_steps_per_s"] = worker_rate(
                "two workers", n, args.steps, args.warmup, args.seed, substeps
            )
            r["workers_ratio"] = r["workers_env_steps_per_s"] / r["physics_steps_per_s"]
            r["workers_loadavg"] = list(os.getloadavg())
        print(
            f"  N={n}: {r['steps']} steps in {r['wall_s']:.1f} s, {r['resets']} resets, "
            f"load {' '.join(f'{x:.2f}' for x in r['loadavg'])}",
            flush=True,
        )

    print("\nThroughput (env-steps/s = N x vector steps/s; sim-s/s = simulated s per wall s)")
    print(
        f"{'N':>3s} {'env steps/s':>11s} {'sim-s/s':>8s} {'physics steps/s':>15s} "
        f"{'sim-s/s':>8s} {'env/physics':>11s} {'load 1 min':>10s}"
    )
    for r in rows:
        print(
            f"{r['n_envs']:3d} {r['env_steps_per_s']:11.0f} {r['env_sim_s_per_s']:8.2f} "
            f"{r['physics_steps_per_s']:15.0f} {r['physics_sim_s_per_s']:8.2f} "
            f"{r['ratio']:11.2f} {r['loadavg'][0]:10.2f}"
        )
    two = [r for r in rows if "workers_env_steps_per_s" in r]
    if two:
        print("\nTwo worker processes (ParallelVecEnv, one MuJoCo thread each), the same N envs")
        print(
            f"{'N':>3s} {'env steps/s':>11s} {'sim-s/s':>8s} {'vs physics alone':>16s} "
            f"{'vs one process':>14s} {'load 1 min':>10s}"
        )
        for r in two:
            w = r["workers_env_steps_per_s"]
            sim_s = w * r["env_sim_s_per_s"] / r["env_steps_per_s"]
            print(
                f"{r['n_envs']:3d} {w:11.0f} {sim_s:8.2f} {r['workers_ratio']:16.2f}"
                f" {w / r['env_steps_per_s']:14.2f} "
                f"{r['workers_loadavg'][0]:10.2f}"
            )
    names = list(rows[0]["stage_us_per_env_step"])
    print("\nPer-stage cost, microseconds per env step (share of env.step time)")
    print(f"{'stage':12s}" + "".join(f"{'N=' + str(r['n_envs']):>16s}" for r in rows))
    for k in names:
        cells = [
            f"{r['stage_us_per_env_step'][k]:9.0f} ({r['stage_fraction'][k]:4.0%})" for r in rows
        ]
        print(f"{k:12s}" + "".join(cells))
    print(f"{'total':12s}" + "".join(f"{1e6 / r['env_steps_per_s']:9.0f}{'':7s}" for r in rows))
    print(
        f"{'phys. alone':12s}"
        + "".join(f"{r['physics_only_us_per_env_step']:9.0f}{'':7s}" for r in rows)
    )
    load1 = os.getloadavg()
    probe1 = probe()
    print(f"\nload average {' '.join(f'{x:.2f}' for x in load1)} after")
    print(f"{describe(probe1)} after")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        out = {
            "load_before": list(load0),
            "load_after": list(load1),
            "cpus": os.cpu_count(),
            "cpu_model": cpu,
            "probe_before": probe0,
            "probe_after": probe1,
            "n_substeps": substeps,
            "runs": rows,
        }
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
