"""Probe: how large are the actor's and the critic's gradients before PPO clips them?

SB3's PPO clips the norm of all the policy's gradients together (`max_grad_norm`), so one head
can shrink the other's step. This probe loads a run's checkpoint into its own config (a few
envs in this process), trains `--rollouts` rollouts from it with the config's own
hyperparameters (a schedule's later values are not applied), and records the norm of each
head's gradient at every minibatch before the clip:

    python scripts/grad_norms.py --run runs/grasp_s1 --envs 16 --rollouts 2

Nothing is written back to the run. The actor is the mean network and the log std; the critic
the value network and its output layer.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from grasp_learning.train import TrainConfig, load_checkpoint, make_model, make_venv


class NormRecorder:
    """Wraps torch's clip_grad_norm_ while installed: records (actor, critic) gradient norms."""

    def __init__(self, policy):
        self.actor = [
            *policy.mlp_extractor.policy_net.parameters(),
            *policy.action_net.parameters(),
            policy.log_std,
        ]
        self.critic = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]
        self.norms: list[tuple[float, float]] = []
        self._orig = torch.nn.utils.clip_grad_norm_

    @staticmethod
    def _norm(params) -> float:
        grads = [p.grad.norm() for p in params if p.grad is not None]
        return float(torch.linalg.vector_norm(torch.stack(grads))) if grads else 0.0

    def _clip(self, params, max_norm, *args, **kwargs):
        self.norms.append((self._norm(self.actor), self._norm(self.critic)))
        return self._orig(params, max_norm, *args, **kwargs)

    def __enter__(self) -> NormRecorder:
        torch.nn.utils.clip_grad_norm_ = self._clip
        return self

    def __exit__(self, *exc) -> None:
        torch.nn.utils.clip_grad_norm_ = self._orig


def measure(run: Path, envs: int, rollouts: int) -> dict:
    """Gradient norms of `rollouts` rollouts of `envs` envs from run's checkpoint."""
    ckpt = run / "checkpoint.pt"
    if not ckpt.exists():
        raise SystemExit(f"{run}: no checkpoint.pt to load")
    cfg = TrainConfig.from_file(run / "config.json")
    cfg.n_envs, cfg.n_workers = envs, 1
    cfg.batch_size = min(cfg.batch_size, envs * cfg.n_steps)  # one rollout holds a minibatch
    venv = make_venv(cfg)
    try:
        model = make_model(cfg, venv)
        load_checkpoint(ckpt, model, venv)
        with NormRecorder(model.policy) as rec:
            model.learn(total_timesteps=envs * cfg.n_steps * rollouts, reset_num_timesteps=False)
    finally:
        venv.close()
    norms = np.array(rec.norms)
    total = np.hypot(norms[:, 0], norms[:, 1])
    return {
        "steps": int(model.num_timesteps),
        "updates": len(norms),
        "actor_median": float(np.median(norms[:, 0])),
        "critic_median": float(np.median(norms[:, 1])),
        "critic_max": float(norms[:, 1].max()),
        "clipped_share": float(np.mean(total > cfg.max_grad_norm)),
        "max_grad_norm": cfg.max_grad_norm,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, required=True, help="a run directory with checkpoint.pt")
    ap.add_argument("--envs", type=int, default=16, help="envs in this process")
    ap.add_argument("--rollouts", type=int, default=2, help="rollouts to train from it")
    args = ap.parse_args(argv)
    if args.envs < 1 or args.rollouts < 1:
        ap.error("--envs and --rollouts must be >= 1")
    out = measure(args.run, args.envs, args.rollouts)
    print(
        f"{args.run} at {out['steps']} steps, {out['updates']} updates: gradient norm before "
        f"the clip, median actor {out['actor_median']:.3f}, critic {out['critic_median']:.3f} "
        f"(max {out['critic_max']:.3f}); clipped at {out['max_grad_norm']:g} in "
        f"{100 * out['clipped_share']:.0f} % of the updates"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
