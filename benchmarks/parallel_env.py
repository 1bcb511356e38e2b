"""Full env steps per second: one `GraspVecEnv` process against `ParallelVecEnv`'s two workers.

Inside one process MuJoCo steps and ray-casts on both cores while the numpy stages run on one;
two worker processes (each with half of the envs and one MuJoCo thread) run everything on both.
The scripted baseline drives the same envs (default config: training objects, start mix) in
both, alternating the two forms `--repeats` times so the machine's drift hits both alike.

    python benchmarks/parallel_env.py [--n-envs 64] [--steps 100] [--repeats 2]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def rate(
    kind: str, n_envs: int, steps: int, warmup: int, seed: int = 0, substeps: int | None = None
) -> float:
    """Env steps/s of `steps` timed vector steps (the scripted policy's time included);
    substeps: PD substeps per env step (default: the config's)."""
    from grasp_learning.config import default_config
    from grasp_learning.env import GraspVecEnv
    from grasp_learning.parallel_env import ParallelVecEnv
    from grasp_policy_node.scripted import ScriptedPolicy

    cfg = default_config()
    if substeps is not None:
        cfg.n_substeps = substeps
    env = (
        GraspVecEnv(n_envs, cfg, seed=seed)
        if kind == "one process"
        else ParallelVecEnv(n_envs, cfg, seed=seed, n_workers=2)
    )
    try:
        policy = ScriptedPolicy(n_envs, scale=cfg.action)
        obs = env.reset()
        for _ in range(warmup):
            obs = env.step(policy(obs))[0]
        t0 = time.perf_counter()
        for _ in range(steps):
            obs = env.step(policy(obs))[0]
        return n_envs * steps / (time.perf_counter() - t0)
    finally:
        if hasattr(env, "close"):
            env.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n-envs", type=int, default=64, help="even: split over two workers")
    ap.add_argument("--steps", type=int, default=100, help="timed vector steps per repeat")
    ap.add_argument("--warmup", type=int, default=10, help="untimed vector steps first")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args(argv)
    if args.n_envs < 2 or args.n_envs % 2:
        ap.error(f"--n-envs must be even and >= 2, got {args.n_envs}")
    if args.steps < 1 or args.repeats < 1 or args.warmup < 0:
        ap.error("--steps and --repeats must be >= 1, --warmup >= 0")
    print(
        f"load average {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs) before; "
        f"{args.n_envs} envs x {args.steps} steps",
        flush=True,
    )
    got: dict[str, list[float]] = {"one process": [], "two workers": []}
    for _ in range(args.repeats):
        for kind in got:
            got[kind].append(rate(kind, args.n_envs, args.steps, args.warmup))
            print(
                f"  {kind:12s} {got[kind][-1]:7.0f} env steps/s (load {os.getloadavg()[0]:.2f})",
                flush=True,
            )
    one, two = (float(np.median(v)) for v in got.values())
    print(
        f"median: one process {one:.0f}, two workers {two:.0f} env steps/s; "
        f"two workers / one process {two / one:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
