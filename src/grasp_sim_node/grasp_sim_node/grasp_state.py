"""The secured-grasp definition, shared by the trial runner, the learning env and the sim node.

A grasp is secured when the object touches the inner (grasping) surfaces of at least two of
{finger 1, finger 2, finger 3, palm}, one of them finger 3 or the palm (the side opposing
fingers 1 and 2), and the object's speed relative to the hand stays below SECURE_SPEED, both
for SECURE_HOLD seconds.
"""

from __future__ import annotations

import numpy as np

from grasp_msgs_py import hand
from grasp_sim_node.sim import GraspSim

SECURE_SPEED = 0.01  # m/s
SECURE_HOLD = 0.3  # s


def secured_contacts(inner_parts: np.ndarray) -> np.ndarray:
    """The contact half of the definition (E,), from ContactState.inner_parts (E, 4)."""
    f3 = inner_parts[:, hand.GRASP_PARTS.index("f3")]
    palm = inner_parts[:, hand.GRASP_PARTS.index("palm")]
    return (inner_parts.sum(1) >= 2) & (f3 | palm)


def relative_speed(sim: GraspSim) -> np.ndarray:
    """Object centre-of-mass speed relative to the (rigidly moving) wrist frame (E,)."""
    qvel_w = sim.qvel[:, sim.wrist_dadr]
    wrist_pos = np.asarray(hand.HOME_WRIST) + sim.wrist_q()[:, :3]
    com = sim.object_com()
    omega = np.zeros((sim.n_envs, 3))
    omega[:, 2] = qvel_w[:, 3]
    v_hand = qvel_w[:, :3] + np.cross(omega, com - wrist_pos)
    return np.linalg.norm(sim.object_vel()[:, :3] - v_hand, axis=1)
