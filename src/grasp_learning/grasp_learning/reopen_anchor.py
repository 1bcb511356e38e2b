"""The reopen anchor: during PPO, a behaviour-cloning term that holds the actor's mean to the
scripted start's expert labels on the states where the hand reopens after a failure.

Why: the scripted start's clone reopens cleanly at key-state starts (its expert backs off while
the fingers open), and PPO unlearns that within its first 0.5M steps (docs/design_notes.md,
candidate 24): the reward prices the back-off above the outer contacts it avoids. The anchor is
the auxiliary imitation loss of DAPG (Rajeswaran et al., 2018) and of PPO+BC, restricted to the
reopening states, so that PPO stays free everywhere else.

It is taken as extra gradient steps on the PPO optimiser after each PPO update, as many as the
update's own minibatch steps, rather than inside SB3's loss (which SB3 does not let one
extend): the next rollout is collected by the anchored actor, so PPO's ratios stay on-policy.
The data (raw observations S and the expert's labels) come from the scripted start's DAgger
rounds and travel in the checkpoint, so a resumed run anchors on the same states.
"""

from __future__ import annotations

import numpy as np
import torch

from grasp_learning.scripted_start import actor_mean, normalise
from grasp_msgs_py import obs_layout


class ReopenAnchor:
    """The anchor's data: raw observations S and the expert's action labels, a row each."""

    def __init__(self, obs: np.ndarray, labels: np.ndarray):
        obs, labels = np.asarray(obs, np.float32), np.asarray(labels, np.float32)
        if obs.ndim != 2 or obs.shape[1] != obs_layout.SIZE or len(labels) != len(obs):
            raise ValueError(
                f"anchor data must be (n, {obs_layout.SIZE}) observations with n labels, "
                f"not {obs.shape} and {labels.shape}"
            )
        if not len(obs):
            raise ValueError("anchor data is empty: no reopening state in the scripted start")
        self.obs, self.labels = obs, labels

    def __len__(self) -> int:
        return len(self.obs)

    def to_tensors(self) -> dict[str, torch.Tensor]:
        """For the checkpoint (tensors only: it loads without pickle)."""
        return {"obs": torch.as_tensor(self.obs), "labels": torch.as_tensor(self.labels)}

    @classmethod
    def from_tensors(cls, t: dict[str, torch.Tensor]) -> ReopenAnchor:
        return cls(t["obs"].numpy(), t["labels"].numpy())

    def loss(self, model, obs_rms, clip_obs: float, index: np.ndarray | None = None):
        """Mean squared error (summed over the action) of the actor's unclipped mean on the
        labels, under the run's current observation statistics (a graph for backward)."""
        n = obs_layout.SIZE
        i = slice(None) if index is None else index
        z = normalise(self.obs[i], obs_rms.mean[:n], obs_rms.var[:n], clip_obs)
        x = torch.as_tensor(z, dtype=torch.float32)
        y = torch.as_tensor(self.labels[i])
        return ((actor_mean(model)(x) - y) ** 2).sum(1).mean()

    def step(
        self,
        model,
        obs_rms,
        clip_obs: float,
        weight: float,
        n_steps: int,
        batch_size: int,
        max_grad_norm: float,
        rng: np.random.Generator,
    ) -> float:
        """`n_steps` gradient steps of `weight` x the loss on minibatches of `batch_size`, with
        the model's own optimiser and gradient clipping; returns the mean unweighted loss."""
        policy = model.policy
        policy.set_training_mode(True)
        total = 0.0
        for _ in range(n_steps):
            b = rng.integers(len(self), size=min(batch_size, len(self)))
            loss = self.loss(model, obs_rms, clip_obs, b)
            policy.optimizer.zero_grad()
            (weight * loss).backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), max_grad_norm)
            policy.optimizer.step()
            total += float(loss.detach())
        policy.set_training_mode(False)
        return total / max(n_steps, 1)
