"""The distance the reactive task's push is timed by (its trigger distance and speed are
grasp_msgs_py.services.REACTIVE_DISTANCE and REACTIVE_SPEED).

One definition for the trial runner's reactive task (and the DAgger collection that reuses it)
and for the simulator node's armed push (`/grasp/disturb` with `within`), so that a push through
the node stack lands at the same control step as in the trial runner.
"""

from __future__ import annotations

import numpy as np

from grasp_msgs_py import hand
from grasp_msgs_py.services import REACTIVE_SPEED
from grasp_sim_node.sim import GraspSim

MAX_VERTICES = 3000  # the object's surface is sampled down to about this many mesh vertices


def push_vector(rng: np.random.Generator) -> np.ndarray:
    """The reactive push's velocity change (3,), world frame: REACTIVE_SPEED in a horizontal
    direction drawn from `rng` (a trial's push stream, or a training episode's own)."""
    ang = rng.uniform(0, 2 * np.pi)
    return np.array([np.cos(ang), np.sin(ang), 0.0]) * REACTIVE_SPEED


def hand_object_distance(sim: GraspSim, envs: np.ndarray | None = None) -> np.ndarray:
    """True distance (m) from the hand's key points to the object's surface, per env (or per
    env of `envs`): ground truth, from the joints and the object's pose, not from the cameras."""
    envs = np.arange(sim.n_envs) if envs is None else np.asarray(envs, dtype=np.int64)
    kp, _ = hand.keypoints_world(sim.finger_q()[envs], sim.wrist_q()[envs])
    out = np.empty(len(envs))
    for r, e in enumerate(envs):
        v = sim.object_vertices_world(int(e))
        if len(v) > MAX_VERTICES:
            v = v[:: len(v) // MAX_VERTICES + 1]
        out[r] = np.linalg.norm(kp[r][:, None] - v[None], axis=-1).min()
    return out
