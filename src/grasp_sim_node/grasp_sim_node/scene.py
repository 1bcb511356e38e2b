"""MJCF of the scene: ground, the BH8-282 hand on a planar wrist, the objects and the sensors.

Everything runs inside MuJoCo at 500 Hz so that many substeps need no Python:
- wrist x, y, z, yaw: integrated-velocity actuators (the activation integrates the commanded
  velocity into a setpoint that a stiff PD servo tracks), like a Cartesian velocity interface;
- finger flexion: one position actuator per finger on a fixed tendon q_prox + q_dist. Springs on
  both joints with stiffness ratio 1 : 1/COUPLING set q_dist = COUPLING * q_prox while nothing
  blocks the finger; when contact stops the proximal link the tendon error grows and the same
  motor keeps closing the distal link (the BH's TorqueSwitch behaviour);
- spread: a servo on finger 1's spread joint, finger 2 follows by an equality;
- every finger motor tracks a setpoint that moves at no more than the BH8's joint speeds
  (`hand.QDOT_MAX`: 140 deg of flexion in about 1 s, 180 deg of spread in 0.5 s), as the real
  hand's motors do, however far the policy moves its target at once.
Each object gets its own model (`build_models`, padded to one MjData layout); `GraspSim` runs
each simulation on its object's model.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from grasp_msgs_py import hand
from grasp_sim_node.object_spec import ObjectSpec

FRICTION = "0.8 0.005 0.0001"  # sliding 0.8 everywhere (MuJoCo combines by max)
HAND_RGBA = (0.25, 0.25, 0.25, 1.0)
GROUND_RGBA = (0.6, 0.6, 0.6, 1.0)

# Gains of the PD layer (per unit of joint/tendon error); chosen for stability at dt = 2 ms.
WRIST_KP, WRIST_KV = 3000.0, 120.0  # N/m, N s/m
WRIST_KP_YAW, WRIST_KV_YAW = 60.0, 3.0  # N m/rad, N m s/rad
WRIST_FORCE = 80.0  # N, force limit of the translational servos
WRIST_TORQUE = 8.0  # N m
FINGER_KP, FINGER_KV = 8.0, 0.12  # N m/rad on the tendon
SPREAD_KP, SPREAD_KV = 6.0, 0.1
PROX_STIFFNESS = 0.08  # N m/rad; distal gets PROX_STIFFNESS / COUPLING
JOINT_DAMPING = 0.02
# Reflected motor inertia of the geared finger joints. Without it the links' tiny inertia makes
# MuJoCo's (inertia-scaled) soft joint limits give way by tens of degrees under motor torque.
JOINT_ARMATURE = 0.003  # kg m^2
LIMIT_SOLREF = "0.004 1"
WRIST_RANGE = ((-0.6, 1.2), (-0.9, 0.9), (0.0, 0.35), (-2.0 * np.pi, 2.0 * np.pi))


@dataclass(frozen=True)
class HandGeom:
    """A collision geom of the hand: which part it belongs to and which surface it is."""

    name: str
    part: str  # "palm", "f1", "f2", "f3"
    link: str  # body name
    inner: bool  # grasping surface (True) or back/side (False)


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def hand_geoms() -> list[HandGeom]:
    geoms = [HandGeom("palm_in", "palm", "palm", True), HandGeom("palm_out", "palm", "palm", False)]
    # the knuckles sit on the palm's face: an object pressed on them is held against the palm
    geoms += [HandGeom("f3_knuckle", "palm", "palm", True)]
    for f in ("f1", "f2"):
        geoms.append(HandGeom(f"{f}_knuckle", "palm", f"{f}_knuckle", True))
    for f in hand.FINGERS:
        for seg in ("prox", "dist"):
            geoms.append(HandGeom(f"{f}_{seg}_in", f, f"{f}_{seg}", True))
            geoms.append(HandGeom(f"{f}_{seg}_out", f, f"{f}_{seg}", False))
    return geoms


HAND_GEOMS = hand_geoms()
HAND_LINK_BODIES = (
    "palm",
    "f1_knuckle",
    "f2_knuckle",
    "f1_prox",
    "f1_dist",
    "f2_prox",
    "f2_dist",
    "f3_prox",
    "f3_dist",
)


def _link_xml(link: hand.Link, mass: float, children: str) -> str:
    rng = hand.JOINT_RANGES[link.joint]
    seg = link.name.split("_")[1]
    if seg == "knuckle":
        geoms = (
            f'<geom name="{link.name}" type="capsule" fromto="0.006 0 0 0.006 {-hand.A1} 0" '
            f'size="0.011" mass="{mass}"/>'
        )
        spring = ""
    else:
        length = hand.LINK_LENGTH[seg]
        t4, w2 = hand.LINK_THICKNESS / 4.0, hand.LINK_WIDTH / 2.0
        geoms = "".join(
            f'<geom name="{link.name}_{side}" type="box" pos="{length / 2} {sign * t4} 0" '
            f'size="{length / 2} {t4} {w2}" mass="{mass / 2}"/>'
            for side, sign in (("in", 1.0), ("out", -1.0))
        )
        k = PROX_STIFFNESS if seg == "prox" else PROX_STIFFNESS / hand.COUPLING
        spring = f'stiffness="{k:.6g}" springref="0"'
    joint = (
        f'<joint name="{link.joint}" type="hinge" axis="{_fmt(link.axis)}" '
        f'range="{rng[0]:.9g} {rng[1]:.9g}" damping="{JOINT_DAMPING}" armature="{JOINT_ARMATURE}" '
        f'solreflimit="{LIMIT_SOLREF}" {spring}/>'
    )
    return (
        f'<body name="{link.name}" pos="{_fmt(link.pos)}" quat="{_fmt(link.quat)}" gravcomp="1">'
        f"{joint}{geoms}{children}</body>"
    )


def _finger_tree(parent: str) -> str:
    out = ""
    for link in hand.LINKS:
        if link.parent == parent:
            seg = link.name.split("_")[1]
            out += _link_xml(link, hand.LINK_MASS[seg], _finger_tree(link.name))
    return out


def _keypoint_sites(frame: str) -> str:
    return "".join(
        f'<site name="{hand.KEYPOINT_NAMES[i]}" pos="{_fmt(pos)}" size="0.002" group="4"/>'
        for i, (fr, pos, _) in enumerate(hand.KEYPOINTS)
        if fr == frame
    )


def _inject_sites(tree: str) -> str:
    """Put each frame's key point sites right after its body's opening tag."""
    for link in hand.LINKS:
        tag = f'<body name="{link.name}" '
        start = tree.index(tag)
        end = tree.index(">", start) + 1
        tree = tree[:end] + _keypoint_sites(link.name) + tree[end:]
    return tree


def hand_xml() -> str:
    px, py, pz = hand.PALM_HALF
    n_fingers = sum(hand.LINK_MASS[link.name.split("_")[1]] for link in hand.LINKS)
    palm_mass = hand.HAND_MASS - n_fingers
    tree = _inject_sites(_finger_tree("palm"))
    w = hand.HOME_WRIST
    return f"""
    <body name="wrist" pos="{_fmt(w)}" gravcomp="1">
      <joint name="wrist_x" type="slide" axis="1 0 0" range="{_fmt(WRIST_RANGE[0])}"/>
      <joint name="wrist_y" type="slide" axis="0 1 0" range="{_fmt(WRIST_RANGE[1])}"/>
      <joint name="wrist_z" type="slide" axis="0 0 1" range="{_fmt(WRIST_RANGE[2])}"/>
      <joint name="wrist_yaw" type="hinge" axis="0 0 1" range="{_fmt(WRIST_RANGE[3])}"/>
      <inertial pos="0 0 0" mass="0.01" diaginertia="1e-5 1e-5 1e-5"/>
      <body name="palm" pos="{hand.DW} 0 0" gravcomp="1">
        <inertial pos="{-px} 0 0" mass="{palm_mass:.6g}"
          diaginertia="{palm_mass * (py**2 + pz**2) / 3:.6g} {palm_mass * (px**2 + pz**2) / 3:.6g}
                       {palm_mass * (px**2 + py**2) / 3:.6g}"/>
        <site name="palm" pos="0 0 0" size="0.004" group="4"/>
        {_keypoint_sites("palm")}
        <geom name="palm_in" type="box" pos="-0.003 0 0" size="0.003 {py} {pz}" mass="0"/>
        <geom name="palm_out" type="box" pos="{-px - 0.003} 0 0" size="{px - 0.003} {py} {pz}"
          mass="0"/>
        <geom name="f3_knuckle" type="capsule" fromto="0.006 {hand.A1 - 0.012} 0
          0.006 {hand.A1 + 0.004} 0" size="0.011" mass="0"/>
        {tree}
      </body>
    </body>"""


def finger_rate(motor: int) -> float:
    """Setpoint speed limit of finger motor `motor` (hand.FINGER_MOTORS order) in its own
    units: rad/s of the spread joint, rad/s of the flexion tendon q_prox + q_dist (the
    proximal joint's QDOT_MAX while the distal follows it at COUPLING)."""
    if motor == 0:
        return float(hand.QDOT_MAX[0])
    return float(hand.QDOT_MAX[motor]) * (1.0 + hand.COUPLING)


def _actuators_xml() -> str:
    acts = []
    for j, kp, kv, frc, motor in (
        ("wrist_x", WRIST_KP, WRIST_KV, WRIST_FORCE, "vx"),
        ("wrist_y", WRIST_KP, WRIST_KV, WRIST_FORCE, "vy"),
        ("wrist_z", WRIST_KP, WRIST_KV, WRIST_FORCE, "vz"),
        ("wrist_yaw", WRIST_KP_YAW, WRIST_KV_YAW, WRIST_TORQUE, "wyaw"),
    ):
        vmax = hand.WRIST_WMAX if j == "wrist_yaw" else hand.WRIST_VMAX
        rng = WRIST_RANGE[hand.WRIST_JOINTS.index(j)]
        acts.append(
            f'<general name="{motor}" joint="{j}" dyntype="integrator" gaintype="fixed" '
            f'biastype="affine" gainprm="{kp}" biasprm="0 {-kp} {-kv}" ctrlrange="{-vmax} {vmax}" '
            f'actrange="{_fmt(rng)}" forcerange="{-frc} {frc}"/>'
        )
    # Finger motors: integrated-velocity setpoints too, so that the setpoint (the activation)
    # moves at no more than the hand's joint speed (`hand.QDOT_MAX`) however far a new target
    # is; `GraspSim` sets the setpoint's velocity (ctrl) once per control period. A stiff PD
    # servo tracks the setpoint, on the spread joint and on each finger's flexion tendon.
    tau = hand.TAU_MAX
    tmax = hand.PROX_RANGE[1] * (1.0 + hand.COUPLING)
    motors = [("spread", 'joint="f1_spread"', SPREAD_KP, SPREAD_KV, hand.SPREAD_RANGE)]
    for f in hand.FINGERS:
        motors.append((f, f'tendon="{f}_flex"', FINGER_KP, FINGER_KV, (0.0, tmax)))
    for i, (name, target, kp, kv, rng) in enumerate(motors):
        vmax = finger_rate(i)
        acts.append(
            f'<general name="{name}" {target} dyntype="integrator" gaintype="fixed" '
            f'biastype="affine" gainprm="{kp}" biasprm="0 {-kp} {-kv}" '
            f'ctrlrange="{-vmax:.9g} {vmax:.9g}" actrange="{_fmt(rng)}" '
            f'forcerange="{-tau[i]} {tau[i]}"/>'
        )
    return "<actuator>" + "".join(acts) + "</actuator>"


def _tendons_xml() -> str:
    return (
        "<tendon>"
        + "".join(
            f'<fixed name="{f}_flex"><joint joint="{f}_prox" coef="1"/>'
            f'<joint joint="{f}_dist" coef="1"/></fixed>'
            for f in hand.FINGERS
        )
        + "</tendon>"
    )


OBJECT_BODY = "object"  # the free body of every model's one object


def _sensors_xml() -> str:
    """Contact counters: every hand geom against the object, self-collisions, hand-ground."""
    s = [
        f'<contact name="c_{g.name}" geom1="{g.name}" body2="{OBJECT_BODY}" data="found"/>'
        for g in HAND_GEOMS
    ]
    pairs = [
        ("f1_knuckle", "f2_knuckle"),
        ("f1_knuckle", "f3_prox"),
        ("f2_knuckle", "f3_prox"),
    ]
    for a, b in pairs:
        s.append(f'<contact name="self_{a}_{b}" subtree1="{a}" subtree2="{b}" data="found"/>')
    for a in ("f1_prox", "f2_prox", "f3_dist"):  # links not excluded from the palm as parents
        s.append(f'<contact name="self_{a}_palm" subtree1="{a}" body2="palm" data="found"/>')
    s.append('<contact name="ground_hand" subtree1="wrist" geom2="ground" data="found"/>')
    return "<sensor>" + "".join(s) + "</sensor>"


def object_prefix(i: int) -> str:
    """Names of object i's geoms and meshes start with this (its visual geom: prefix + '_vis')."""
    return f"o{i}"


def _pad_xml(n_geoms: int, mesh_faces: tuple[int, ...], at: np.ndarray) -> tuple[str, str]:
    """(asset_xml, geom_xml) that only size a model: n_geoms tiny spheres at the object's centre
    of mass that collide with nothing (contype 2 meets no conaffinity 2 in another body) but
    count as collision geoms, and meshes of the given face counts that no geom uses."""
    geoms = "".join(
        f'<geom name="pad{k}" type="sphere" size="0.001" pos="{_fmt(at)}" group="5" '
        f'contype="2" conaffinity="2" mass="0" rgba="0 0 0 0"/>'
        for k in range(n_geoms)
    )
    assets = ""
    for k, n in enumerate(mesh_faces):  # a flat strip of n triangles
        v = [(i // 2 * 1e-3, (i % 2) * 1e-3, 0.0) for i in range(n + 2)]
        f = [(i, i + 1, i + 2) for i in range(n)]
        assets += (
            f'<mesh name="pad_mesh{k}" inertia="shell" vertex="{_fmt(v)}" '
            f'face="{" ".join(str(x) for t in f for x in t)}"/>'
        )
    return assets, geoms


def scene_xml(
    spec: ObjectSpec, prefix: str = "o0", pad_geoms: int = 0, pad_meshes: tuple[int, ...] = ()
) -> str:
    """The hand, the ground and one object (body OBJECT_BODY, geoms named prefix_*); the pads
    (`_pad_xml`) give models of different objects one MjData layout."""
    from grasp_sim_node import objects as objmod

    assets, geoms = objmod.mjcf_assets(spec, prefix=prefix)
    pad_assets, pads = _pad_xml(pad_geoms, pad_meshes, np.asarray(spec.com))
    inertia = np.asarray(spec.inertia)
    full = _fmt(
        [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    )
    body = (
        f'<body name="{OBJECT_BODY}" pos="0.3 0 0">'
        f'<freejoint name="{OBJECT_BODY}_free"/>'
        f'<inertial pos="{_fmt(spec.com)}" mass="{spec.mass:.9g}" fullinertia="{full}"/>'
        f"{geoms}{pads}</body>"
    )
    gr = _fmt(GROUND_RGBA)
    return f"""<mujoco model="bh8_planar_grasp">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <size memory="20M"/>
  <visual><global offwidth="640" offheight="480"/><quality shadowsize="0"/></visual>
  <default>
    <geom friction="{FRICTION}" condim="3" rgba="{_fmt(HAND_RGBA)}"/>
  </default>
  <asset>{assets}{pad_assets}</asset>
  <worldbody>
    <light name="top" pos="0.3 0 2.5" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="ground" type="plane" size="4 4 0.1" rgba="{gr}"/>
    {hand_xml()}
    {body}
  </worldbody>
  <equality>
    <joint name="spread_sym" joint1="f2_spread" joint2="f1_spread" polycoef="0 1 0 0 0"/>
  </equality>
  {_tendons_xml()}
  {_actuators_xml()}
  {_sensors_xml()}
</mujoco>"""


def build_models(objects: list[ObjectSpec]) -> list[mujoco.MjModel]:
    """One model per object, all of one MjData layout, so that one `mujoco.batch.Batch` runs
    each simulation on its object's model (`Batch.set_models`).

    A simulation's model holds its own object only: parked copies of the others (the earlier
    design) cost 8-10 % of a physics step (their free joints' kinematics, inertia and
    integration). The layout needs equal geom and bounding-volume counts: the models with fewer
    collision geoms get non-colliding pad geoms, and unused pad meshes (a mesh of n faces adds
    2n - 1 bounding volumes) even out the meshes' bounding volumes.
    """
    if not objects:
        raise ValueError("build_models needs at least one object")
    from grasp_sim_node import objects as objmod

    names = [object_prefix(i) for i in range(len(objects))]
    pairs = list(zip(objects, names, strict=True))
    n_geoms = [objmod.mjcf_assets(s, prefix=n)[1].count("<geom ") for s, n in pairs]
    pads = [max(n_geoms) - k for k in n_geoms]
    first = [
        mujoco.MjModel.from_xml_string(scene_xml(s, n, k))
        for (s, n), k in zip(pairs, pads, strict=True)
    ]
    if len(first) == 1:
        return first
    target = max(m.nbvh for m in first) + 6  # every deficit >= 6: one or two pad meshes
    out = [
        mujoco.MjModel.from_xml_string(scene_xml(s, n, k, _mesh_pads(target - m.nbvh)))
        for (s, n), k, m in zip(pairs, pads, first, strict=True)
    ]
    for s, m in zip(objects, out, strict=True):
        if m.nbvh != target or m.ngeom != first[0].ngeom:
            raise RuntimeError(
                f"{s.name}: padding gave {m.ngeom} geoms / {m.nbvh} bounding "
                f"volumes, not {first[0].ngeom} / {target}"
            )
    return out


def _mesh_pads(deficit: int) -> tuple[int, ...]:
    """Face counts of pad meshes adding exactly `deficit` (>= 6) bounding volumes (2n - 1 each)."""
    if deficit % 2:
        return ((deficit + 1) // 2,)
    return (2, (deficit - 2) // 2)
