"""The privileged state: what the simulator knows and the policy's state S does not.

With `EnvConfig.privileged_state` the learning env appends this block to each observation, so
that an asymmetric critic (`grasp_learning.asymmetric`) can see the object's true pose and
velocity, the contacts and the episode clock while the actor keeps the paper's S (the first
`obs_layout.SIZE` entries). Nothing deployed reads it: exported policies, the trial runner and
the nodes see S alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_msgs_py import hand, obs_layout
from grasp_msgs_py.services import INITIAL_STATES
from grasp_sim_node import scene
from grasp_sim_node.grasp_state import relative_speed, secured_contacts
from grasp_sim_node.sim import ContactState, GraspSim, quat_to_mat


@dataclass(frozen=True)
class Field:
    name: str
    size: int
    doc: str


FIELDS: tuple[Field, ...] = (
    Field("object_pos", 3, "object centre of mass, palm frame (m)"),
    Field("object_rot", 6, "first two columns of the palm-from-object rotation"),
    Field("object_vel", 3, "object linear velocity, palm axes (m/s)"),
    Field("object_angvel", 3, "object angular velocity, palm axes (rad/s)"),
    Field("relative_speed", 1, "object speed relative to the moving hand (m/s)"),
    Field("object_half_size", 3, "half extents of the object's bounding box, body axes (m)"),
    Field("object_mass", 1, "object mass (kg)"),
    Field("motor_qdot", 4, "finger motor joint speeds / hand.QDOT_MAX"),
    Field("inner_contacts", 4, "inner-surface contact of f1, f2, f3, palm (0/1)"),
    Field("outer_contact", 1, "any outer-surface contact (0/1)"),
    Field("links", 1, "hand links touching the object / number of links"),
    Field("secured", 1, "the secured-grasp contacts hold (0/1)"),
    Field("time", 1, "steps of the episode / interaction steps (above 1: the lift phase)"),
    Field("start", len(INITIAL_STATES), "the episode's kind of start, one-hot"),
)
SIZE = sum(f.size for f in FIELDS)


def observation_size(privileged: bool) -> int:
    """Length of the env's observation: S, then the privileged block if it is on."""
    return obs_layout.SIZE + (SIZE if privileged else 0)


def half_sizes(specs) -> np.ndarray:
    """Half extents (n, 3) of each object's visual vertices' bounding box, body axes."""
    return np.array([np.ptp(s.visual_vertices, axis=0) / 2.0 for s in specs])


def privileged_state(
    sim: GraspSim,
    contacts: ContactState,
    obj_half: np.ndarray,
    obj_mass: np.ndarray,
    steps: np.ndarray,
    max_steps: int,
    kinds: list[str],
) -> np.ndarray:
    """The privileged block (E, SIZE) float32 of every env, laid out as FIELDS.

    obj_half, obj_mass: the active object's half extents (E, 3) and mass (E,); steps: each env's
    steps so far; kinds: each env's start kind (one of services.INITIAL_STATES).
    """
    r_palm, p_palm = sim.palm_pose()  # (E, 3, 3) world-from-palm, (E, 3)
    to_palm = np.swapaxes(r_palm, 1, 2)
    com = sim.object_com()
    _, quat = sim.object_pose()
    rot = to_palm @ quat_to_mat(quat)  # palm-from-object
    vel = sim.object_vel()
    start = np.zeros((sim.n_envs, len(INITIAL_STATES)))
    start[np.arange(sim.n_envs), [INITIAL_STATES.index(k) for k in kinds]] = 1.0
    parts = [
        np.einsum("eij,ej->ei", to_palm, com - p_palm),
        rot[:, :, :2].transpose(0, 2, 1).reshape(-1, 6),
        np.einsum("eij,ej->ei", to_palm, vel[:, :3]),
        np.einsum("eij,ej->ei", to_palm, vel[:, 3:]),
        relative_speed(sim)[:, None],
        obj_half,
        np.asarray(obj_mass, float)[:, None],
        sim.motor_qdot() / hand.QDOT_MAX,
        contacts.inner_parts.astype(float),
        contacts.outer.astype(float)[:, None],
        (contacts.links / len(scene.HAND_LINK_BODIES))[:, None],
        secured_contacts(contacts.inner_parts).astype(float)[:, None],
        (np.asarray(steps, float) / max_steps)[:, None],
        start,
    ]
    out = np.concatenate(parts, axis=1).astype(np.float32)
    assert out.shape[1] == SIZE
    return out
