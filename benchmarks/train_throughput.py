"""The recipe's training env steps/s against the env's best two-worker rate, in the same run.

Training = `grasp_train`'s loop on configs/grasp.json (rollouts through the two worker
processes, VecNormalize, the PPO update and the progress log; the periodic evaluation apart),
timed between the first and the last rollout's log line so that start-up is left out. A recipe
whose schedule changes what an update costs (`batch_size`, `n_epochs`) is timed in each of
those stages (the stage's values fixed) and its rate is the whole budget's: steps over the
sum of each stage's steps at its rate. The update's share of each stage's time is printed
(where the rest of the time goes: the update, while the workers wait). The env rate =
`benchmarks/parallel_env.py`'s two workers driven by the scripted baseline, at each `--n-envs`,
the best kept. The two alternate `--repeats` times (medians reported) so that the machine's
drift hits both alike; the machine probe and the load are printed before and after.

The evaluation's share of a training run's wall time is estimated from one evaluation (the
recipe's trials) against the training time of `eval_every` steps at the measured rate.

    python benchmarks/train_throughput.py [--rollouts 4] [--repeats 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from machine_probe import describe, probe  # benchmarks/machine_probe.py
from parallel_env import rate as env_rate  # benchmarks/parallel_env.py

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "configs" / "grasp.json"


COST_KEYS = ("batch_size", "n_epochs")  # the scheduled trainer values an update's cost follows


def update_stages(config: Path) -> list[tuple[float, dict[str, int]]]:
    """The recipe's stages of one update cost: (share of the budget, the values it runs with)."""
    from grasp_learning.schedule import Schedule
    from grasp_learning.train import TrainConfig

    cfg = TrainConfig.from_file(config)
    sched, total = Schedule(cfg.schedule), cfg.total_timesteps
    cuts = {0.0} | {
        float(n)
        for k in COST_KEYS
        if k in sched.curves
        for n in sched.curves[k].steps
        if 0 < n < total
    }
    starts = sorted(cuts)
    stages: list[tuple[float, dict[str, int]]] = []
    for a, b in zip(starts, [*starts[1:], float(total)], strict=True):
        values = {k: int(sched.value(k, a, getattr(cfg, k))) for k in COST_KEYS}
        if stages and stages[-1][1] == values:
            stages[-1] = (stages[-1][0] + (b - a) / total, values)
        else:
            stages.append(((b - a) / total, values))
    return stages


def train_rate(
    config: Path, rollouts: int, seed: int = 0, fixed: dict[str, int] | None = None
) -> tuple[float, float]:
    """Env steps/s of `rollouts` rollouts and updates of the config's training loop (with the
    `fixed` trainer values, unscheduled), and the updates' share of that time."""
    from stable_baselines3 import PPO

    from grasp_learning.train import TrainConfig, train

    cfg = TrainConfig.from_file(config)
    for k, v in (fixed or {}).items():
        setattr(cfg, k, v)
        cfg.schedule.pop(k, None)
    cfg.seed = seed
    cfg.total_timesteps = cfg.n_envs * cfg.n_steps * (rollouts + 1)
    cfg.eval_every = 10 * cfg.total_timesteps  # the evaluation is measured on its own
    cfg.checkpoint_minutes = 1e6
    cfg.final_eval = False
    spent: list[float] = []
    update = PPO.train

    def timed_update(self) -> None:
        t = time.perf_counter()
        update(self)
        spent.append(time.perf_counter() - t)

    PPO.train = timed_update
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run = Path(tmp) / "run"
            train(cfg, run)
            with open(run / "progress.csv", newline="") as f:
                rows = list(csv.DictReader(f))
    finally:
        PPO.train = update
    # from the end of the first rollout (start-up, first reset) to the end of the last: the
    # updates after the first `rollouts` rollouts lie in between
    first, last = rows[0], rows[-1]
    seconds = float(last["wall_s"]) - float(first["wall_s"])
    return (int(last["steps"]) - int(first["steps"])) / seconds, sum(spent[:rollouts]) / seconds


def recipe_rate(rates: list[float], stages: list[tuple[float, dict]]) -> float:
    """The whole budget's env steps/s from each stage's rate and share of the steps."""
    return 1.0 / sum(share / r for r, (share, _) in zip(rates, stages, strict=True))


def eval_seconds(config: Path) -> float:
    """Wall time of one training-time evaluation of an untrained policy with the recipe's
    trials (the same trial count as at any later point; the policy's skill changes little)."""
    from grasp_learning.train import TrainConfig, evaluate, make_model, make_venv

    cfg = TrainConfig.from_file(config)
    cfg.n_envs, cfg.n_workers, cfg.n_steps, cfg.batch_size = 2, 1, 64, 128
    venv = make_venv(cfg)
    try:
        model = make_model(cfg, venv)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            evaluate(model, venv, cfg, Path(tmp) / "last", {"config": cfg.to_dict()})
            return time.perf_counter() - t0
    finally:
        venv.close()


def _shown(path: Path) -> str:
    """A path as the repository's (relative) where it is inside it: the JSON is committed."""
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=RECIPE, help="training config (the recipe)")
    ap.add_argument("--rollouts", type=int, default=4, help="timed rollouts per training repeat")
    ap.add_argument("--n-envs", type=int, nargs="+", default=[64, 128, 256], help="env rates")
    ap.add_argument("--env-steps", type=int, default=100, help="timed vector steps per env rate")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-eval", action="store_true", help="skip the evaluation's share")
    ap.add_argument("--json", type=Path, metavar="OUT", help="write the numbers here")
    args = ap.parse_args(argv)
    if args.rollouts < 1 or args.repeats < 1 or args.env_steps < 1:
        ap.error("--rollouts, --repeats and --env-steps must be >= 1")
    if any(n < 2 or n % 2 for n in args.n_envs):
        ap.error("--n-envs must be even numbers >= 2 (two workers)")
    before = probe()
    print(f"machine probe before: {describe(before)}; load {os.getloadavg()[0]:.2f}", flush=True)
    stages = update_stages(args.config)
    print(
        "update stages: "
        + "; ".join(
            f"{100 * share:.0f} % of the steps at "
            + ", ".join(f"{k} {v}" for k, v in values.items())
            for share, values in stages
        ),
        flush=True,
    )
    env_best: list[float] = []
    env_all: list[dict[int, float]] = []
    train: list[float] = []
    per_stage: list[list[dict[str, float]]] = []
    for r in range(args.repeats):
        rates = {n: env_rate("two workers", n, args.env_steps, warmup=10) for n in args.n_envs}
        env_all.append(rates)
        env_best.append(max(rates.values()))
        timed = [train_rate(args.config, args.rollouts, r, values) for _, values in stages]
        per_stage.append([{"rate": v, "update_share": u} for v, u in timed])
        train.append(recipe_rate([v for v, _ in timed], stages))
        print(
            f"repeat {r + 1}: env two workers "
            + ", ".join(f"{n}: {v:.0f}" for n, v in rates.items())
            + f" env steps/s; training {train[-1]:.0f} ("
            + ", ".join(
                f"stage {i + 1}: {v:.0f}, update {100 * u:.0f} %" for i, (v, u) in enumerate(timed)
            )
            + f"; load {os.getloadavg()[0]:.2f})",
            flush=True,
        )
    env_med, train_med = float(np.median(env_best)), float(np.median(train))
    out = {
        "config": _shown(args.config),
        "env_best_two_workers": env_best,
        "env_rates": [{str(k): v for k, v in d.items()} for d in env_all],
        "stages": [{"share": share, **values} for share, values in stages],
        "training_stages": per_stage,
        "training": train,
        "ratio": train_med / env_med,
        "probe_before": before,
        "probe_before_text": describe(before),
    }
    print(
        f"median: training {train_med:.0f} env steps/s, env's best two-worker rate "
        f"{env_med:.0f}: ratio {train_med / env_med:.2f} (goal >= 0.80)"
    )
    if not args.no_eval:
        from grasp_learning.train import TrainConfig

        cfg = TrainConfig.from_file(args.config)
        ev = eval_seconds(args.config)
        share = ev / (ev + cfg.eval_every / train_med)
        out.update(eval_s=ev, eval_every=cfg.eval_every, eval_share=share)
        print(
            f"one evaluation {ev:.1f} s every {cfg.eval_every} steps "
            f"({cfg.eval_every / train_med:.0f} s of training): {100 * share:.1f} % of the "
            "wall time (goal <= 10 %)"
        )
    after = probe()
    out["probe_after"] = after
    out["probe_after_text"] = describe(after)
    from grasp_learning.machine import describe as machine

    out["machine"] = machine()
    print(f"machine probe after: {describe(after)}; load {os.getloadavg()[0]:.2f}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
