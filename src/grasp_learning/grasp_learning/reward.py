"""The paper's reward (Eq. 1-6) from the same dense cloud, key points, d and V as the state.

Every term is returned by name; `total` weighs them by `reward_scales` (a scale of 0 switches a
term off, as the ablation needs). Choices where the paper is silent, written down:
- r4 averages over the three flexion motors and counts a finger only while it touches the
  object ("during the physical contact and grasp of the object"); otherwise closing on air
  earns it. Only closing torque counts (tau clipped at 0). The spread motor does not grasp and
  is left out. qdot is the motor joint velocity.
- r3 uses the convex hull of the 16 key points ('QJ' joggles coplanar sets, e.g. an open hand)
  and counts the dense (segmented) object points inside it; 0 when no object point is seen.
- r5 uses the object's linear velocity (m/s) in the world; in a training lift phase, minus the
  wrist's commanded lift rate (a carried object is at rest relative to the hand).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from grasp_msgs_py import hand
from grasp_sim_node.grasp_state import SECURE_SPEED

APPROACH_LENGTH = 0.1  # m, length scale of the extra approach term
CARRY_MIN_RISE = 0.01  # m the hand must have risen before the carried term pays
CARRY_LAG = 0.01  # m, length scale of the carried term's lag of the object behind the hand

TERMS = (
    "reach",
    "align",
    "enclose",
    "contact",
    "object_speed",
    "secured_contact",
    "held_still",
    "self_collision",
    "approach",
    "carried",
    "outer_contact",
)


@dataclass
class RewardInputs:
    d: np.ndarray  # (E, 16) key point -> nearest dense object point
    v: np.ndarray  # (E, 16, 3) unit vectors key point -> nearest point (world)
    normals: np.ndarray  # (E, 16, 3) key point normals (world)
    keypoints: np.ndarray  # (E, 16, 3) world
    dense: np.ndarray  # (E, K, 3) dense object cloud (world)
    dense_mask: np.ndarray  # (E, K)
    tau: np.ndarray  # (E, 4) finger motor torques (N m), spread first
    motor_qdot: np.ndarray  # (E, 4) rad/s
    finger_contact: np.ndarray  # (E, 3) bool, each finger touches the object
    object_vel: np.ndarray  # (E, 3) m/s
    secured_contacts: np.ndarray  # (E,) bool, the secured-grasp contact condition
    self_collision: np.ndarray  # (E,) bool
    hand_rise: np.ndarray | None = None  # (E,) m the wrist rose in the lift phase (nan: none)
    object_rise: np.ndarray | None = None  # (E,) m the object's centre of mass rose meanwhile
    outer_contact: np.ndarray | None = None  # (E,) bool, a finger's or the palm's back touches
    relative_speed: np.ndarray | None = None  # (E,) m/s, the object's speed relative to the hand


def carried(hand_rise: np.ndarray | None, object_rise: np.ndarray | None) -> np.ndarray:
    """exp(-lag / CARRY_LAG), lag = how far the object stays behind the rising hand; 0 before
    the hand has risen CARRY_MIN_RISE and outside a lift phase (nan rise)."""
    if hand_rise is None or object_rise is None:
        raise ValueError("the carried term needs hand_rise and object_rise")
    with np.errstate(invalid="ignore"):
        on = hand_rise >= CARRY_MIN_RISE  # nan compares False
    lag = np.clip(np.nan_to_num(hand_rise - object_rise), 0.0, None)
    return np.where(on, np.exp(-lag / CARRY_LAG), 0.0)


HULL_BOX_MARGIN = 1e-3  # m: points farther outside the key points' box are outside the hull


def enclosed_fraction(keypoints: np.ndarray, dense: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """r3: fraction of each env's object points inside the convex hull of its key points.

    Only the points inside the key points' bounding box (1 mm wider) can be inside the hull,
    so the hull is built only for the envs that have such points (the hand near the object).
    """
    out = np.zeros(len(keypoints))
    lo = keypoints.min(1, keepdims=True) - HULL_BOX_MARGIN
    hi = keypoints.max(1, keepdims=True) + HULL_BOX_MARGIN
    cand = mask & ((dense >= lo) & (dense <= hi)).all(-1)  # (E, M)
    for e in np.flatnonzero(cand.any(1)):
        try:
            hull = ConvexHull(keypoints[e], qhull_options="QJ")
        except QhullError:
            continue
        pts = dense[e][cand[e]]
        eq = hull.equations  # outward normals: inside iff n . p + c <= 0 for every facet
        inside = (pts @ eq[:, :3].T + eq[:, 3] <= 1e-9).all(1)
        out[e] = inside.sum() / mask[e].sum()
    return out


def reward_terms(x: RewardInputs) -> dict[str, np.ndarray]:
    """Each term (E,) unweighted."""
    seen = x.dense_mask.any(1)
    reach = np.exp(-x.d.sum(1))
    align = np.einsum("eki,eki->ek", x.normals, x.v).mean(1)
    enclose = enclosed_fraction(x.keypoints, x.dense, x.dense_mask)
    flex = slice(1, 4)
    closing = np.clip(x.tau[:, flex], 0.0, None)  # an opening (negative) torque grasps nothing
    per_finger = (closing / hand.TAU_MAX[flex]) * np.exp(
        -((x.motor_qdot[:, flex] / hand.QDOT_MAX[flex]) ** 2)
    )
    contact = (per_finger * x.finger_contact).mean(1)
    speed = np.exp(-np.linalg.norm(x.object_vel, axis=1)) - 1.0
    return {
        "reach": np.where(seen, reach, 0.0),
        "align": np.where(seen, align, 0.0),
        "enclose": enclose,
        "contact": contact,
        "object_speed": speed,
        "secured_contact": x.secured_contacts.astype(float),
        # extra: the trial runner's secured grasp, smoothed: the secured contacts, weighted by
        # exp(-speed relative to the hand / SECURE_SPEED), so a grip that slips pays less
        "held_still": (
            np.zeros(len(seen)) if x.relative_speed is None
            else x.secured_contacts * np.exp(-x.relative_speed / SECURE_SPEED)
        ),  # fmt: skip
        "self_collision": -x.self_collision.astype(float),
        # extra: a reach signal that does not fade with distance as r1's exp(-sum of 16 d) does
        "approach": np.where(seen, np.exp(-x.d.mean(1) / APPROACH_LENGTH), 0.0),
        # extra: the lift phase's check that the grasp carries the object off the ground
        "carried": (
            np.zeros(len(seen)) if x.hand_rise is None else carried(x.hand_rise, x.object_rise)
        ),
        # extra: -1 while the back of a finger or of the palm touches the object (what the
        # trial runner counts as a collision while reopening)
        "outer_contact": (
            np.zeros(len(seen)) if x.outer_contact is None else -x.outer_contact.astype(float)
        ),
    }


def total_reward(terms: dict[str, np.ndarray], scales: dict[str, float]) -> np.ndarray:
    """Eq. 1: sum_i w_i r_i over the terms with non-zero scale."""
    out = np.zeros_like(next(iter(terms.values())))
    for name, w in scales.items():
        if w:
            out = out + w * terms[name]
    return out
