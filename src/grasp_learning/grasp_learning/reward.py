"""The paper's reward (Eq. 1-6) from the same dense cloud, key points, d and V as the state.

Every term is returned by name; `total` weighs them by `reward_scales` (a scale of 0 switches a
term off, as the ablation needs). Choices where the paper is silent, written down:
- r4 averages over the three flexion motors and counts a finger only while it touches the
  object ("during the physical contact and grasp of the object"); otherwise closing on air
  earns it. Only closing torque counts (tau clipped at 0). The spread motor does not grasp and
  is left out. qdot is the motor joint velocity.
- r3 uses the convex hull of the 16 key points and counts the dense (segmented) object points
  inside it (1 nm tolerance); 0 when no object point is seen or the key points are coplanar.
- r5 uses the object's linear velocity (m/s) in the world; in a training lift phase, minus the
  wrist's commanded lift rate (a carried object is at rest relative to the hand).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from itertools import combinations

import numpy as np

from grasp_learning.config import SETTLE_SPEED
from grasp_msgs_py import hand
from grasp_sim_node.grasp_state import SECURE_SPEED

APPROACH_LENGTH = 0.1  # m, length scale of the extra approach term
CARRY_MIN_RISE = 0.01  # m the hand must have risen before the carried term pays
CARRY_LAG = 0.01  # m, length scale of the carried term's lag of the object behind the hand
# rad: the tilt of the object's body z axis from its start past which the toppled term counts
# it knocked over (the topple probe's default threshold)
TOPPLE_TILT = np.radians(45.0)

TERMS = (
    "reach",
    "align",
    "enclose",
    "contact",
    "object_speed",
    "secured_contact",
    "held_still",
    "settled",
    "self_collision",
    "approach",
    "carried",
    "outer_contact",
    "reopen_outer",
    "toppled",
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
    reopening: np.ndarray | None = None  # (E,) bool, the hand reopens after a failure (the trial
    # runner's phase: from a key start or a push until every proximal joint is below 0.5 rad)
    relative_speed: np.ndarray | None = None  # (E,) m/s, the object's speed relative to the hand
    held: np.ndarray | None = None  # (E,) bool, it touches as many hand links as the lift test asks
    tilt: np.ndarray | None = None  # (E,) rad, the object's body z axis from its start's
    settle_speed: float = SETTLE_SPEED  # m/s, the settled term's speed scale


def carried(
    hand_rise: np.ndarray | None, object_rise: np.ndarray | None, held: np.ndarray | None = None
) -> np.ndarray:
    """exp(-lag / CARRY_LAG), lag = how far the object stays behind the rising hand; 0 before
    the hand has risen CARRY_MIN_RISE, outside a lift phase (nan rise) and, where `held` is
    given, while the object does not touch the hand as the lift test's hold requires (a
    shaken light object can fly off upwards: lag 0, but not carried)."""
    if hand_rise is None or object_rise is None:
        raise ValueError("the carried term needs hand_rise and object_rise")
    with np.errstate(invalid="ignore"):
        on = hand_rise >= CARRY_MIN_RISE  # nan compares False
    if held is not None:
        on &= held
    lag = np.clip(np.nan_to_num(hand_rise - object_rise), 0.0, None)
    return np.where(on, np.exp(-lag / CARRY_LAG), 0.0)


def toppled(tilt: np.ndarray, held: np.ndarray | None) -> np.ndarray:
    """-1 where the object is tilted past TOPPLE_TILT from its start and not held (`held`:
    touching as many hand links as the lift test asks; None: nowhere held), else 0."""
    down = tilt > TOPPLE_TILT
    if held is not None:
        down &= ~held
    return -down.astype(float)


HULL_BOX_MARGIN = 1e-3  # m: points farther outside the key points' box are outside the hull
HULL_TOL = 1e-9  # m: a point this close outside a hull face counts as inside (as on it)
_MIN_AREA2 = 1e-12  # m^2: twice the area below which a key-point triple spans no plane


@cache
def _triples(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every triple i < j < l of k points, as three index arrays."""
    return tuple(np.array(list(combinations(range(k), 3))).T)


def enclosed_fraction(keypoints: np.ndarray, dense: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """r3: fraction of each env's object points inside the convex hull of its key points.

    The hull's faces are found for all envs at once, by brute force, instead of one Qhull call
    per env (80 us each, most of the reward's time): a plane through three key points bounds
    the hull iff every key point lies on one side of it, and a point is inside the hull iff it
    is inside every such plane (coplanar key points give several planes of one face, which
    changes nothing). With 16 key points that is 560 planes, (E, 16, 560) products. Key points
    all in one plane (no volume) enclose nothing. Only the points inside the key points'
    bounding box (1 mm wider) can be inside, so only envs with such points are tested.
    """
    out = np.zeros(len(keypoints))
    lo = keypoints.min(1, keepdims=True) - HULL_BOX_MARGIN
    hi = keypoints.max(1, keepdims=True) + HULL_BOX_MARGIN
    box = (dense >= lo) & (dense <= hi)
    cand = mask & box[..., 0] & box[..., 1] & box[..., 2]  # (E, M)
    count = cand.sum(1)
    envs = np.flatnonzero(count)
    if len(envs) == 0:
        return out
    p = keypoints[envs]  # (e, K, 3)
    pt = np.ascontiguousarray(p.transpose(0, 2, 1))  # (e, 3, K)
    i, j, k = _triples(p.shape[1])
    a = pt.take(i, 2)
    u, v = pt.take(j, 2) - a, pt.take(k, 2) - a  # (e, 3, T)
    n = np.stack(
        [
            u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1],
            u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
            u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0],
        ],
        axis=1,
    )
    size = np.sqrt((n * n).sum(1))  # (e, T): |n|, twice the triangle's area
    off = (n * a).sum(1)  # the triple's plane: n . x = off
    tol = HULL_TOL * size
    q = p @ n  # (e, K, T): n . x of every key point
    spans = size > _MIN_AREA2
    below = spans & (q.max(1) <= off + tol)  # every key point on the -n side: n points out
    above = spans & (q.min(1) >= off - tol)  # every key point on the +n side: -n points out
    flat = (below & above).any(1)  # all key points in one plane
    face = below | above
    sign = np.where(below, 1.0, -1.0)
    n_face = int(face.sum(1).max())
    order = np.argsort(~face, axis=1, kind="stable")[:, :n_face]  # each env's faces first
    real = np.take_along_axis(face, order, 1)
    sgn = np.take_along_axis(sign, order, 1) * real
    normal = np.take_along_axis(n, order[:, None], 2) * sgn[:, None]  # (e, 3, F) outward
    # inside iff normal . x <= bound on every face; padding faces (0, 1) hold everywhere
    bound = np.where(
        real, np.take_along_axis(off, order, 1) * sgn + np.take_along_axis(tol, order, 1), 1.0
    )
    c = cand[envs]
    m = int(count[envs].max())
    first = np.argsort(~c, axis=1, kind="stable")[:, :m]  # each env's candidates first
    pts = np.take_along_axis(dense[envs], first[..., None], 1)  # (e, m, 3)
    inside = ((pts @ normal) <= bound[:, None]).all(-1) & np.take_along_axis(c, first, 1)
    out[envs] = np.where(flat, 0.0, inside.sum(1) / mask[envs].sum(1))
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
            np.zeros(len(seen))
            if x.relative_speed is None
            else x.secured_contacts * np.exp(-x.relative_speed / SECURE_SPEED)
        ),
        # extra: the secured contacts while the object rests on the ground (exp(-its speed /
        # settle_speed)): a held object dragged along slips in the hand and is never secured
        "settled": x.secured_contacts
        * np.exp(-np.linalg.norm(x.object_vel, axis=1) / x.settle_speed),
        "self_collision": -x.self_collision.astype(float),
        # extra: a reach signal that does not fade with distance as r1's exp(-sum of 16 d) does
        "approach": np.where(seen, np.exp(-x.d.mean(1) / APPROACH_LENGTH), 0.0),
        # extra: the lift phase's check that the grasp carries the object off the ground
        "carried": (
            np.zeros(len(seen))
            if x.hand_rise is None
            else carried(x.hand_rise, x.object_rise, x.held)
        ),
        # extra: -1 while the back of a finger or of the palm touches the object (what the
        # trial runner counts as a collision while reopening)
        "outer_contact": (
            np.zeros(len(seen)) if x.outer_contact is None else -x.outer_contact.astype(float)
        ),
        # extra: the same, only while the hand reopens: the collision the gate's clean reopen
        # counts, paid on its own scale
        "reopen_outer": (
            np.zeros(len(seen))
            if x.outer_contact is None or x.reopening is None
            else -(x.outer_contact & x.reopening).astype(float)
        ),
        # extra: -1 while the object lies knocked over (tilted past TOPPLE_TILT from its start)
        # and the hand does not hold it: the hand that knocks a tall object over has lost it
        "toppled": np.zeros(len(seen)) if x.tilt is None else toppled(x.tilt, x.held),
    }


def total_reward(terms: dict[str, np.ndarray], scales: dict[str, float]) -> np.ndarray:
    """Eq. 1: sum_i w_i r_i over the terms with non-zero scale."""
    out = np.zeros_like(next(iter(terms.values())))
    for name, w in scales.items():
        if w:
            out = out + w * terms[name]
    return out
