"""An asymmetric actor-critic for SB3's PPO: the critic reads the whole observation (S and the
privileged block of `grasp_learning.privileged`), the actor only S, its first `obs_layout.SIZE`
entries.

Only the critic's input differs from SB3's `MlpPolicy`: the actor's layers keep their names and
shapes, so export (`export.actor_layers`), the DAgger stage and the deployed policy are the same.
"""

from __future__ import annotations

import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import MlpExtractor

from grasp_msgs_py import obs_layout


class AsymmetricMlpExtractor(MlpExtractor):
    """SB3's MlpExtractor with the policy net built on, and fed, the first `actor_size`
    features only."""

    def __init__(self, feature_dim: int, net_arch, activation_fn, actor_size: int, device="auto"):
        if not 0 < actor_size <= feature_dim:
            raise ValueError(f"actor_size {actor_size} must lie in 1..{feature_dim}")
        super().__init__(feature_dim, net_arch, activation_fn, device)
        self.actor_size = actor_size
        self.policy_net = MlpExtractor(actor_size, net_arch, activation_fn, device).policy_net

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return self.policy_net(features[..., : self.actor_size])


class AsymmetricPolicy(ActorCriticPolicy):
    """`MlpPolicy` whose actor sees S (the first obs_layout.SIZE entries) and whose critic sees
    the whole observation."""

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = AsymmetricMlpExtractor(
            self.features_dim,
            self.net_arch,
            self.activation_fn,
            obs_layout.SIZE,
            self.device,
        )
