"""Barrett BH8-282 hand: the one definition of its dimensions, joints, limits and key points.

The simulator builds its MJCF from these numbers and perception computes the key points from
them, so both agree by construction (a test checks the MuJoCo sites against `keypoints_world`).

Frames (REP 103, metres, radians):
- world: x forward, y left, z up; the ground is z = 0.
- wrist: the arm's flange, at height PALM_HEIGHT, rotated by the wrist yaw about world z.
- palm: the centre of the palm surface, DW in front of the wrist along its x axis; x is the palm
  normal (approach direction), y points from fingers 1/2 towards finger 3, z is up.
- link frames: origin on the flexion axis, the link extends along local +x, the flexion axis is
  local +z and the grasping (inner) surface faces local +y, for all three fingers alike.
- proximal angle 0 is the fully open finger lying in the palm plane, pointing away from the
  palm centre (its grasping side facing forward); 90 deg points it along the palm normal and
  140 deg (the limit) leans it 50 deg past the normal over the palm, so a hand closed on
  nothing interleaves its fingers above the palm instead of driving them into it.

Sources: link lengths A1..A3, DW and AW from Barrett's BH8-series kinematics (DH) tables;
joint ranges from the BH8-282 manual (spread 0-180 deg, proximal 0-140 deg, distal 0-48 deg);
the distal/proximal coupling is 48/140 (the manual gives about 0.344); the total mass of
0.98 kg from Barrett's datasheet; the flexion torque limit from the datasheet's 2 kg (about
20 N) active force per fingertip at the fully extended finger's reach A2 + A3: 20 N * 0.12 m =
2.4 N m (figures recalled from Barrett's public documents; not re-verified offline).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# --- dimensions (m) --------------------------------------------------------------------------
DW = 0.076  # wrist flange to palm surface
AW = 0.025  # palm centre to the spread axes of fingers 1 and 2
A1 = 0.050  # spread axis to proximal flexion axis (finger 3: palm centre to its flexion axis)
A2 = 0.070  # proximal link length
A3 = 0.050  # distal link length
KNUCKLE_X = 0.012  # flexion axes stand this far in front of the palm surface
LINK_THICKNESS = 0.018  # inner-to-outer surface of a link (local y)
LINK_WIDTH = 0.020  # link extent along its flexion axis (local z)
PALM_HALF = (0.040, 0.060, 0.040)  # palm box half extents in the palm frame (x, y, z)
PALM_HEIGHT = 0.06  # the palm centre's fixed height above the ground during interaction
HAND_MASS = 0.98  # kg, whole hand
LINK_MASS = {"knuckle": 0.05, "prox": 0.07, "dist": 0.04}  # kg each; the palm takes the rest

# --- joints ----------------------------------------------------------------------------------
FINGERS = ("f1", "f2", "f3")
FINGER_JOINTS = (
    "f1_spread",
    "f1_prox",
    "f1_dist",
    "f2_spread",
    "f2_prox",
    "f2_dist",
    "f3_prox",
    "f3_dist",
)
WRIST_JOINTS = ("wrist_x", "wrist_y", "wrist_z", "wrist_yaw")
ALL_JOINTS = WRIST_JOINTS + FINGER_JOINTS  # order of JointState messages and of the simulator

SPREAD_RANGE = (0.0, math.pi)
PROX_RANGE = (0.0, math.radians(140.0))
DIST_RANGE = (0.0, math.radians(48.0))
COUPLING = DIST_RANGE[1] / PROX_RANGE[1]  # distal/proximal angle ratio while unblocked (~0.343)
JOINT_RANGES = {
    "f1_spread": SPREAD_RANGE,
    "f2_spread": SPREAD_RANGE,
    "f1_prox": PROX_RANGE,
    "f2_prox": PROX_RANGE,
    "f3_prox": PROX_RANGE,
    "f1_dist": DIST_RANGE,
    "f2_dist": DIST_RANGE,
    "f3_dist": DIST_RANGE,
}

# --- motors (the PD layer's four finger motors and four wrist axes) --------------------------
FINGER_MOTORS = ("spread", "f1", "f2", "f3")  # targets: spread angle, proximal angles
WRIST_MOTORS = ("vx", "vy", "vz", "wyaw")  # palm-frame planar velocities, lift rate, yaw rate
TAU_MAX = np.array([2.0, 2.4, 2.4, 2.4])  # N m per finger motor (spread, f1, f2, f3)
QDOT_MAX = np.array([2.0 * math.pi, 2.44, 2.44, 2.44])  # rad/s: spread 0.5 s, flexion 1 s
# the joint each finger motor drives (FINGER_MOTORS order): on /joint_states their efforts are
# the four motors' torques, their velocities the motors' speeds
MOTOR_JOINTS = ("f1_spread", "f1_prox", "f2_prox", "f3_prox")
# PD servo of each finger's flexion tendon (N m/rad, N m s/rad on the tendon angle, proximal +
# distal): the simulator's finger motors (tuned with scene.py's other gains for dt = 2 ms), and
# the scripted baseline's torque -> setpoint offset (torque / FINGER_KP beyond the tendon angle)
FINGER_KP, FINGER_KV = 8.0, 0.12
WRIST_VMAX = 1.7  # m/s, Franka Cartesian translation limit
WRIST_WMAX = 2.5  # rad/s, Franka Cartesian rotation limit


@dataclass(frozen=True)
class Link:
    """A rigid link of the hand: its parent, joint and pose in the parent at zero joint angle."""

    name: str
    parent: str
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]  # w x y z
    joint: str | None
    axis: tuple[float, float, float]


_Q_ID = (1.0, 0.0, 0.0, 0.0)
_S = math.sqrt(0.5)
_Q_OPEN = (_S, 0.0, 0.0, -_S)  # -90 deg about z: at zero flexion the finger lies open, flat
_Q_FLIP_X_OPEN = (0.0, _S, _S, 0.0)  # finger 3: 180 deg about x (it faces f1/f2), then open

LINKS: tuple[Link, ...] = (
    Link("f1_knuckle", "palm", (0.0, 0.0, AW), _Q_ID, "f1_spread", (-1.0, 0.0, 0.0)),
    Link("f1_prox", "f1_knuckle", (KNUCKLE_X, -A1, 0.0), _Q_OPEN, "f1_prox", (0.0, 0.0, 1.0)),
    Link("f1_dist", "f1_prox", (A2, 0.0, 0.0), _Q_ID, "f1_dist", (0.0, 0.0, 1.0)),
    Link("f2_knuckle", "palm", (0.0, 0.0, -AW), _Q_ID, "f2_spread", (1.0, 0.0, 0.0)),
    Link("f2_prox", "f2_knuckle", (KNUCKLE_X, -A1, 0.0), _Q_OPEN, "f2_prox", (0.0, 0.0, 1.0)),
    Link("f2_dist", "f2_prox", (A2, 0.0, 0.0), _Q_ID, "f2_dist", (0.0, 0.0, 1.0)),
    Link("f3_prox", "palm", (KNUCKLE_X, A1, 0.0), _Q_FLIP_X_OPEN, "f3_prox", (0.0, 0.0, 1.0)),
    Link("f3_dist", "f3_prox", (A2, 0.0, 0.0), _Q_ID, "f3_dist", (0.0, 0.0, 1.0)),
)
LINK_BY_NAME = {link.name: link for link in LINKS}
LINK_LENGTH = {"prox": A2, "dist": A3}

# --- key points on the inner (grasping) surfaces ---------------------------------------------
# (frame, local position, local unit normal pointing out of the grasping surface)
_IN = LINK_THICKNESS / 2.0


def _finger_points(
    f: str,
) -> list[tuple[str, tuple[float, float, float], tuple[float, float, float]]]:
    out = []
    for seg, length in LINK_LENGTH.items():
        for frac in (0.35, 0.8):
            out.append((f"{f}_{seg}", (frac * length, _IN, 0.0), (0.0, 1.0, 0.0)))
    return out


KEYPOINTS: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float]], ...] = tuple(
    [("palm", (0.0, y, z), (1.0, 0.0, 0.0)) for y in (-0.03, 0.03) for z in (-0.02, 0.02)]
    + _finger_points("f1")
    + _finger_points("f2")
    + _finger_points("f3")
)
N_KEYPOINTS = len(KEYPOINTS)  # 16
KEYPOINT_NAMES = tuple(f"kp{i:02d}_{frame}" for i, (frame, _, _) in enumerate(KEYPOINTS))

# Parts whose inner surface contacts count for a secured grasp, in this order.
GRASP_PARTS = ("f1", "f2", "f3", "palm")


# --- kinematics (numpy, batched) --------------------------------------------------------------
def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) w x y z."""
    w, x, y, z = np.moveaxis(np.asarray(quat, float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) w x y z of rotations by yaw angles (...) about world z."""
    h = np.asarray(yaw, dtype=float) / 2.0
    zero = np.zeros_like(h)
    return np.stack([np.cos(h), zero, zero, np.sin(h)], -1)


def _axis_angle(axis: tuple[float, float, float], angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about a fixed unit axis by angles (...)."""
    k = np.asarray(axis, dtype=float)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    s = np.sin(angle)[..., None, None]
    c = np.cos(angle)[..., None, None]
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def yaw_matrix(yaw: np.ndarray) -> np.ndarray:
    """World-from-wrist rotations (..., 3, 3) for wrist yaw angles (...)."""
    return _axis_angle((0.0, 0.0, 1.0), np.asarray(yaw, dtype=float))


def link_poses_palm(q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Poses (R (..., 3, 3), p (..., 3)) of all links in the palm frame from finger joints q."""
    q = np.asarray(q, dtype=float)
    batch = q.shape[:-1]
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {
        "palm": (np.broadcast_to(np.eye(3), batch + (3, 3)), np.zeros(batch + (3,)))
    }
    for link in LINKS:
        r_par, p_par = poses[link.parent]
        r_fix = quat_to_mat(link.quat)
        angle = q[..., FINGER_JOINTS.index(link.joint)]
        r_loc = r_fix @ _axis_angle(link.axis, angle)
        p = p_par + np.einsum("...ij,j->...i", r_par, np.asarray(link.pos))
        poses[link.name] = (r_par @ r_loc, p)
    return poses


def keypoints_palm(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Key points and their unit normals in the palm frame, each (..., N_KEYPOINTS, 3)."""
    poses = link_poses_palm(q)
    pts, nrm = [], []
    for frame, pos, normal in KEYPOINTS:
        r, p = poses[frame]
        pts.append(p + np.einsum("...ij,j->...i", r, np.asarray(pos)))
        nrm.append(np.einsum("...ij,j->...i", r, np.asarray(normal)))
    return np.stack(pts, axis=-2), np.stack(nrm, axis=-2)


def palm_pose_world(wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World pose (R, p) of the palm frame from wrist joints (..., 4) = x, y, z, yaw.

    The wrist's x/y/z joints are offsets from its home position `HOME_WRIST`.
    """
    wrist = np.asarray(wrist, dtype=float)
    r = yaw_matrix(wrist[..., 3])
    origin = np.asarray(HOME_WRIST) + wrist[..., :3]
    p = origin + r[..., :, 0] * DW
    return r, p


def keypoints_world(q: np.ndarray, wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Key points and normals in the world frame from finger joints (..., 8) and wrist (..., 4)."""
    kp, kn = keypoints_palm(q)
    r, p = palm_pose_world(wrist)
    return (
        np.einsum("...ij,...kj->...ki", r, kp) + p[..., None, :],
        np.einsum("...ij,...kj->...ki", r, kn),
    )


# Home pose of the wrist flange in the world: the palm surface centre is at the world origin's
# x = 0, at PALM_HEIGHT, facing +x; objects are placed in front of it.
HOME_WRIST = (-DW, 0.0, PALM_HEIGHT)
