"""The paper's scripted baseline (section IV): reach with open fingers, then close by torque.

The hand drives the object's centroid (seen in the palm frame) onto the palm's axis and
towards the palm; once the hand-object distance (the smallest key-point-to-object distance,
the state's min(d)) is below `threshold`, the wrist stops and each finger motor's setpoint is
put `torque / hand.FINGER_KP` beyond its current position, so that it applies about `torque` N m.
Threshold and torque come from a grid search on the training objects (`baseline_search`,
results committed in data/baseline_search.json).

With `restart` (the "baseline with restart" of the evaluation report) it is a cascaded
pipeline that repeats itself: once it is closing and the object has left the hand (the
hand-object distance above `restart_distance`, or the object unseen, for `fail_steps` control
steps), it reopens the fingers, backs the wrist off along the palm normal for `backoff_steps`
control steps, waits until every proximal joint is below `open_angle`, and then runs its whole
approach again (the paper's "repeating a cascaded planning-and-control pipeline"). With
`reopen_first` it does the same when an episode starts with its fingers curled (a key-state
start), so that it does not swing the backs of opening fingers into the object while driving at
it. Only the first step counts: the scripted start's DAgger labels states a learner reached, and
a learner's early curl mid-approach is answered by opening on the way, as without it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_msgs_py import hand


@dataclass
class BaselineParams:
    threshold: float = 0.03  # m, hand-object distance that triggers the grasp
    torque: float = 2.4  # N m applied by each flexion motor while grasping
    gain: float = 3.0  # 1/s, reach velocity per metre of error
    yaw_gain: float = 2.0  # 1/s, yaw rate per radian of bearing
    vmax: float = 0.3  # m/s
    restart: bool = False  # after a failure: reopen, back off and approach again
    restart_distance: float = 0.05  # m: closing and farther than this = the object got away
    fail_steps: int = 3  # control steps the failure must last
    backoff_steps: int = 8  # control steps of backing off (0.32 s at 25 Hz)
    backoff_speed: float = 0.2  # m/s along -palm x
    open_angle: float = 0.2  # rad: the approach restarts once every proximal joint is below
    reopen_first: bool = False  # with restart: curled fingers at an episode's first step (a
    # key-state start) are a failure too: reopen and back off before the first approach


class BaselineController:
    """Batched over E environments; call `reset(ids)` at episode starts."""

    def __init__(self, n_envs: int, params: BaselineParams | None = None):
        self.p = params or BaselineParams()
        self.closing = np.zeros(n_envs, bool)
        self.away = np.zeros(n_envs, np.int64)  # control steps the object has been away
        self.backoff = np.zeros(n_envs, np.int64)  # backing-off steps left
        self.reopening = np.zeros(n_envs, bool)  # restarting: until the fingers are open
        self.restarts = np.zeros(n_envs, np.int64)
        self.fresh = np.ones(n_envs, bool)  # no step since the episode started

    def reset(self, env_ids: np.ndarray) -> None:
        ids = np.asarray(env_ids)
        self.closing[ids] = False
        self.away[ids] = 0
        self.backoff[ids] = 0
        self.reopening[ids] = False
        self.restarts[ids] = 0
        self.fresh[ids] = True

    def act(
        self, centroid: np.ndarray, seen: np.ndarray, hand_dist: np.ndarray, finger_q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Object centroid (E, 3) in the palm frame, whether it is seen (E,), the hand-object
        distance (E,) and finger joints (E, 8) -> wrist velocities (E, 3), finger targets (E, 4)."""
        p = self.p
        e = centroid.shape[0]
        i = hand.FINGER_JOINTS.index
        if p.restart:
            self._restart_logic(seen, hand_dist, finger_q)
        self.fresh[:] = False
        self.closing |= seen & (hand_dist < p.threshold) & ~self.reopening
        err = centroid[:, :2].copy()
        v = np.clip(p.gain * err, -p.vmax, p.vmax)
        bearing = np.arctan2(centroid[:, 1], np.maximum(centroid[:, 0], 1e-3))
        w = p.yaw_gain * bearing
        cmd_v = np.where((seen & ~self.closing)[:, None], np.c_[v, w], 0.0)
        cmd_v[self.reopening] = 0.0  # a cascaded pipeline: open first, then approach
        back = self.backoff > 0
        cmd_v[back] = (-p.backoff_speed, 0.0, 0.0)
        self.backoff[back] -= 1
        targets = np.zeros((e, 4))
        tendon = np.stack(
            [finger_q[:, i(f"{f}_prox")] + finger_q[:, i(f"{f}_dist")] for f in hand.FINGERS],
            axis=1,
        )
        close = (tendon + p.torque / hand.FINGER_KP) / (1.0 + hand.COUPLING)
        targets[:, 1:] = np.where(self.closing[:, None], close, 0.0)
        return cmd_v, targets

    def _restart_logic(self, seen: np.ndarray, hand_dist: np.ndarray, finger_q: np.ndarray) -> None:
        """Detect a failed grasp (closing, object away) and drive the restart phases."""
        p = self.p
        gone = self.closing & (~seen | (hand_dist > p.restart_distance))
        self.away = np.where(gone, self.away + 1, 0)
        fail = self.away >= p.fail_steps
        prox = finger_q[:, [hand.FINGER_JOINTS.index(f"{f}_prox") for f in hand.FINGERS]]
        if p.reopen_first:
            fail |= self.fresh & (prox >= p.open_angle).any(1)
        self.closing[fail] = False
        self.away[fail] = 0
        self.reopening[fail] = True
        self.backoff[fail] = p.backoff_steps
        self.restarts[fail] += 1
        self.reopening &= ~((self.backoff == 0) & (prox < p.open_angle).all(1))
