"""Hand key points and palm-frame transforms, batched: thin wrappers over `grasp_msgs_py.hand`.

The simulator builds the hand from `hand`, so these are the same key points it places as sites.
Points and vectors are row vectors (..., N, 3); R (E, 3, 3) is world-from-palm, p (E, 3) the
palm centre in the world.
"""

from __future__ import annotations

import numpy as np

from grasp_msgs_py import hand


def palm_pose(wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World pose (R (E, 3, 3), p (E, 3)) of the palm from wrist joints (E, 4) = x, y, z, yaw."""
    return hand.palm_pose_world(wrist)


def keypoints_world(q: np.ndarray, wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Key points and unit normals (E, 16, 3) in the world from q (E, 8) and wrist (E, 4)."""
    return hand.keypoints_world(q, wrist)


def hand_state_world(
    q: np.ndarray, wrist: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Key points, normals (E, 16, 3) and palm pose R (E, 3, 3), p (E, 3), all in the world.

    The same numbers as `hand.keypoints_world` and `hand.palm_pose_world` (same operations),
    with the palm pose computed once for both.
    """
    kp, kn = hand.keypoints_palm(q)
    rot, pos = hand.palm_pose_world(wrist)
    kp_w = np.einsum("...ij,...kj->...ki", rot, kp) + pos[..., None, :]
    return kp_w, np.einsum("...ij,...kj->...ki", rot, kn), rot, pos


def points_to_palm(x: np.ndarray, rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """World points (E, N, 3) -> palm frame: R^T (x - p), as rows (x - p) @ R."""
    return (x - pos[:, None, :]) @ rot


def vectors_to_palm(v: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """World vectors (E, N, 3) -> palm frame: R^T v, as rows v @ R."""
    return v @ rot


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi
