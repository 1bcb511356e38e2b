"""The reopen anchor: during PPO, a behaviour-cloning term that holds the actor's mean to the
scripted start's expert labels on the states where the hand reopens after a failure.

Why: the scripted start's clone reopens cleanly at key-state starts (its expert backs off while
the fingers open), and PPO unlearns that within its first 0.5M steps (docs/design_notes.md,
candidate 24): the reward prices the back-off above the outer contacts it avoids. The anchor is
the auxiliary imitation loss of DAPG (Rajeswaran et al., 2018) and of PPO+BC, restricted to the
reopening states; elsewhere the loss is PPO's alone.

The term joins PPO's loss in each of its minibatch steps: `AnchoredOptimizer` wraps the
policy's optimiser and, before each step, adds the gradient of weight x the anchor loss (a
fresh minibatch of the anchor's states) to PPO's, then clips the sum as SB3 clips PPO's. (SB3's
loss has no hook; separate imitation steps after each update, tried first, move the actor by
Adam's step size whatever the weight: design notes, candidate 26.)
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


class AnchoredOptimizer:
    """The PPO optimiser with the anchor in each step: `step()` first adds `weight` x the
    gradient of the anchor loss on a minibatch to the gradients PPO left, clips the sum to
    `max_grad_norm`, then steps. Everything else (zero_grad, param_groups for SB3's learning
    rate, state_dict for checkpoints) is the wrapped optimiser's."""

    def __init__(
        self,
        optimizer,
        anchor: ReopenAnchor,
        model,
        obs_rms,
        clip_obs: float,
        batch_size: int,
        max_grad_norm: float,
    ):
        self.optimizer, self.anchor, self.model = optimizer, anchor, model
        self.obs_rms, self.clip_obs = obs_rms, clip_obs
        self.batch_size, self.max_grad_norm = batch_size, max_grad_norm
        self.weight = 0.0
        self.rng = np.random.default_rng(0)
        self.losses: list[float] = []

    def __getattr__(self, name):
        return getattr(self.optimizer, name)

    def set_update(self, weight: float, rng: np.random.Generator) -> None:
        """The weight and minibatch stream of the coming update (functions of the env step, so
        that a resumed run anchors as an uninterrupted one)."""
        self.weight, self.rng = float(weight), rng

    def mean_loss(self) -> float:
        """The unweighted anchor loss averaged over the steps since the last call (nan: none)."""
        out = float(np.mean(self.losses)) if self.losses else float("nan")
        self.losses = []
        return out

    def step(self, closure=None):
        if self.weight > 0:
            n = len(self.anchor)
            b = self.rng.integers(n, size=min(self.batch_size, n))
            loss = self.anchor.loss(self.model, self.obs_rms, self.clip_obs, b)
            (self.weight * loss).backward()  # onto the gradients of PPO's loss
            torch.nn.utils.clip_grad_norm_(self.model.policy.parameters(), self.max_grad_norm)
            self.losses.append(float(loss.detach()))
        return self.optimizer.step(closure)
