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

What figures show (`scene_xml(..., visual=True)`): visual geoms shaped like a BH8 (a round
palm housing with its pad, a wrist stub, knuckle housings, rounded tapered finger links with
inner pads) in geom group VISUAL_GROUP, which the cameras' MuJoCo rays exclude
(`sim.RAY_GROUPS`), with contype 0, conaffinity 0 and mass 0: they change no contact, sensor,
inertia or ray hit (tested: the same trajectories and clouds bit for bit with and without
them); two lights (one casting shadows) and a checkered ground. Renders hide the hand's
collision geoms and show these (`render.figure_model`). The simulation's own models leave them
out (`VISUAL`), so they cost its speed nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from grasp_msgs_py import contract, hand
from grasp_sim_node.object_spec import ObjectSpec

FRICTION = "0.8 0.005 0.0001"  # sliding 0.8 everywhere (MuJoCo combines by max)

# Gains of the PD layer (per unit of joint/tendon error); chosen for stability at dt = 2 ms.
WRIST_KP, WRIST_KV = 3000.0, 120.0  # N/m, N s/m
WRIST_KP_YAW, WRIST_KV_YAW = 60.0, 3.0  # N m/rad, N m s/rad
WRIST_FORCE = 80.0  # N, force limit of the translational servos
WRIST_TORQUE = 8.0  # N m
SPREAD_KP, SPREAD_KV = 6.0, 0.1
PROX_STIFFNESS = 0.08  # N m/rad; distal gets PROX_STIFFNESS / COUPLING
JOINT_DAMPING = 0.02
# Reflected motor inertia of the geared finger joints. Without it the links' tiny inertia makes
# MuJoCo's (inertia-scaled) soft joint limits give way by tens of degrees under motor torque.
JOINT_ARMATURE = 0.003  # kg m^2
LIMIT_SOLREF = "0.004 1"
WRIST_RANGE = ((-0.6, 1.2), (-0.9, 0.9), (0.0, 0.35), (-2.0 * np.pi, 2.0 * np.pi))
# The simulation's models are built without the visual geoms: harmless to the dynamics (tested)
# but 4-9 % of an mj_step (their poses are computed every substep). Renders build a visual twin
# of a simulation's model (`render.figure_model`: the same joints, so the same qpos).
VISUAL = False
VISUAL_GROUP = 2  # geom group of the visual geoms: not cast by the cameras, drawn by renders
_VIS = 'class="bh_visual"'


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


def _link_visual_xml(seg: str) -> str:
    """A BH8-like link in its frame (x along the link, +y the grasping side, z the flexion
    axis): a joint housing at the axis, a rounded link tapering to its tip, an inner pad."""
    if seg == "knuckle":  # finger 1/2's swivel arm from the spread axis to the flexion axis
        return (
            f'<geom {_VIS} type="capsule" fromto="0.006 0 0 0.006 {-hand.A1 + 0.012} 0" '
            f'size="0.012" material="bh_metal"/>'
            f'<geom {_VIS} type="cylinder" pos="{hand.KNUCKLE_X} {-hand.A1} 0" '
            f'size="0.0125 0.0115" material="bh_metal"/>'
            f'<geom {_VIS} type="cylinder" pos="0.003 0 0" quat="0.7071068 0 0.7071068 0" '
            f'size="0.016 0.006" material="bh_dark"/>'
        )
    length = hand.LINK_LENGTH[seg]
    r0, r1 = (0.0092, 0.0082) if seg == "prox" else (0.0086, 0.0062)
    mid = 0.55 * length
    return (
        f'<geom {_VIS} type="cylinder" size="{r0 + 0.0012:.4g} 0.0105" material="bh_metal"/>'
        f'<geom {_VIS} type="capsule" fromto="0.004 0 0 {mid:.4g} 0 0" size="{r0}" '
        f'material="bh_dark"/>'
        f'<geom {_VIS} type="capsule" fromto="{mid:.4g} 0 0 {length - r1:.4g} 0 0" size="{r1}" '
        f'material="bh_dark"/>'
        f'<geom {_VIS} type="box" pos="{length / 2:.4g} {r1 - 0.0006:.4g} 0" '
        f'size="{length / 2 - 0.008:.4g} 0.0014 {r1 - 0.0005:.4g}" material="bh_pad"/>'
    )


def _palm_visual_xml() -> str:
    """The palm housing (a rounded, stadium-section body filling the palm box), its pad, finger
    3's fixed knuckle and the wrist stub behind it, in the palm frame."""
    px, py, pz = hand.PALM_HALF
    ry = py - pz  # the flat middle of the stadium; the round ends have radius pz
    hx = px - 0.003
    cyl = 'quat="0.7071068 0 0.7071068 0"'  # a cylinder's axis along the palm normal (x)
    housing = "".join(
        f'<geom {_VIS} type="cylinder" pos="{-px - 0.003} {y} 0" {cyl} size="{pz} {hx}" '
        f'material="bh_metal"/>'
        for y in (-ry, ry)
    )
    housing += (
        f'<geom {_VIS} type="box" pos="{-px - 0.003} 0 0" size="{hx} {ry} {pz}" '
        f'material="bh_metal"/>'
    )
    pad = "".join(
        f'<geom {_VIS} type="cylinder" pos="-0.003 {y} 0" {cyl} size="{pz - 0.002} 0.003" '
        f'material="bh_pad"/>'
        for y in (-ry, ry)
    )
    pad += (
        f'<geom {_VIS} type="box" pos="-0.003 0 0" size="0.003 {ry} {pz - 0.002}" '
        f'material="bh_pad"/>'
    )
    back = -2 * px
    f3 = (
        f'<geom {_VIS} type="box" pos="0.004 {hand.A1 - 0.004} 0" size="0.006 0.012 0.012" '
        f'material="bh_metal"/>'
        f'<geom {_VIS} type="cylinder" pos="{hand.KNUCKLE_X} {hand.A1} 0" size="0.0125 0.0115" '
        f'material="bh_metal"/>'
    )
    wrist = (
        f'<geom {_VIS} type="cylinder" pos="{back - 0.005} 0 0" {cyl} size="0.042 0.005" '
        f'material="bh_dark"/>'
        f'<geom {_VIS} type="cylinder" pos="{back - 0.045} 0 0" {cyl} size="0.03 0.035" '
        f'material="bh_metal"/>'
    )
    return housing + pad + f3 + wrist


def _visual_defaults_xml() -> str:
    # rgba at MuJoCo's default value: the material's colour is drawn
    return (
        f'<default class="bh_visual"><geom contype="0" conaffinity="0" group="{VISUAL_GROUP}" '
        'mass="0" rgba="0.5 0.5 0.5 1"/></default>'
    )


def _visual_assets_xml() -> str:
    return (
        '<texture name="sky" type="skybox" builtin="gradient" rgb1="0.86 0.89 0.93" '
        'rgb2="0.55 0.6 0.68" width="256" height="256"/>'
        '<texture name="ground_tex" type="2d" builtin="checker" rgb1="0.66 0.66 0.64" '
        'rgb2="0.56 0.56 0.55" width="512" height="512" mark="edge" markrgb="0.5 0.5 0.5"/>'
        '<material name="ground_mat" texture="ground_tex" texrepeat="60 60" reflectance="0.05"/>'
        '<material name="bh_metal" rgba="0.6 0.62 0.66 1" specular="0.5" shininess="0.6"/>'
        '<material name="bh_dark" rgba="0.17 0.17 0.19 1" specular="0.4" shininess="0.5"/>'
        '<material name="bh_pad" rgba="0.05 0.05 0.05 1" specular="0.05" shininess="0.1"/>'
    )


def _link_xml(link: hand.Link, mass: float, children: str, visual: bool = False) -> str:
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
    vis = _link_visual_xml(seg) if visual else ""
    return (
        f'<body name="{link.name}" pos="{_fmt(link.pos)}" quat="{_fmt(link.quat)}" gravcomp="1">'
        f"{joint}{geoms}{vis}{children}</body>"
    )


def _finger_tree(parent: str, visual: bool = False) -> str:
    out = ""
    for link in hand.LINKS:
        if link.parent == parent:
            seg = link.name.split("_")[1]
            sub = _finger_tree(link.name, visual)
            out += _link_xml(link, hand.LINK_MASS[seg], sub, visual)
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


def hand_xml(visual: bool | None = None) -> str:
    """The wrist, palm and finger bodies; with `visual` (default `VISUAL`) the BH8-like visual
    geoms too (after each body's collision geoms, so those keep their order)."""
    visual = VISUAL if visual is None else visual
    px, py, pz = hand.PALM_HALF
    n_fingers = sum(hand.LINK_MASS[link.name.split("_")[1]] for link in hand.LINKS)
    palm_mass = hand.HAND_MASS - n_fingers
    tree = _inject_sites(_finger_tree("palm", visual))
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
        {_palm_visual_xml() if visual else ""}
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
        motors.append((f, f'tendon="{f}_flex"', hand.FINGER_KP, hand.FINGER_KV, (0.0, tmax)))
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
    spec: ObjectSpec,
    prefix: str = "o0",
    pad_geoms: int = 0,
    pad_meshes: tuple[int, ...] = (),
    visual: bool | None = None,
) -> str:
    """The hand, the ground and one object (body OBJECT_BODY, geoms named prefix_*); the pads
    (`_pad_xml`) give models of different objects one MjData layout. `visual` (default
    `VISUAL`): the hand's visual geoms, the lights' shadows and the ground's texture."""
    from grasp_sim_node import objects as objmod

    visual = VISUAL if visual is None else visual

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
    # the hand's and the ground's colours are the catalogue's (objects keeps them off objects)
    hand_rgba, gr = _fmt((*objmod.HAND_GREY, 1.0)), _fmt((*objmod.GROUND_GREY, 1.0))
    dt = _fmt(contract.PHYSICS_DT)
    if visual:  # the ground keeps its rgba (the clouds' colour); the texture is drawn under it
        look = (
            '<visual><global offwidth="1280" offheight="960"/><quality shadowsize="4096"/>'
            '<headlight ambient="0.25 0.25 0.25" diffuse="0.3 0.3 0.3" specular="0.1 0.1 0.1"/>'
            "</visual>"
        )
        lights = (
            '<light name="top" pos="0.3 0 2.5" dir="0 0 -1" directional="true" '
            'castshadow="false" diffuse="0.35 0.35 0.35"/>'
            '<light name="key" pos="1.2 -1.0 1.8" dir="-0.55 0.45 -0.7" castshadow="true" '
            'diffuse="0.65 0.65 0.62" specular="0.3 0.3 0.3"/>'
        )
        ground_mat, defaults, vis_assets = (
            ' material="ground_mat"',
            _visual_defaults_xml(),
            _visual_assets_xml(),
        )
    else:
        look = '<visual><global offwidth="640" offheight="480"/><quality shadowsize="0"/></visual>'
        lights = (
            '<light name="top" pos="0.3 0 2.5" dir="0 0 -1" directional="true" castshadow="false"/>'
        )
        ground_mat = defaults = vis_assets = ""
    return f"""<mujoco model="bh8_planar_grasp">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{dt}" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <size memory="20M"/>
  {look}
  <default>
    <geom friction="{FRICTION}" condim="3" rgba="{hand_rgba}"/>
    {defaults}
  </default>
  <asset>{assets}{pad_assets}{vis_assets}</asset>
  <worldbody>
    {lights}
    <geom name="ground" type="plane" size="4 4 0.1" rgba="{gr}"{ground_mat}/>
    {hand_xml(visual)}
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
