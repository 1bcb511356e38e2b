"""The scripted baseline as a policy of the observation vector (the same interface as PPO's).

It reads P (object centroid in the palm frame), `valid`, d (hand-object distance = min d) and q
from the state and returns normalised actions, so the trial runner and the policy node run it
exactly like the learned policy.
"""

from __future__ import annotations

import numpy as np

from grasp_msgs_py import actions, obs_layout
from grasp_policy_node.baseline import BaselineController, BaselineParams

S = obs_layout.SLICES


class ScriptedPolicy:
    def __init__(
        self,
        n_envs: int = 1,
        params: BaselineParams | None = None,
        scale: actions.ActionScale | None = None,
    ):
        self.ctl = BaselineController(n_envs, params)
        self.scale = scale or actions.ActionScale()

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        ids = np.arange(len(self.ctl.closing)) if env_ids is None else env_ids
        self.ctl.reset(ids)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=float).reshape(-1, obs_layout.SIZE)
        pts = obs[:, S["P"]].reshape(-1, obs_layout.N_POINTS, 3)
        n_valid = np.round(obs[:, S["valid"]][:, 0] * obs_layout.N_POINTS).astype(int)
        mask = np.arange(obs_layout.N_POINTS)[None] < n_valid[:, None]
        centroid = (pts * mask[..., None]).sum(1) / np.maximum(n_valid, 1)[:, None]
        hand_dist = obs[:, S["d"]].min(1)
        v, f = self.ctl.act(centroid, n_valid > 0, hand_dist, obs[:, S["q"]])
        return actions.to_normalised(v, f, self.scale)
