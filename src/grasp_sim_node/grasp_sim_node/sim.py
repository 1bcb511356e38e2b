"""The ROS-free simulator: E copies of the scene stepped together by `mujoco.batch`.

One class serves the vectorised learning environment (E many) and the ROS node and evaluation
(E = 1): the same code path, so the same seed gives the same numbers in both. All arrays are
(E, ...) numpy arrays; units are SI, frames REP 103 (see grasp_msgs_py.hand).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from grasp_msgs_py import contract, hand
from grasp_msgs_py.hand import quat_to_mat, yaw_quat
from grasp_sim_node import scene
from grasp_sim_node.cameras import DEFAULT_CAMERAS, CameraRig, CameraSpec, row_slots
from grasp_sim_node.object_rays import ObjectRays
from grasp_sim_node.object_spec import ObjectSpec

RAY_GROUPS = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # MuJoCo casts ground/hand (group 0)
GRAVITY = 9.81
SKY = np.array([0.0, 0.0, 1.0])  # direction of the padding rays of an ROI cast (never used)
OCCLUSION_GROUPS = 4  # MuJoCo occlusion calls per ROI cast (envs grouped by ray count)
SENSORS_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


@dataclass
class SimConfig:
    n_substeps: int = contract.N_SUBSTEPS  # PD substeps (PHYSICS_DT) per control step
    nthread: int = 2  # threads of mujoco.batch (physics and rays)
    cameras: tuple[CameraSpec, ...] = DEFAULT_CAMERAS
    drive_gain: float = 20.0  # 1/s, carried-object speed servo (force = m * gain * error)
    drive_force_factor: float = 1.5  # force limit of the carried drive, in units of mu m g


@dataclass
class Clouds:
    """Ray-cast points of all cameras, padded to a common count M per environment.

    Points are camera by camera in pixel order. An ROI cast packs its hits (mask) to the front
    of each row, the padding after them with camera and pixel -1; a full-frame cast keeps every
    pixel. Where mask is False, xyz is 0, geom -1 and depth NaN.
    """

    xyz: np.ndarray  # (E, M, 3) world frame
    rgb: np.ndarray  # (E, M, 3) uint8, the hit geom's colour
    mask: np.ndarray  # (E, M) bool, a real hit
    geom: np.ndarray  # (E, M) int, hit geom id (-1 none): ground truth for checking segmentation
    camera: np.ndarray  # (E, M) int, which camera
    pixel: np.ndarray  # (E, M) int, row-major pixel index in that camera
    depth: np.ndarray  # (E, M) depth along the optical axis

    def optical(self, rig: CameraRig, cam: int) -> tuple[np.ndarray, np.ndarray]:
        """Camera `cam`'s points in its optical frame (E, M, 3) and which rows are its hits."""
        sel = self.mask & (self.camera == cam)
        xyz = (self.xyz - rig.origin[cam]) @ rig.rot[cam]
        return np.where(sel[..., None], xyz, 0.0), sel


@dataclass
class ContactState:
    geom_counts: np.ndarray  # (E, n_hand_geoms) contacts of each hand geom with the active object
    inner_parts: np.ndarray  # (E, 4) bool: inner-surface contact of f1, f2, f3, palm
    outer: np.ndarray  # (E,) bool: any outer-surface (back of a finger, knuckle, palm back)
    links: np.ndarray  # (E,) int: number of hand links touching the object
    fingers: np.ndarray  # (E, 3) bool: any contact of each finger with the object
    self_collision: np.ndarray  # (E,) bool
    ground: np.ndarray  # (E,) bool: hand touches the ground


@dataclass
class Disturbances:
    force: np.ndarray  # (E, 3) timed external force on the object's centre of mass
    remaining: np.ndarray  # (E,) substeps left for it
    shake: np.ndarray  # (E, 3) the shake test's force
    drive_vel: np.ndarray  # (E, 2) carried object's planar velocity
    drive_on: np.ndarray  # (E,) bool


class GraspSim:
    """The hand, the objects (one active per environment), the cameras and disturbances."""

    def __init__(self, objects: list[ObjectSpec], n_envs: int = 1, config: SimConfig | None = None):
        self.cfg = config or SimConfig()
        self.objects = list(objects)
        self.n_envs = n_envs
        # one model per object, one MjData layout: each simulation runs on its object's model
        self.models = scene.build_models(self.objects)
        self.model = self.models[0]  # the layout (joints, hand geoms, sensors) of all of them
        self.batch = mujoco.batch.Batch(
            self.model, nsim=n_envs, nthread=min(self.cfg.nthread, n_envs)
        )
        self.rig = CameraRig(self.cfg.cameras)
        m = self.model
        self.dt = m.opt.timestep
        self.control_dt = self.dt * self.cfg.n_substeps

        jq = lambda n: m.jnt_qposadr[m.joint(n).id]  # noqa: E731
        self.wrist_qadr = np.array([jq(n) for n in hand.WRIST_JOINTS])
        self.finger_qadr = np.array([jq(n) for n in hand.FINGER_JOINTS])
        self.finger_dadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in hand.FINGER_JOINTS])
        self.wrist_dadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in hand.WRIST_JOINTS])
        n_obj = len(objects)
        # every object is the body OBJECT_BODY of its model (per-object arrays kept for callers)
        body = m.body(scene.OBJECT_BODY).id
        self.obj_body = np.full(n_obj, body)
        self.obj_qadr = np.full(n_obj, m.jnt_qposadr[m.body_jntadr[body]])
        self.obj_dadr = np.full(n_obj, m.jnt_dofadr[m.body_jntadr[body]])
        self.obj_mass = np.array([o.mass for o in objects])
        self.act_wrist = np.array([m.actuator(n).id for n in hand.WRIST_MOTORS])
        self.act_finger = np.array([m.actuator(n).id for n in hand.FINGER_MOTORS])
        self.wrist_actadr = m.actuator_actadr[self.act_wrist]
        self.finger_actadr = m.actuator_actadr[self.act_finger]
        # the hand's setpoint speed limits, and each model's copy of them (the actuators'
        # ctrlrange), kept to scale from (`set_finger_speed_scale`)
        self.finger_rate = np.array([scene.finger_rate(i) for i in range(len(self.act_finger))])
        self._hand_rate = self.finger_rate.copy()
        self._hand_ctrlrange = [mm.actuator_ctrlrange[self.act_finger].copy() for mm in self.models]
        self.finger_speed_scale = 1.0
        # the finger motors' targets (E, 4: spread, tendons) and the substeps left of the
        # control period in which the last command moves their setpoints there
        self.finger_target = np.zeros((n_envs, len(self.act_finger)))
        self._period_left = np.zeros(n_envs, np.int64)
        self.home_qpos = m.qpos0.copy()

        names = [m.sensor(i).name for i in range(m.nsensor)]
        ng = len(scene.HAND_GEOMS)
        self.sens_obj = np.tile(
            [names.index(f"c_{g.name}") for g in scene.HAND_GEOMS], (n_obj, 1)
        )  # (n_obj, n_hand_geoms): one object body
        self.sens_self = np.array([i for i, n in enumerate(names) if n.startswith("self_")])
        self.sens_ground = names.index("ground_hand")
        self.geom_inner = np.array([g.inner for g in scene.HAND_GEOMS])
        parts = hand.GRASP_PARTS
        self.geom_part = np.array([parts.index(g.part) for g in scene.HAND_GEOMS])
        links = scene.HAND_LINK_BODIES
        self.geom_link = np.array([links.index(g.link) for g in scene.HAND_GEOMS])
        assert self.sens_obj.shape == (len(objects), ng)
        # each object's visual geom (group 1) in its model: what the cameras see, cast by Embree
        self.obj_vis_geom = np.array(
            [mm.geom(f"{scene.object_prefix(i)}_vis").id for i, mm in enumerate(self.models)]
        )
        self.object_rays = ObjectRays(
            list(zip(self.models, self.obj_vis_geom, strict=True)), nthreads=self.cfg.nthread
        )
        # hand and ground colours (the same geoms in every model); an object's hits get obj_rgb
        self.geom_rgb = np.clip(np.round(m.geom_rgba[:, :3] * 255), 0, 255).astype(np.uint8)
        self.obj_rgb = np.array([np.round(np.asarray(o.rgba[:3]) * 255) for o in objects], np.uint8)
        self._rgb_table = np.concatenate([self.geom_rgb, self.obj_rgb])  # geoms', then objects'
        self.obj_bound = (
            np.array([o.bound_lo for o in objects]),
            np.array([o.bound_hi for o in objects]),
        )

        b = self.batch
        self.qpos = b.bind("qpos")
        self.qvel = b.bind("qvel")
        self.ctrl = b.bind("ctrl")
        self.act = b.bind("act")
        self.xfrc = b.bind("xfrc_applied")
        self.time = b.bind("time")
        self.sensordata = b.bind("sensordata")
        self.actuator_force = b.bind("actuator_force")
        self.qfrc_actuator = b.bind("qfrc_actuator")
        self.active = np.zeros(n_envs, dtype=np.int64)
        self.use_models()
        self.vz = np.zeros(n_envs)
        self.dist = Disturbances(
            np.zeros((n_envs, 3)),
            np.zeros(n_envs, np.int64),
            np.zeros((n_envs, 3)),
            np.zeros((n_envs, 2)),
            np.zeros(n_envs, bool),
        )
        self.reset(
            np.arange(n_envs),
            obj_index=np.zeros(n_envs, int),
            obj_xy=np.tile([0.3, 0.0], (n_envs, 1)),
        )

    def use_models(self) -> None:
        """Run each simulation on its active object's model (after `active` changed)."""
        self.batch.set_models([self.models[a] for a in self.active])

    def _sensors(self, on: bool) -> None:
        """Contact counters on or off in every model (they are shared by the simulations)."""
        for mm in self.models:
            if on:
                mm.opt.disableflags &= ~SENSORS_OFF
            else:
                mm.opt.disableflags |= SENSORS_OFF
        self.use_models()  # Batch.set_models: set a model again after editing it

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        env_ids: np.ndarray,
        obj_index: np.ndarray,
        obj_xy: np.ndarray,
        obj_yaw: np.ndarray | None = None,
        obj_vel: np.ndarray | None = None,
        finger_q: np.ndarray | None = None,
        wrist: np.ndarray | None = None,
        carried_vel: np.ndarray | None = None,
        obj_z: np.ndarray | None = None,
        obj_quat: np.ndarray | None = None,
    ) -> None:
        """Put the hand at `wrist` (default: home, fingers open), object `obj_index` on the ground.

        obj_quat: (k, 4) w x y z orientations in place of obj_yaw's (a lying object, say);
        obj_z: (k,) the body origin's height (default 0: the upright object's base on the ground).
        obj_vel: (k, 2) initial planar velocity of the object (the paper's sliding object);
        carried_vel: (k, 2) a force-limited drive keeps this velocity until the first hand contact.
        """
        ids = np.asarray(env_ids, dtype=np.int64)
        k = len(ids)
        if k == 0:
            return
        self.active[ids] = np.asarray(obj_index, dtype=np.int64)
        self.use_models()
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        qpos = self.home_qpos[None].repeat(k, 0)
        qvel = np.zeros((k, self.model.nv))
        obj_index = np.asarray(obj_index, dtype=np.int64)
        yaw = np.zeros(k) if obj_yaw is None else np.asarray(obj_yaw, float)
        z = np.zeros(k) if obj_z is None else np.asarray(obj_z, float)
        quat = yaw_quat(yaw)
        if obj_quat is not None:
            quat = np.asarray(obj_quat, float).reshape(k, 4)
        for row, (oi, xy, zz) in enumerate(zip(obj_index, obj_xy, z, strict=True)):
            a = self.obj_qadr[oi]
            qpos[row, a : a + 3] = (xy[0], xy[1], zz)
            qpos[row, a + 3 : a + 7] = quat[row]
            if obj_vel is not None:
                qvel[row, self.obj_dadr[oi] : self.obj_dadr[oi] + 2] = obj_vel[row]
        fq = np.zeros((k, 8)) if finger_q is None else np.asarray(finger_q, float)
        wq = np.zeros((k, 4)) if wrist is None else np.asarray(wrist, float)
        qpos[:, self.finger_qadr] = fq
        qpos[:, self.wrist_qadr] = wq
        self.qpos[ids] = qpos
        self.qvel[ids] = qvel
        act = np.zeros((k, self.model.na))
        act[:, self.wrist_actadr] = wq
        act[:, self.finger_actadr] = self._finger_ctrl(fq)
        self.act[ids] = act
        self.ctrl[ids] = 0.0
        self.finger_target[ids] = act[:, self.finger_actadr]
        self._period_left[ids] = 0
        self.xfrc[ids] = 0.0
        self.vz[ids] = 0.0
        d = self.dist
        d.force[ids] = 0.0
        d.remaining[ids] = 0
        d.shake[ids] = 0.0
        d.drive_on[ids] = carried_vel is not None
        d.drive_vel[ids] = 0.0 if carried_vel is None else carried_vel
        self.batch.forward(ids)

    @staticmethod
    def _finger_ctrl(fq: np.ndarray) -> np.ndarray:
        """Motor setpoints that hold finger joints fq (k, 8) where they are."""
        i = hand.FINGER_JOINTS.index
        tendon = [fq[:, i(f"{f}_prox")] + fq[:, i(f"{f}_dist")] for f in hand.FINGERS]
        return np.stack([fq[:, i("f1_spread")], *tendon], axis=1)

    def set_finger_speed_scale(self, scale: float) -> None:
        """Finger setpoint speed limits at `scale` times the hand's (`hand.QDOT_MAX`) in every
        environment, from the next substep on. 1 is the BH8; a training curriculum may start
        with faster fingers and end at 1 (`EnvConfig.finger_speed_scale`)."""
        scale = float(scale)
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"finger speed scale must be positive, got {scale!r}")
        self.finger_speed_scale = scale
        self.finger_rate = self._hand_rate * scale
        for mm, base in zip(self.models, self._hand_ctrlrange, strict=True):
            mm.actuator_ctrlrange[self.act_finger] = base * scale

    # ------------------------------------------------------------------ commands
    def set_command(
        self, v_palm: np.ndarray, finger_targets: np.ndarray, env_ids: np.ndarray | None = None
    ) -> None:
        """Wrist velocities (k, 3) = vx, vy in the palm frame and yaw rate; finger targets (k, 4)
        of environments `env_ids` (default: all); the others keep their commands.

        Finger targets are the spread angle and the three proximal angles (rad), clipped to the
        joint ranges; a finger's motor drives its tendon to prox * (1 + COUPLING). The motors'
        setpoints move there over the next control period (`n_substeps`) in a straight line, no
        faster than the hand's joint speeds, and then stay at the target (`step`).
        """
        ids = np.arange(self.n_envs) if env_ids is None else np.asarray(env_ids, np.int64)
        v_palm = np.asarray(v_palm, float)
        finger_targets = np.asarray(finger_targets, float)
        yaw = self.qpos[ids, self.wrist_qadr[3]]
        c, s = np.cos(yaw), np.sin(yaw)
        vx = c * v_palm[:, 0] - s * v_palm[:, 1]
        vy = s * v_palm[:, 0] + c * v_palm[:, 1]
        ctrl = np.zeros((len(ids), self.model.nu))
        vmax, wmax = hand.WRIST_VMAX, hand.WRIST_WMAX
        ctrl[:, self.act_wrist] = np.stack(
            [
                np.clip(vx, -vmax, vmax),
                np.clip(vy, -vmax, vmax),
                self.vz[ids],
                np.clip(v_palm[:, 2], -wmax, wmax),
            ],
            axis=1,
        )
        spread = np.clip(finger_targets[:, 0], *hand.SPREAD_RANGE)
        prox = np.clip(finger_targets[:, 1:4], *hand.PROX_RANGE)
        self.finger_target[ids] = np.concatenate([spread[:, None], prox * (1 + hand.COUPLING)], 1)
        self._period_left[ids] = self.cfg.n_substeps
        ctrl[:, self.act_finger] = self._setpoint_speed(ids, self.cfg.n_substeps)
        self.ctrl[ids] = ctrl

    def _setpoint_speed(self, ids: np.ndarray, n: int | np.ndarray) -> np.ndarray:
        """Velocities (k, 4) that move the finger setpoints of `ids` to their targets in n
        substeps, clipped to the hand's joint speeds."""
        act = self.act[ids[:, None], self.finger_actadr[None]]
        n = np.maximum(np.asarray(n, float), 1.0).reshape(-1, 1)
        v = (self.finger_target[ids] - act) / (n * self.dt)
        return np.clip(v, -self.finger_rate, self.finger_rate)

    # ------------------------------------------------------------------ stepping
    def step(self, nstep: int | None = None, env_ids: np.ndarray | None = None) -> None:
        """Advance the environments (all by default) by nstep substeps (default: one control step).

        A timed force ends exactly on its substep: the call is split into chunks at those ends.
        """
        n = self.cfg.n_substeps if nstep is None else int(nstep)
        ids = np.arange(self.n_envs) if env_ids is None else np.asarray(env_ids, np.int64)
        d = self.dist
        if d.drive_on[ids].any():  # the carried drive lets go at the first hand contact
            touching = self.contacts().geom_counts.sum(1) > 0
            d.drive_on[ids] &= ~touching[ids]
        sel = None if env_ids is None else ids
        while n > 0:
            rem = d.remaining[ids]
            # the chunk also ends where a control period's setpoint motion ends
            rem = np.concatenate([rem[rem > 0], self._period_left[ids][self._period_left[ids] > 0]])
            chunk = int(min(n, rem.min())) if len(rem) else n
            self._update_setpoints(ids, chunk)
            self._apply_object_forces()
            # the contact counters are read only after the call's last substep and feed nothing
            # back into the dynamics: the substeps before it skip them (same trajectory)
            quiet = chunk - 1 if chunk == n else chunk
            if quiet:
                self._sensors(False)
                try:
                    self.batch.step(ids=sel, nstep=quiet)
                finally:
                    self._sensors(True)
            if chunk > quiet:
                self.batch.step(ids=sel, nstep=1)
            d.remaining[ids] = np.maximum(d.remaining[ids] - chunk, 0)
            self._period_left[ids] = np.maximum(self._period_left[ids] - chunk, 0)
            d.force[ids[d.remaining[ids] == 0]] = 0.0
            n -= chunk

    def _update_setpoints(self, ids: np.ndarray, chunk: int) -> None:
        """Past its control period a command's setpoints go on to the target within the next
        `chunk` substeps (at most the joint speed), then stay there: the velocity set by
        `set_command` holds only inside the period."""
        done = ids[self._period_left[ids] == 0]
        if len(done):
            self.ctrl[done[:, None], self.act_finger[None]] = self._setpoint_speed(done, chunk)

    def _apply_object_forces(self) -> None:
        """xfrc_applied of each active object: carried drive + timed force + shake force.

        The drive acts like a conveyor belt, at ground level under the centre of mass (a force
        at the centre of mass plus the matching torque), so it does not tip the object over.
        """
        e = np.arange(self.n_envs)
        body = self.obj_body[self.active]
        self.xfrc[:] = 0.0
        f = self.dist.force + self.dist.shake
        torque = np.zeros((self.n_envs, 3))
        d = self.dist
        if d.drive_on.any():
            mass = self.obj_mass[self.active]
            v = self.object_vel()[:, :2]
            fmax = self.cfg.drive_force_factor * 0.8 * mass * GRAVITY
            speed = np.linalg.norm(d.drive_vel, axis=1, keepdims=True)
            ff = 0.8 * mass[:, None] * GRAVITY * d.drive_vel / np.maximum(speed, 1e-9)
            fd = ff + mass[:, None] * self.cfg.drive_gain * (d.drive_vel - v)
            norm = np.linalg.norm(fd, axis=1, keepdims=True)
            fd *= np.minimum(1.0, fmax[:, None] / np.maximum(norm, 1e-12))
            fd = np.where(d.drive_on[:, None], fd, 0.0)
            f = f.copy()
            f[:, :2] += fd
            com_z = self.object_com()[:, 2]
            lever = np.zeros((self.n_envs, 3))
            lever[:, 2] = -com_z  # from the centre of mass down to the ground
            torque = np.cross(lever, np.c_[fd, np.zeros(self.n_envs)])
        self.xfrc[e, body, :3] = f
        self.xfrc[e, body, 3:] = torque

    # ------------------------------------------------------------------ disturbances
    def push(self, env_ids: np.ndarray, dv: np.ndarray) -> None:
        """Velocity impulse (k, 3) added to the active object's centre-of-mass velocity."""
        ids = np.asarray(env_ids)
        adr = self.obj_dadr[self.active[ids]]
        for row, (e, a) in enumerate(zip(ids, adr, strict=True)):
            self.qvel[e, a : a + 3] += dv[row]

    def apply_force(self, env_ids: np.ndarray, force: np.ndarray, duration: float) -> None:
        """External force (k, 3) N on the object's centre of mass for `duration` seconds."""
        ids = np.asarray(env_ids)
        self.dist.force[ids] = force
        self.dist.remaining[ids] = max(1, int(round(duration / self.dt)))

    def teleport(
        self, env_ids: np.ndarray, pos: np.ndarray, quat: np.ndarray | None = None
    ) -> None:
        """Move the active object to pos (k, 3) (and quat (k, 4) w x y z), at rest."""
        ids = np.asarray(env_ids)
        for row, e in enumerate(ids):
            a = self.obj_qadr[self.active[e]]
            self.qpos[e, a : a + 3] = pos[row]
            if quat is not None:
                self.qpos[e, a + 3 : a + 7] = quat[row] / np.linalg.norm(quat[row])
            dadr = self.obj_dadr[self.active[e]]
            self.qvel[e, dadr : dadr + 6] = 0.0
        self.batch.forward(ids)

    # ------------------------------------------------------------------ readouts
    def finger_q(self) -> np.ndarray:
        return self.qpos[:, self.finger_qadr].copy()

    def finger_qdot(self) -> np.ndarray:
        return self.qvel[:, self.finger_dadr].copy()

    def wrist_q(self) -> np.ndarray:
        return self.qpos[:, self.wrist_qadr].copy()

    def finger_tau(self) -> np.ndarray:
        """Torques the PD layer commands on the four finger motors (N m)."""
        return self.actuator_force[:, self.act_finger].copy()

    def joint_state(self, env: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """env's joint positions, velocities and efforts in `hand.ALL_JOINTS` order (m or rad,
        m/s or rad/s, N or N m); the efforts are the PD layer's generalised actuator forces
        (qfrc_actuator), so those of `hand.MOTOR_JOINTS` are the finger motor torques."""
        qadr = np.concatenate([self.wrist_qadr, self.finger_qadr])
        dadr = np.concatenate([self.wrist_dadr, self.finger_dadr])
        return (
            self.qpos[env, qadr].copy(),
            self.qvel[env, dadr].copy(),
            self.qfrc_actuator[env, dadr].copy(),
        )

    def finger_setpoints(self, env: int = 0) -> np.ndarray:
        """The finger motors' present setpoints as finger targets (4,: spread, three proximal
        angles; rad), the form set_command takes: holding them stops the fingers where their
        motors are now, and a finger pressing on the object keeps pressing (its setpoint is
        past its angle)."""
        act = np.asarray(self.act[env, self.finger_actadr], float)
        return np.concatenate([act[:1], act[1:] / (1.0 + hand.COUPLING)])

    def motor_qdot(self) -> np.ndarray:
        """Velocities of the four finger motors' joints (`hand.MOTOR_JOINTS`), rad/s."""
        cols = [hand.FINGER_JOINTS.index(n) for n in hand.MOTOR_JOINTS]
        return self.qvel[:, self.finger_dadr[cols]].copy()

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Active object's body position (E, 3) and quaternion (E, 4) w x y z."""
        adr = self.obj_qadr[self.active]
        cols = adr[:, None] + np.arange(7)
        q = np.take_along_axis(self.qpos, cols, axis=1)
        return q[:, :3].copy(), q[:, 3:].copy()

    def object_vel(self) -> np.ndarray:
        """Active object's linear (world) and angular velocity (E, 6)."""
        adr = self.obj_dadr[self.active]
        return np.take_along_axis(self.qvel, adr[:, None] + np.arange(6), axis=1)

    def object_com(self) -> np.ndarray:
        pos, quat = self.object_pose()
        com = np.array([self.objects[i].com for i in self.active])
        return pos + _rotate(quat, com)

    def palm_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return hand.palm_pose_world(self.wrist_q())

    def object_vertices_world(self, env: int) -> np.ndarray:
        pos, quat = self.object_pose()
        v = self.objects[self.active[env]].visual_vertices
        return pos[env] + _rotate(np.broadcast_to(quat[env], (len(v), 4)), v)

    def contacts(self) -> ContactState:
        """Contact flags of the last substep, from MuJoCo contact sensors."""
        e = np.arange(self.n_envs)
        cols = self.sens_obj[self.active]  # (E, n_hand_geoms)
        counts = self.sensordata[e[:, None], cols]
        touch = counts > 0
        inner_parts = np.zeros((self.n_envs, len(hand.GRASP_PARTS)), bool)
        for p in range(len(hand.GRASP_PARTS)):
            sel = self.geom_inner & (self.geom_part == p)
            inner_parts[:, p] = touch[:, sel].any(1)
        fingers = np.stack([touch[:, self.geom_part == p].any(1) for p in range(3)], axis=1)
        links = np.zeros((self.n_envs, len(scene.HAND_LINK_BODIES)), bool)
        for li in range(links.shape[1]):
            links[:, li] = touch[:, self.geom_link == li].any(1)
        return ContactState(
            geom_counts=counts,
            inner_parts=inner_parts,
            outer=touch[:, ~self.geom_inner].any(1),
            links=links.sum(1),
            fingers=fingers,
            self_collision=(self.sensordata[:, self.sens_self] > 0).any(1),
            ground=self.sensordata[:, self.sens_ground] > 0,
        )

    # ------------------------------------------------------------------ cameras
    def cast(self, roi: bool = True, env_ids: np.ndarray | None = None) -> Clouds:
        """Cast both cameras in the environments (all by default; rows follow env_ids).

        Every ray meets the active object's mesh (`ObjectRays`) and, in MuJoCo, the hand and
        the ground; the nearer hit wins. With roi, only the pixels inside the projection of
        the object's bounding box are cast, MuJoCo casts only the rays that hit the object (to
        find what hides it) and only hits are returned: the object's points are exactly those
        of the full frame. Without roi, every pixel of every camera is returned, in order.
        """
        ids = np.arange(self.n_envs) if env_ids is None else np.asarray(env_ids, np.int64)
        k = len(ids)
        pos, quat = self.object_pose()
        pos, rot = pos[ids], quat_to_mat(quat[ids])
        rig = self.rig
        if not roi:
            cams = list(range(len(rig.cameras)))
            dist, geom, cam, pix = self._cast_full(ids, cams, pos, rot, env_ids is None)
            camera, pixel = np.broadcast_to(cam, dist.shape), np.broadcast_to(pix, dist.shape)
            mask = geom >= 0
            org = rig.origins[cam]
            vec = rig.dirs_all[rig.first_ray[cam] + pix]
            depth = np.where(mask, dist, np.nan)
            geom = np.where(mask, geom, -1)
            xyz = org + vec * depth[..., None]
            xyz[~mask] = 0.0
            act = self.active[ids]
            on_obj = geom == self.obj_vis_geom[act][:, None]  # MuJoCo's own hits are group 0
            rgb = np.where(
                on_obj[..., None], self.obj_rgb[act][:, None], self.geom_rgb[np.maximum(geom, 0)]
            )
            rgb[~mask] = 0
        else:
            act = self.active[ids]
            lo, hi = self.obj_bound[0][act], self.obj_bound[1][act]
            parts = [rig.roi_rays(c, pos, rot, lo, hi) for c in range(len(rig.cameras))]
            row = np.concatenate([p[0] for p in parts])
            cam = np.concatenate([np.full(len(p[0]), c) for c, p in enumerate(parts)])
            pix = np.concatenate([p[1] for p in parts])
            order = np.argsort(row, kind="stable")  # env by env, then camera, then pixel
            row, cam, pix = row[order], cam[order], pix[order]
            ray = rig.first_ray[cam] + pix
            obj = act[row]
            t = self._object_hits(pos, rot, row, cam, ray, obj)
            on = np.flatnonzero(np.isfinite(t))
            row, cam, pix, t, obj, ray = row[on], cam[on], pix[on], t[on], obj[on], ray[on]
            vec = rig.dirs_all[ray]
            # the hand and the ground on those rays: hidden where MuJoCo hits first
            slot, n = row_slots(row, k)
            d_occ, g_occ = self._occluders(ids, row, slot, cam, vec)
            hidden = (g_occ >= 0) & (d_occ <= t)  # ties go to MuJoCo, as in _cast_full
            dist = np.where(hidden, d_occ, t)
            hit_geom = np.where(hidden, g_occ, self.obj_vis_geom[obj])
            # the returned layout: each env's hits packed to the front of its row
            flat = row * n + slot
            mask = np.zeros(k * n, bool)
            mask[flat] = True
            camera = np.full(k * n, -1)
            camera[flat] = cam
            pixel = np.full(k * n, -1)
            pixel[flat] = pix
            depth = np.full(k * n, np.nan)
            depth[flat] = dist
            geom = np.full(k * n, -1)
            geom[flat] = hit_geom
            xyz = np.zeros((k * n, 3))
            hit = vec * dist[:, None]
            hit += rig.origins[cam]
            xyz[flat] = hit
            rgb = np.zeros((k * n, 3), np.uint8)  # hand/ground geoms' colours, then objects'
            rgb[flat] = self._rgb_table[np.where(hidden, g_occ, len(self.geom_rgb) + obj)]
            mask, camera, pixel, depth, geom = (
                a.reshape(k, n) for a in (mask, camera, pixel, depth, geom)
            )
            xyz, rgb = xyz.reshape(k, n, 3), rgb.reshape(k, n, 3)
        return Clouds(
            xyz=xyz, rgb=rgb, mask=mask, geom=geom, camera=camera, pixel=pixel, depth=depth
        )

    def _occluders(
        self,
        ids: np.ndarray,
        row: np.ndarray,
        slot: np.ndarray,
        cam: np.ndarray,
        vec: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's first hit (distance, geom; -1, -1 for none) of the hand and the ground on
        each ray: camera cam[i] along vec[i] in env ids[row[i]], rays packed per env (slot).

        `Batch.ray` takes a padded (envs, rays) block and a padding ray costs about half a
        real one, so envs go in OCCLUSION_GROUPS calls of similar ray counts (the same hits).
        """
        count = np.bincount(row, minlength=len(ids))
        d_occ, g_occ = np.empty(len(row)), np.empty(len(row), np.int64)
        local_of = np.zeros(len(ids), np.int64)
        by_count = np.argsort(count, kind="stable")
        for group in np.array_split(by_count, min(OCCLUSION_GROUPS, len(ids))):
            group = np.sort(group)  # Batch.ray wants its ids sorted
            width = int(count[group].max())
            if width == 0:
                continue
            local_of[group] = np.arange(len(group))
            member = np.zeros(len(ids), bool)
            member[group] = True
            sel = np.flatnonzero(member[row])
            flat = local_of[row[sel]] * width + slot[sel]
            shape = (len(group), width, 3)
            org = np.zeros(shape)
            org.reshape(-1, 3)[flat] = self.rig.origins[cam[sel]]
            v = np.broadcast_to(SKY, shape).copy()
            v.reshape(-1, 3)[flat] = vec[sel]
            dist, geom = self.batch.ray(org, v, geomgroup=RAY_GROUPS, ids=ids[group])
            d_occ[sel] = dist.reshape(-1)[flat]
            g_occ[sel] = geom.reshape(-1)[flat]
        return d_occ, g_occ

    def _cast_full(
        self,
        ids: np.ndarray,
        cams: list[int],
        obj_pos: np.ndarray,
        obj_rot: np.ndarray,
        all_envs: bool,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every pixel of cameras `cams` in envs ids: dist (depth), geom (k, n), -1 and -1 for a
        miss, and each column's camera and pixel (n,)."""
        rig = self.rig
        cam = np.concatenate([np.full(len(rig.dirs_world[c]), c) for c in cams])
        pix = np.concatenate([np.arange(len(rig.dirs_world[c])) for c in cams])
        ray = rig.first_ray[cam] + pix
        dist, geom = self.batch.ray(
            rig.origins[cam], rig.dirs_all[ray], geomgroup=RAY_GROUPS, ids=None if all_envs else ids
        )
        k, n = dist.shape
        row = np.repeat(np.arange(k), n)
        obj = self.active[ids[row]]
        t = self._object_hits(obj_pos, obj_rot, row, np.tile(cam, k), np.tile(ray, k), obj)
        t = t.reshape(k, n)
        nearer = np.isfinite(t) & ((geom < 0) | (t < dist))
        dist = np.where(nearer, t, dist)
        geom = np.where(nearer, self.obj_vis_geom[self.active[ids]][:, None], geom)
        return dist, geom, cam, pix

    def _object_hits(
        self,
        pos: np.ndarray,
        rot: np.ndarray,
        row: np.ndarray,
        cam: np.ndarray,
        ray: np.ndarray,
        obj: np.ndarray,
    ) -> np.ndarray:
        """Depth of each ray's hit on its env's object (inf: none), one path for every cast.

        Ray i is row `ray[i]` of the rig's table, from camera cam[i], in env row[i] of the
        poses pos (k, 3), rot (k, 3, 3); rays come env by env (row sorted, as both casts make
        them), so each env's rotation is repeated rather than gathered per ray. Each ray goes
        into the object's body frame (x_body = (x - p) @ R) in float32, the precision Embree
        casts in.
        """
        rig = self.rig
        o_body = ((rig.origins[None] - pos[:, None]) @ rot).astype(np.float32)  # (k, C, 3)
        assert (row[1:] >= row[:-1]).all(), "rays must come env by env"
        r = np.repeat(rot.astype(np.float32), np.bincount(row, minlength=len(rot)), axis=0)
        d_body = np.einsum("ni,nij->nj", rig.dirs_all32[ray], r)  # v @ R, row by row
        return self.object_rays.cast(obj, o_body[row, cam], d_body)

    def depth_image(self, env: int, cam: int) -> np.ndarray:
        """Full-frame depth image (H, W) float32 in metres, NaN where nothing is hit."""
        spec = self.rig.cameras[cam]
        pos, quat = self.object_pose()
        ids = np.array([env])
        dist, geom, _, _ = self._cast_full(ids, [cam], pos[ids], quat_to_mat(quat[ids]), False)
        depth = np.where(geom[0] >= 0, dist[0], np.nan).astype(np.float32)
        return depth.reshape(spec.height, spec.width)

    def get_data(self, env: int = 0) -> mujoco.MjData:
        """A full MjData of one environment (for rendering or debugging)."""
        return self.batch.get_data(env)


def body_z(quat: np.ndarray) -> np.ndarray:
    """The body z axes (..., 3) in the world of unit quaternions (..., 4) w x y z: an upright
    object's is vertical."""
    return quat_to_mat(quat)[..., :, 2]


def tilt(z: np.ndarray, z0: np.ndarray) -> np.ndarray:
    """Angle (rad, ...) between unit axes z and z0 (..., 3): how far a body tipped."""
    return np.arccos(np.clip((z * z0).sum(-1), -1.0, 1.0))


def _rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions (..., 4) w x y z."""
    w = quat[..., :1]
    u = quat[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
