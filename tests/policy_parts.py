"""The parts of an SB3 policy that an actor-only fit must leave as they were."""

from __future__ import annotations

import torch


def not_actor(model) -> list[torch.Tensor]:
    """Copies of the critic's parameters and the log std."""
    pol = model.policy
    return [p.detach().clone() for p in (*pol.value_net.parameters(), pol.log_std)]


def unchanged(before: list[torch.Tensor], model) -> bool:
    """The critic and the log std are still `before` (from `not_actor`)."""
    return all(torch.equal(a, b) for a, b in zip(before, not_actor(model), strict=True))
