"""The action: normalised policy outputs in [-1, 1] and their physical meaning.

a = (vx, vy, wyaw, spread, f1, f2, f3). Wrist velocities are in the palm frame (x along the
palm normal, y towards finger 3), scaled by `ActionScale`. Finger entries map [0, 1] onto the
joint range (finger 3's onto its first 1.4 rad, `ActionScale.f3_max`) and anything <= 0 onto an
open hand, so the zero action is an open hand with zero spread (mid-range targets would make
fingers 1 and 2 collide) and targets never leave the joint limits (r4 would otherwise pay for
pressing against them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_msgs_py import hand

ACTION_NAMES = ("vx", "vy", "wyaw", "spread", "f1", "f2", "f3")
ACTION_SIZE = len(ACTION_NAMES)


@dataclass(frozen=True)
class ActionScale:
    v: float = 0.35  # m/s at |a| = 1 (the physical limit is hand.WRIST_VMAX)
    w: float = 1.5  # rad/s at |a| = 1 (the physical limit is hand.WRIST_WMAX)
    # rad at a = 1. With the palm facing sideways at 6 cm, spreading swings finger 2's knuckle
    # down by A1 sin(spread): beyond ~0.4 rad it touches the ground (an early termination), so
    # the action covers 0-0.3 rad of the joint's 0-pi range.
    spread_max: float = 0.3
    prox_max: float = hand.PROX_RANGE[1]  # rad at a = 1 (fingers 1 and 2)
    # rad at a = 1 (finger 3). Finger 3 sits at the palm's height, above a small round object's
    # equator: closed beyond ~1.4 rad it presses the object down out of the grip during the lift
    # (scripts/round_grip_probe.py on four small round objects: 5/5 lifts each at 0-1.4 rad, the
    # tennis ball 4/5 at 1.6 and 3/5 at 1.7 rad, 0-4/5 at 2.0 and 0/5 at 2.44 rad), while at
    # 1.4 rad it stands nearly upright, a wall that fingers 1 and 2 press any object against.
    # Runs before this field existed had the joint range (2.44 rad); their configs say so.
    f3_max: float = 1.4


def _finger_max(scale: ActionScale) -> np.ndarray:
    return np.array([scale.spread_max, scale.prox_max, scale.prox_max, scale.f3_max])


def to_physical(a: np.ndarray, scale: ActionScale = ActionScale()) -> tuple[np.ndarray, np.ndarray]:
    """(..., 7) normalised actions -> wrist velocities (..., 3) and finger targets (..., 4)."""
    a = np.clip(np.asarray(a, dtype=float), -1.0, 1.0)
    v = a[..., :3] * np.array([scale.v, scale.v, scale.w])
    f = np.clip(a[..., 3:], 0.0, 1.0) * _finger_max(scale)
    return v, f


def to_normalised(
    v_palm: np.ndarray, finger_targets: np.ndarray, scale: ActionScale = ActionScale()
) -> np.ndarray:
    """Inverse of `to_physical` (exact for commands inside the ranges)."""
    v = np.asarray(v_palm, float) / np.array([scale.v, scale.v, scale.w])
    f = np.asarray(finger_targets, float) / _finger_max(scale)
    return np.clip(np.concatenate([v, f], axis=-1), -1.0, 1.0)
