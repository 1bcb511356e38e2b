"""The paper's key initial states (section III-F, Fig. 4), from which recovery is learned.

- close fingers: the fingers are already closed (on nothing) and the object stands just in
  front of them, too close to the palm, so opening them naively sweeps their backs into it;
- shallow grasp: the object is pinched by the finger tips only (the hand closes on it from
  an open start placed so that only the distal links reach it) -- an unreliable grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_msgs_py import hand
from grasp_msgs_py.services import CLOSE_FINGERS, SHALLOW_GRASP
from grasp_sim_node.object_spec import ObjectSpec
from grasp_sim_node.placement import footprint_radius
from grasp_sim_node.sim import GraspSim

CLOSED_PROX = (np.radians(105.0), np.radians(140.0))  # curled over the palm, on nothing
SHALLOW_START = np.radians(80.0)  # fingers pointing (almost) forward, distal links straight
SHALLOW_CLOSE_STEPS = 12  # control steps of closing (0.48 s) that make the fingertip grasp
SHALLOW_TARGET = np.radians(100.0)  # proximal target while closing on the object


@dataclass
class KeyStart:
    kind: str  # one of services.KEY_STARTS: CLOSE_FINGERS or SHALLOW_GRASP
    wrist: np.ndarray  # (4,) wrist joint offsets from home
    finger_q: np.ndarray  # (8,)
    obj_xy: np.ndarray  # (2,) world
    obj_yaw: float
    close_steps: int = 0  # control steps of closing to run before the episode starts
    close_targets: np.ndarray | None = None  # (4,) finger targets while closing


def _finger_q(prox: np.ndarray, spread: float) -> np.ndarray:
    q = np.zeros(len(hand.FINGER_JOINTS))
    i = hand.FINGER_JOINTS.index
    q[i("f1_spread")] = q[i("f2_spread")] = spread
    for f, p in zip(hand.FINGERS, prox, strict=True):
        q[i(f"{f}_prox")] = p
        q[i(f"{f}_dist")] = hand.COUPLING * p
    return q


def finger_front(q: np.ndarray) -> float:
    """Largest x (palm frame) reached by any finger link's surface for joints q (8,)."""
    poses = hand.link_poses_palm(q)
    reach = 0.0
    for link in hand.LINKS:
        seg = link.name.split("_")[1]
        if seg == "knuckle":
            continue
        r, p = poses[link.name]
        for x in (0.0, hand.LINK_LENGTH[seg]):
            for y in (-hand.LINK_THICKNESS / 2, hand.LINK_THICKNESS / 2):
                reach = max(reach, float((p + r @ np.array([x, y, 0.0]))[0]))
    return reach


def _palm_to_world(wrist: np.ndarray, xy_palm: np.ndarray) -> np.ndarray:
    rot, pos = hand.palm_pose_world(wrist)
    return pos[:2] + rot[:2, :2] @ xy_palm


def _start_wrist(rng: np.random.Generator) -> np.ndarray:
    """A random wrist pose inside the workspace (x, y offsets and yaw; z at the work height)."""
    return np.array([rng.uniform(0.0, 0.25), rng.uniform(-0.15, 0.15), 0.0, rng.uniform(-0.6, 0.6)])


def close_fingers(rng: np.random.Generator, spec: ObjectSpec) -> KeyStart:
    wrist = _start_wrist(rng)
    q = _finger_q(rng.uniform(*CLOSED_PROX, size=3), spread=0.0)
    r = footprint_radius(spec)
    gap = rng.uniform(0.003, 0.015)
    # off the palm's axis, over a finger's opening sweep (which passes |y| ~ 0.04-0.05 m)
    side = rng.choice([-1.0, 1.0]) * rng.uniform(0.02, 0.05)
    center_palm = np.array([finger_front(q) + gap + r, side])
    return KeyStart(
        CLOSE_FINGERS,
        wrist,
        q,
        _palm_to_world(wrist, center_palm),
        float(rng.uniform(0, 2 * np.pi)),
    )


def _half_extents(spec: ObjectSpec, yaw: float) -> tuple[float, float]:
    """Half extents of the object's footprint along world x and y after a yaw rotation."""
    c, s = np.cos(yaw), np.sin(yaw)
    v = spec.visual_vertices[:, :2] @ np.array([[c, s], [-s, c]])
    return float(np.abs(v[:, 0]).max()), float(np.abs(v[:, 1]).max())


APERTURE = 2 * (hand.A1 - hand.LINK_THICKNESS / 2)  # between open fingers' inner surfaces


def shallow_grasp(rng: np.random.Generator, spec: ObjectSpec) -> KeyStart:
    """The object stands between the distal links only; the fingers then close on it."""
    wrist = _start_wrist(rng)
    q = _finger_q(np.full(3, SHALLOW_START), spread=0.0)
    q[[hand.FINGER_JOINTS.index(f"{f}_dist") for f in hand.FINGERS]] = 0.0
    yaw_palm = float(rng.uniform(0, 2 * np.pi))
    rx, ry = _half_extents(spec, yaw_palm)
    if 2 * ry > APERTURE - 0.004:  # turn its narrow side to the fingers if it has one
        yaw_palm += np.pi / 2
        rx, ry = _half_extents(spec, yaw_palm)
    # its rear just past the distal joints, so only the distal links reach it
    x = hand.KNUCKLE_X + hand.A2 + rx + rng.uniform(0.002, 0.015)
    center_palm = np.array([x, rng.uniform(-0.005, 0.005)])
    targets = np.array([0.0, SHALLOW_TARGET, SHALLOW_TARGET, SHALLOW_TARGET])
    return KeyStart(
        SHALLOW_GRASP,
        wrist,
        q,
        _palm_to_world(wrist, center_palm),
        yaw_palm + float(wrist[3]),
        SHALLOW_CLOSE_STEPS,
        targets,
    )


KEY_STARTS = {CLOSE_FINGERS: close_fingers, SHALLOW_GRASP: shallow_grasp}


def hold_targets(ks: KeyStart) -> np.ndarray:
    """The finger targets (4,) = spread, three proximal angles (rad) the hand holds when the
    policy takes over: the closing command of a shallow grasp, or the closed fingers of a
    close-fingers start where they are. The action filter starts there (not at the open hand),
    so the policy, not the filter's reset, decides when and how the fingers reopen. Normalised
    into the action range, a finger 3 closed beyond `ActionScale.f3_max` goes back to it."""
    if ks.close_steps:
        return np.asarray(ks.close_targets, float).copy()
    return np.array([ks.finger_q[hand.FINGER_JOINTS.index(n)] for n in hand.MOTOR_JOINTS])


def reset_to(sim: GraspSim, env: int, obj: int, ks: KeyStart) -> None:
    """Reset one environment of `sim` into a key start, running its closing motion if any.

    Only environment `env` is stepped; the others keep their state and commands.
    """
    sim.reset(
        [env],
        [obj],
        ks.obj_xy[None],
        obj_yaw=[ks.obj_yaw],
        finger_q=ks.finger_q[None],
        wrist=ks.wrist[None],
    )
    if not ks.close_steps:
        return
    v = np.zeros((1, 3))
    for _ in range(ks.close_steps):
        sim.set_command(v, np.asarray(ks.close_targets, float)[None], env_ids=[env])
        sim.step(env_ids=[env])
