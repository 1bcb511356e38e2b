"""The paper's scripted baseline (section IV): reach with open fingers, then close by torque.

The hand drives the object's centroid (seen in the palm frame) onto the palm's axis and
towards the palm; once the hand-object distance (the smallest key-point-to-object distance,
the state's min(d)) is below `threshold`, the wrist stops and each finger motor's setpoint is
put `torque / kp` beyond its current position, so that it applies about `torque` N m.
Threshold and torque come from a grid search on the training objects (`baseline_search`,
results committed in data/baseline_search.json).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_msgs_py import hand
from grasp_sim_node import scene


@dataclass
class BaselineParams:
    threshold: float = 0.03  # m, hand-object distance that triggers the grasp
    torque: float = 1.6  # N m applied by each flexion motor while grasping
    gain: float = 3.0  # 1/s, reach velocity per metre of error
    yaw_gain: float = 2.0  # 1/s, yaw rate per radian of bearing
    vmax: float = 0.3  # m/s


class BaselineController:
    """Batched over E environments; call `reset(ids)` at episode starts."""

    def __init__(self, n_envs: int, params: BaselineParams | None = None):
        self.p = params or BaselineParams()
        self.closing = np.zeros(n_envs, bool)

    def reset(self, env_ids: np.ndarray) -> None:
        self.closing[np.asarray(env_ids)] = False

    def act(
        self, centroid: np.ndarray, seen: np.ndarray, hand_dist: np.ndarray, finger_q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Object centroid (E, 3) in the palm frame, whether it is seen (E,), the hand-object
        distance (E,) and finger joints (E, 8) -> wrist velocities (E, 3), finger targets (E, 4)."""
        p = self.p
        e = centroid.shape[0]
        self.closing |= seen & (hand_dist < p.threshold)
        err = centroid[:, :2].copy()
        v = np.clip(p.gain * err, -p.vmax, p.vmax)
        bearing = np.arctan2(centroid[:, 1], np.maximum(centroid[:, 0], 1e-3))
        w = p.yaw_gain * bearing
        cmd_v = np.where((seen & ~self.closing)[:, None], np.c_[v, w], 0.0)
        targets = np.zeros((e, 4))
        i = hand.FINGER_JOINTS.index
        tendon = np.stack(
            [finger_q[:, i(f"{f}_prox")] + finger_q[:, i(f"{f}_dist")] for f in hand.FINGERS],
            axis=1,
        )
        close = (tendon + p.torque / scene.FINGER_KP) / (1.0 + hand.COUPLING)
        targets[:, 1:] = np.where(self.closing[:, None], close, 0.0)
        return cmd_v, targets
