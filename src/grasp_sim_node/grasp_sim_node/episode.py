"""One episode of a simulated environment, ROS-free: how it starts, how its grasp is tracked
and how it is disturbed. The learning env (`grasp_learning.env`), the trial runner
(`grasp_learning.trial`) and sim_node run their episodes through this module, so a start, a
secured grasp, a recovery time and a push mean the same thing offline and on ROS.

- `draw_start` / `apply_start`: a start (a normal placement or a key initial state) drawn from
  an episode's random stream, then applied to one environment of a GraspSim; `apply_start`
  returns where the action filter starts.
- `GraspTracker`: secured-grasp timing, failure events and contacts while reopening, for E
  environments (the definitions in grasp_learning.trial's docstring).
- `disturb`: a push, force or teleport of one environment's object.
- `Episode`: one environment's episode as sim_node runs it (GraspSim with one environment):
  the tracker, the first contact, the disturbances, an armed push and the lift test's record.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from grasp_msgs_py import actions, hand
from grasp_msgs_py.services import KEY_STARTS, NORMAL, DisturbRequest
from grasp_sim_node import key_states, lift
from grasp_sim_node.grasp_state import SECURE_HOLD, SECURE_SPEED, relative_speed, secured_contacts
from grasp_sim_node.object_spec import ObjectSpec
from grasp_sim_node.placement import Placement, orientation, rest_height, sample_placement
from grasp_sim_node.reactive import hand_object_distance
from grasp_sim_node.sim import GraspSim

REOPENED_ANGLE = 0.5  # rad: every proximal joint below it, the hand has reopened (29 deg)
PROX = [hand.FINGER_JOINTS.index(f"{f}_prox") for f in hand.FINGERS]  # finger_q columns


# ---------------------------------------------------------------------------------- the start
def object_description(spec: ObjectSpec) -> dict:
    """The object as sim_node's object info describes it (name, colour, mass, mesh, size)."""
    return {
        "name": spec.name,
        "rgba": list(spec.rgba),
        "mass": float(spec.mass),
        "source": spec.source,
        "height": spec.height,
        "radius": spec.radius,
    }


@dataclass
class Start:
    """Where an episode begins: the object's pose and motion, or a key initial state."""

    kind: str  # services.NORMAL or one of services.KEY_STARTS
    motion: str  # one of services.MOTIONS (key starts: static)
    obj_xy: np.ndarray  # (2,) the object's body origin, world
    obj_yaw: float
    obj_vel: np.ndarray | None = None  # (2,) initial sliding velocity
    carried_vel: np.ndarray | None = None  # (2,) carried velocity
    key: key_states.KeyStart | None = None
    push: np.ndarray | None = None  # (3,) a training push armed for this episode (learning env)
    tip: float | None = None  # lying (learning env): see placement.orientation

    @property
    def velocity(self) -> np.ndarray | None:
        return self.obj_vel if self.obj_vel is not None else self.carried_vel

    def as_dict(self) -> dict:
        """The start as sim_node's object info reports it."""
        v = self.velocity
        out = {
            "x": float(self.obj_xy[0]),
            "y": float(self.obj_xy[1]),
            "yaw": float(self.obj_yaw),
            "velocity": None if v is None else np.asarray(v, float).tolist(),
        }
        if self.tip is not None:
            out["tip"] = float(self.tip)
        if self.key is not None:
            out["wrist"] = self.key.wrist.tolist()
        return out


def draw_start(
    rng: np.random.Generator,
    spec: ObjectSpec,
    kind: str,
    motion: str,
    placement: Placement | None = None,
) -> Start:
    """A start of `kind` (normal or a key state) drawn from `rng`; a normal start takes
    `placement` instead of drawing one when it is given (rng untouched then)."""
    if kind == NORMAL:
        p = placement or sample_placement(rng, spec, motion)
        return Start(kind, motion, p.xy, p.yaw, p.velocity, p.carried, tip=p.tip)
    ks = key_states.KEY_STARTS[kind](rng, spec)
    return Start(kind, motion, ks.obj_xy, ks.obj_yaw, key=ks)


def with_request(
    start: Start, x: float | None, y: float | None, yaw: float | None, velocity
) -> Start:
    """A normal start with a caller's pose or velocity (sim_node's /grasp/reset arguments) in
    place of the drawn ones."""
    xy = np.array([x, y], float) if x is not None else start.obj_xy
    yaw = yaw if yaw is not None else start.obj_yaw
    vel = {}
    if velocity is not None and start.obj_vel is not None:
        vel["obj_vel"] = np.asarray(velocity, float)
    elif velocity is not None and start.carried_vel is not None:
        vel["carried_vel"] = np.asarray(velocity, float)
    return dataclasses.replace(start, obj_xy=xy, obj_yaw=float(yaw), **vel)


def apply_start(
    sim: GraspSim,
    env: int,
    obj: int,
    start: Start,
    scale: actions.ActionScale | None = None,
) -> np.ndarray:
    """Reset environment `env` of `sim` into `start` with object `obj` (a key start runs its
    closing motion); returns the action filter's start (7,), normalised: the zero action, or
    for a key start the pose the hand holds, so that the policy takes over from there."""
    if start.key is not None:
        key_states.reset_to(sim, env, obj, start.key)
        targets = key_states.hold_targets(start.key)
        return actions.to_normalised(np.zeros(3), targets, scale or actions.ActionScale())
    quat = orientation(start.obj_yaw, start.tip)
    sim.reset(
        [env],
        [obj],
        np.asarray(start.obj_xy)[None],
        obj_quat=quat[None],
        obj_z=[rest_height(sim.objects[obj], quat) if start.tip is not None else 0.0],
        obj_vel=None if start.obj_vel is None else np.asarray(start.obj_vel)[None],
        carried_vel=None if start.carried_vel is None else np.asarray(start.carried_vel)[None],
    )
    return np.zeros(actions.ACTION_SIZE)


# --------------------------------------------------------------------------------- the grasp
def reopened(prox: np.ndarray) -> np.ndarray:
    """Whether each hand (E,) has reopened: every proximal joint angle (E, 3) below
    REOPENED_ANGLE; the reopening phase after a failure ends here."""
    return (np.asarray(prox) < REOPENED_ANGLE).all(1)


def secure_now(sim: GraspSim, inner_parts: np.ndarray) -> np.ndarray:
    """The secured-grasp condition at this instant (E,): contacts and relative speed."""
    return secured_contacts(inner_parts) & (relative_speed(sim) < SECURE_SPEED)


class GraspTracker:
    """Secured-grasp timing and failure bookkeeping of E trials (grasp_learning.trial's
    definitions): times in s from the start of the interaction."""

    def __init__(
        self, n: int, dt: float, failure_at_start: bool = False, needs_failure: bool = False
    ):
        self.dt = dt
        self.hold = np.zeros(n)
        self.secured_at = np.full(n, np.nan)
        self.failure_at = np.full(n, 0.0 if failure_at_start else np.nan)
        self.needs_failure = needs_failure  # count only grasps after a failure event
        self.outer = np.zeros(n, bool)
        self.reopening = np.full(n, failure_at_start)  # between a failure and the open hand
        self.reopen_outer = np.zeros(n, bool)

    def update(
        self, t: float, secure_now: np.ndarray, outer: np.ndarray, prox: np.ndarray | None = None
    ) -> None:
        """One control step ending at time t: the condition now, outer contacts now, the
        proximal joint angles (E, 3) now (None: the reopening phases stay as they are)."""
        self.outer |= outer
        self.reopen_outer |= outer & self.reopening
        if prox is not None:
            self.reopening &= ~reopened(prox)
        self.hold = np.where(secure_now, self.hold + self.dt, 0.0)
        new = (self.hold >= SECURE_HOLD - 1e-9) & np.isnan(self.secured_at)
        if self.needs_failure:
            new &= np.isfinite(self.failure_at)
        self.secured_at[new] = t

    def secured(self, env: int) -> bool:
        """Whether env's grasp is secured now (the condition has held for SECURE_HOLD)."""
        return bool(self.hold[env] >= SECURE_HOLD - 1e-9)

    def failure(self, env: int, t: float) -> None:
        """A failure event (the push): earlier grasps no longer count."""
        self.failure_at[env] = t
        self.hold[env] = 0.0
        self.secured_at[env] = np.nan
        self.reopening[env] = True

    def recovery_time(self, env: int, lifted: bool) -> float | None:
        fa, sa = self.failure_at[env], self.secured_at[env]
        if not lifted or np.isnan(fa) or np.isnan(sa):
            return None
        return float(sa - fa)

    def outcome(self, env: int, lifted: bool) -> dict:
        """env's grasp figures as a trial result reports them (None where nothing happened)."""
        fa, sa = self.failure_at[env], self.secured_at[env]
        return {
            "secured_at": None if np.isnan(sa) else float(sa),
            "failure_at": None if np.isnan(fa) else float(fa),
            "recovery_time": self.recovery_time(env, lifted),
            "outer_contact": bool(self.outer[env]),
            "reopen_outer_contact": None if np.isnan(fa) else bool(self.reopen_outer[env]),
        }


# --------------------------------------------------------------------------- disturbances
def disturb(sim: GraspSim, env: int, req: DisturbRequest) -> dict:
    """Apply a disturbance to env's object now; returns what changed: the object's mass, the
    vector in the world frame (a palm-frame vector rotated by the wrist's yaw: palm x = the
    approach direction, z up) and, for a push spread over a duration, the force."""
    mass = float(sim.obj_mass[sim.active[env]])
    out: dict = {"mass": mass}
    vec = None if req.vector is None else np.asarray(req.vector, dtype=float)
    if vec is not None and req.frame == "palm":
        vec = hand.yaw_matrix(float(sim.wrist_q()[env, 3])) @ vec
        out["vector"] = vec.tolist()
    if req.kind == "push":
        if not req.duration:
            sim.push([env], vec[None])
        else:  # the same velocity change, spread over `duration` as a constant force
            force = mass * vec / req.duration
            sim.apply_force([env], force[None], req.duration)
            out["force"] = force.tolist()
    elif req.kind == "force":
        sim.apply_force([env], vec[None], req.duration)
    else:
        quat = None if req.quat is None else np.asarray(req.quat)[None]
        sim.teleport([env], np.asarray(req.position)[None], quat)
    return out


# ------------------------------------------------------------------- sim_node's episode
class Episode:
    """One episode of a single-environment GraspSim as sim_node runs it: times are seconds of
    sim time from the episode's start (the node converts to and from stamps)."""

    def __init__(self, sim: GraspSim, index: int, start: Start, info: dict):
        self.sim = sim
        self.index = index
        self.start = start
        self.info = info  # what /grasp/object_info reports
        self.tracker = GraspTracker(1, sim.control_dt, failure_at_start=start.kind in KEY_STARTS)
        self.finished = False  # the lift test ran
        self.first_contact_at: float | None = None
        self.first_secured_at: float | None = None
        self.disturbed_at: float | None = None
        self.disturbances = 0
        self.disturbance: dict | None = None  # the last one applied (as the service answers)
        self.armed: DisturbRequest | None = None  # a push waiting for its trigger distance
        self.self_collision = False
        self.ground = False
        self.lift: dict | None = None

    @property
    def secured(self) -> bool:
        return self.tracker.secured(0)

    @property
    def secured_at(self) -> float | None:
        """The first secured grasp since the start or since the last disturbance."""
        sa = self.tracker.secured_at[0]
        return None if np.isnan(sa) else float(sa)

    def update(self, t: float) -> tuple[dict, list[tuple[str, str]]]:
        """The end of a control period at t: track the grasp (until the lift test); returns
        the contact state (without stamp and node state) and what happened, as (severity,
        text) pairs for the log."""
        sim = self.sim
        c = sim.contacts()
        sc = bool(secured_contacts(c.inner_parts)[0])
        rel = float(relative_speed(sim)[0])
        log: list[tuple[str, str]] = []
        if not self.finished:
            if c.geom_counts[0].sum() > 0 and self.first_contact_at is None:
                self.first_contact_at = t
                log.append(("info", f"first hand-object contact at t = {t:.2f} s"))
            if bool(c.self_collision[0]) and not self.self_collision:
                log.append(("warning", f"self-collision at t = {t:.2f} s"))
            if bool(c.ground[0]) and not self.ground:
                log.append(("warning", f"the hand touches the ground at t = {t:.2f} s"))
            self.self_collision |= bool(c.self_collision[0])
            self.ground |= bool(c.ground[0])
            was, had = self.secured, self.secured_at is not None
            ok = np.array([sc and rel < SECURE_SPEED])
            self.tracker.update(t, ok, c.outer[:1], sim.finger_q()[:1, PROX])
            if self.secured and not had:
                self.first_secured_at = self.first_secured_at or t
                log.append(("info", f"grasp secured at t = {t:.2f} s"))
            elif self.secured and not was:
                log.append(("info", f"grasp secured again at t = {t:.2f} s"))
            elif was and not self.secured:
                log.append(("info", f"grasp no longer secured at t = {t:.2f} s"))
        return self.contact_state(t, c, sc, rel), log

    def contact_state(self, t: float, c=None, sc: bool | None = None, rel=None) -> dict:
        sim = self.sim
        c = sim.contacts() if c is None else c
        sc = bool(secured_contacts(c.inner_parts)[0]) if sc is None else sc
        rel = float(relative_speed(sim)[0]) if rel is None else rel
        return {
            "t": t,
            "episode": self.index,
            "inner": dict(zip(hand.GRASP_PARTS, c.inner_parts[0].tolist(), strict=True)),
            "outer": bool(c.outer[0]),
            "links": int(c.links[0]),
            "secured_contacts": sc,
            "relative_speed": rel,
            "secured": self.secured,
            "secured_at": self.secured_at,
            "disturbed_at": self.disturbed_at,
            "disturbances": self.disturbances,
            "disturbance": self.disturbance,
            "armed": self.armed is not None,
            "self_collision": bool(c.self_collision[0]),
            "ground": bool(c.ground[0]),
            "finished": self.finished,
        }

    def disturb(self, req: DisturbRequest, t: float, stamp: float | None = None) -> dict:
        """Apply a disturbance now: a failure event (earlier grasps no longer count). Returns
        what the service answers (with the caller's `stamp`, if given)."""
        out = {**req.as_dict(), "episode": self.index}
        if stamp is not None:
            out["stamp"] = stamp
        out.update(t=t, **disturb(self.sim, 0, req))
        self.disturbances += 1
        self.disturbed_at = t
        self.disturbance = out
        self.tracker.failure(0, t)
        return out

    def refuse_arm(self) -> str | None:
        """Why a push cannot be armed now (None: it can)."""
        if self.finished:
            return f"episode {self.index} is finished (lift test ran): nothing to arm"
        if self.armed is not None:
            return (
                f"a push is armed already ({self.armed.as_dict()}); it fires, or a reset "
                "discards it"
            )
        return None

    def fire_if_due(self, t: float, stamp: float | None = None) -> dict | None:
        """The armed push fires at the end of the first period whose hand is within its
        distance of the object (or at its `latest` time); returns it when it fired."""
        req = self.armed
        if req is None or self.finished:
            return None
        d = float(hand_object_distance(self.sim, [0])[0])
        if d >= req.within and (req.latest is None or t < req.latest - 1e-9):
            return None
        self.armed = None
        out = self.disturb(req, t, stamp)
        out["distance"] = d
        return out

    def lift_test(self, test: str, seed: int | None, t: float) -> dict:
        """Run the lift (or shake) test now; the episode is finished after it. Returns its
        record: the lift result, the grasp before it and the episode's grasp figures."""
        sim = self.sim
        c = sim.contacts()
        before = {
            "inner": dict(zip(hand.GRASP_PARTS, c.inner_parts[0].tolist(), strict=True)),
            "links": int(c.links[0]),
            "secured": self.secured,
            "secured_contacts": bool(secured_contacts(c.inner_parts)[0]),
        }
        self.finished = True
        self.armed = None
        res = lift.lift_test(sim, shake=test == "shake", rng=np.random.default_rng(seed))[0]
        out = {
            **res.as_dict(),
            "test": test,
            "seed": seed,
            "episode": self.index,
            "object": self.info["object"]["name"],
            "interaction_s": t,
            "before": before,
            "first_contact_at": self.first_contact_at,
            "first_secured_at": self.first_secured_at,
            "disturbed_at": self.disturbed_at,
            "disturbances": self.disturbances,
            **self.tracker.outcome(0, res.success),
            "self_collision": self.self_collision,
            "ground": self.ground,
        }
        if test == "shake":
            out["shake_forces"] = res.shake_forces
        self.lift = out
        return out
