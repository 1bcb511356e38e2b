"""Low-pass filter of the policy's actions (paper III-B: commands are filtered for smoothness).

The filter runs in the normalised action space at the policy rate and starts at the zero action
(an open hand, the wrist at rest), so the first commands of an episode cannot snap the fingers
shut. A 2.76 Hz cut-off at 25 Hz gives alpha = 0.5 (the value a probe on this task learned
with): it halves the step-to-step dither of a Gaussian policy while a command still reaches
94% of a new value within four steps (160 ms).
"""

from __future__ import annotations

import numpy as np

from grasp_msgs_py import contract
from grasp_msgs_py.actions import ACTION_SIZE
from grasp_perception_node.filters import LowPass

DEFAULT_RATE_HZ = contract.POLICY_RATE_HZ
DEFAULT_CUTOFF_HZ = 2.76  # alpha = 1 - exp(-2 pi 2.76 / 25) = 0.50


def cutoff_for(param_hz: float, card: dict | None) -> tuple[float, str | None]:
    """The cut-off a node runs a policy's filter at, and a warning when it is not the one the
    policy was trained with: `param_hz` > 0 is the user's choice; 0 takes the model card's
    (`config.env.action_cutoff_hz`, what training filtered with), else DEFAULT_CUTOFF_HZ (the
    scripted baseline, or a card that does not record one)."""
    env = (((card or {}).get("config") or {}).get("env")) or {}
    trained = env.get("action_cutoff_hz")
    try:
        trained = float(trained) if trained is not None else None
    except (TypeError, ValueError):
        trained = None
    if trained is not None and not (np.isfinite(trained) and trained > 0):
        trained = None
    if param_hz > 0:
        if trained is not None and abs(param_hz - trained) > 1e-9:
            return param_hz, (
                f"action_cutoff_hz={param_hz:g} Hz, but the policy was trained with a "
                f"{trained:g} Hz action filter"
            )
        return param_hz, None
    return (trained if trained is not None else DEFAULT_CUTOFF_HZ), None


class ActionFilter:
    """Batched first-order filter of (E, 7) normalised actions."""

    def __init__(
        self, n_envs: int, cutoff_hz: float = DEFAULT_CUTOFF_HZ, rate_hz: float = DEFAULT_RATE_HZ
    ) -> None:
        self.lowpass = LowPass(cutoff_hz, rate_hz, (n_envs, ACTION_SIZE))
        self.lowpass.reset(0.0)

    @property
    def alpha(self) -> float:
        return self.lowpass.alpha

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        """Back to the zero action for the given environments (all if None)."""
        mask = None
        if env_ids is not None:
            mask = np.zeros(len(self.lowpass.state), bool)
            mask[np.asarray(env_ids)] = True
        self.lowpass.reset(0.0, mask)

    def __call__(self, action: np.ndarray) -> np.ndarray:
        a = np.clip(np.nan_to_num(np.asarray(action, float), nan=0.0), -1.0, 1.0)
        return self.lowpass(a)
