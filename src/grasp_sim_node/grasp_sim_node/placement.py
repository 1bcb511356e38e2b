"""Where episodes start: the object's pose and motion (paper section III-C).

The object's centre is uniform in a 0.5 m x 0.5 m area in front of the palm (the palm's home
position is the world origin, facing +x), at least 0.12 m from the palm centre, with a uniform
random yaw, and never overlapping the open hand. Moving objects either slide (an initial
horizontal velocity at the centre of mass, as in the paper) or are carried (a force-limited
drive keeps a constant 0.05-0.2 m/s until the first hand contact, like a conveyor). A lying
start (training only: the reactive push topples tall objects, and the policy meets them on
their side) turns the object a quarter turn about a horizontal body axis of random direction
before the yaw, resting on the ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_msgs_py import hand
from grasp_msgs_py.hand import quat_to_mat, yaw_quat
from grasp_msgs_py.services import MOTIONS, SLIDE, STATIC
from grasp_sim_node.object_spec import ObjectSpec

AREA_X = (0.0, 0.5)  # m, in front of the palm's home position
AREA_Y = (-0.25, 0.25)
MIN_DISTANCE = 0.12  # m, palm centre to the nearest point of the object's footprint circle
# The open hand's footprint (x ahead of the palm, |y|): the object's circle must stay clear.
HAND_FOOTPRINT = (hand.KNUCKLE_X + hand.A2 + hand.A3 + 0.005, hand.A1 + hand.LINK_THICKNESS)
SLIDE_SPEED = (0.1, 0.5)  # m/s, the sliding object's initial speed
CARRY_SPEED = (0.05, 0.2)  # m/s, the carried object's constant speed


@dataclass
class Placement:
    xy: np.ndarray  # (2,) object body origin, world
    yaw: float
    velocity: np.ndarray | None = None  # (2,) initial sliding velocity
    carried: np.ndarray | None = None  # (2,) carried velocity
    tip: float | None = None  # lying: the direction (rad) of the body axis turned 90 degrees about


def orientation(yaw: float, tip: float | None = None) -> np.ndarray:
    """The object's quaternion (4,) w x y z: `yaw` about world z, after (lying) a quarter turn
    about the body axis (cos tip, sin tip, 0)."""
    qz = yaw_quat(yaw)
    if tip is None:
        return qz
    s = np.sin(np.pi / 4)
    qt = np.array([np.cos(np.pi / 4), s * np.cos(tip), s * np.sin(tip), 0.0])
    w1, v1, w2, v2 = qz[0], qz[1:], qt[0], qt[1:]
    return np.r_[w1 * w2 - v1 @ v2, w1 * v2 + w2 * v1 + np.cross(v1, v2)]


def rest_height(spec: ObjectSpec, quat: np.ndarray) -> float:
    """Height (m) of the body origin at which the object, turned by `quat`, rests its lowest
    collision vertex on the ground (0 for an upright object whose base is at its origin)."""
    z = np.concatenate(spec.convex_parts) @ quat_to_mat(np.asarray(quat, float))[2]
    return float(max(0.0, -z.min()))


def footprint_radius(spec: ObjectSpec, tip: float | None = None) -> float:
    """Radius of the object's footprint circle about its body origin (upright, or lying)."""
    v = spec.visual_vertices
    if tip is not None:  # the yaw turns the footprint about the origin: its radius is the same
        v = v @ quat_to_mat(orientation(0.0, tip)).T
    return float(np.max(np.linalg.norm(v[:, :2], axis=1)))


def sample_placement(
    rng: np.random.Generator, spec: ObjectSpec, motion: str = STATIC, lying: bool = False
) -> Placement:
    """A random start; motion is one of `MOTIONS` (static, slide or carried). `lying` draws
    the tip's direction first (the upright starts' streams are unchanged)."""
    if motion not in MOTIONS:
        expected = f"{', '.join(MOTIONS[:-1])} or {MOTIONS[-1]}"
        raise ValueError(f"unknown motion {motion!r}: expected {expected}")
    tip = float(rng.uniform(0.0, 2.0 * np.pi)) if lying else None
    r = footprint_radius(spec, tip)
    fx, fy = HAND_FOOTPRINT
    for _ in range(1000):
        xy = np.array([rng.uniform(*AREA_X), rng.uniform(*AREA_Y)])
        if np.linalg.norm(xy) - r < MIN_DISTANCE:
            continue
        # distance from the circle's centre to the open hand's rectangle [0, fx] x [-fy, fy]
        dx = max(0.0, xy[0] - fx)
        dy = max(0.0, abs(xy[1]) - fy)
        if np.hypot(dx, dy) < r + 0.005:
            continue
        break
    else:  # pragma: no cover - the area always has room for objects the hand can grasp
        raise RuntimeError(f"no free placement for {spec.name} (footprint radius {r:.3f} m)")
    yaw = float(rng.uniform(0.0, 2.0 * np.pi))
    p = Placement(xy=xy, yaw=yaw, tip=tip)
    if motion != STATIC:
        lo, hi = SLIDE_SPEED if motion == SLIDE else CARRY_SPEED
        ang = rng.uniform(0.0, 2.0 * np.pi)
        v = rng.uniform(lo, hi) * np.array([np.cos(ang), np.sin(ang)])
        if motion == SLIDE:
            p.velocity = v
        else:
            p.carried = v
    return p
