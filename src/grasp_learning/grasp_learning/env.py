"""The learning environment: E simulations stepped together, perceived and rewarded in batch.

`GraspVecEnv` is the vectorised form (auto-reset, numpy batches, `mujoco.batch` on both cores);
`GraspEnv` is the Gymnasium single-environment form (the same class with E = 1). Each
environment draws its episodes from its own random stream seeded by (seed, env index), so a
single env with `env_index=i` repeats exactly what environment i of a vector env does.

One step: filter the action -> PD targets -> 20 substeps of MuJoCo -> ray-cast both cameras ->
perception (Eq. 7 noise, colour segmentation, dense cloud, key points, d/V, 32 points) ->
reward terms from those same products -> termination (self-collision, hand on the ground).
With `privileged_state` each observation carries, after S, the simulator's state for an
asymmetric critic (`grasp_learning.privileged`).
With `lift_seconds` > 0 a training episode ends with a lift phase: the wrist rises as in the
lift test, and the `carried` term checks the object comes along. The policy keeps acting there,
or with `lift_frozen` its actions are ignored and the last interaction targets held, as in the
lift test itself.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from grasp_learning import privileged, reward, schedule
from grasp_learning.config import EnvConfig, default_config
from grasp_msgs_py import actions, hand
from grasp_msgs_py.services import (
    CARRIED,
    CLOSE_FINGERS,
    NORMAL,
    REACTIVE_DISTANCE,
    SHAKE_FORCE,
    SHAKE_PERIOD,
    SHALLOW_GRASP,
    SLIDE,
    STATIC,
)
from grasp_perception_node.noise import add_noise
from grasp_perception_node.observation import Perception, PerceptionResult
from grasp_perception_node.segmentation import rgb8
from grasp_policy_node.action_filter import ActionFilter
from grasp_sim_node import episode, lift
from grasp_sim_node import objects as objmod
from grasp_sim_node.grasp_state import relative_speed, secured_contacts
from grasp_sim_node.object_spec import ObjectSpec
from grasp_sim_node.placement import sample_placement
from grasp_sim_node.reactive import hand_object_distance, push_vector
from grasp_sim_node.sim import GraspSim, SimConfig, body_z, tilt


def shake_steps(control_dt: float) -> int:
    """Control steps between the training shake's redraws: SHAKE_PERIOD rounded to the control
    period (8 steps, 0.32 s, at 25 Hz; the shake test redraws every 0.3 s)."""
    return max(1, round(SHAKE_PERIOD / control_dt))


@dataclass
class EpisodeStart:
    """How an episode began (for logs, the trial runner and tests)."""

    obj: int
    kind: str  # one of services.INITIAL_STATES
    motion: str  # one of services.MOTIONS
    shake: bool = False  # its lift phase shakes the object (cfg.p_shake)


class GraspVecEnv:
    """E grasping environments with auto-reset (SB3-style `step` returning batched arrays)."""

    render_mode: str | None = None  # headless

    def __init__(
        self,
        n_envs: int = 8,
        config: EnvConfig | None = None,
        seed: int = 0,
        objects: list[ObjectSpec] | None = None,
        env_index_offset: int = 0,
    ):
        self.cfg = config or default_config()
        self.n_envs = n_envs
        # objects given (the trial runner's one object) replace the config's and its extras
        names = self.cfg.objects + self.cfg.extra_objects
        self.specs = objects if objects is not None else [objmod.load_object(n) for n in names]
        self.n_main = len(objects) if objects is not None else len(self.cfg.objects)
        self.sim = GraspSim(
            self.specs, n_envs, SimConfig(n_substeps=self.cfg.n_substeps, nthread=self.cfg.nthread)
        )
        if self.cfg.finger_speed_scale != 1.0:
            self.sim.set_finger_speed_scale(self.cfg.finger_speed_scale)
        self.obj_rgb = np.array([rgb8(s.rgba) for s in self.specs])
        self.obj_half = privileged.half_sizes(self.specs)
        self.obj_mass = np.array([s.mass for s in self.specs])
        self.perception = Perception(n_envs, self.obj_rgb[np.zeros(n_envs, int)])
        self.filter = ActionFilter(n_envs, self.cfg.action_cutoff_hz)
        self.seed(seed, env_index_offset)
        size = privileged.observation_size(self.cfg.privileged_state)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (actions.ACTION_SIZE,), np.float32)
        self.steps = np.zeros(n_envs, np.int64)
        self.returns = np.zeros(n_envs)
        self.starts: list[EpisodeStart] = [EpisodeStart(0, NORMAL, STATIC)] * n_envs
        self.last: PerceptionResult | None = None
        self.obs = np.zeros((n_envs, size), np.float32)
        # wrist z and object centre-of-mass z when each env's lift phase began (nan: not begun)
        self.lift_ref = np.full((n_envs, 2), np.nan)
        # each env's finger targets of its last interaction step (held in a frozen lift phase)
        self.last_targets = np.zeros((n_envs, 4))
        # A fixed start may be requested for the next reset of an env (trial runner, tests).
        self._forced: dict[int, dict] = {}
        # each env's training push (cfg.p_push), world frame, until it fires (nan: none armed)
        self.push_armed = np.full((n_envs, 3), np.nan)
        # each env's episode shakes its object in the lift phase (cfg.p_shake)
        self.shaking = np.zeros(n_envs, bool)
        # each env's object body z axis (world) at its episode's start (the toppled term's tilt)
        self.start_z = np.tile([0.0, 0.0, 1.0], (n_envs, 1))
        # each env's secured-grasp contacts after its last step (the reward's and the infos')
        self.secured = np.zeros(n_envs, bool)
        # each env's hand reopens after a failure (a key start or a training push) until every
        # proximal joint is below episode.REOPENED_ANGLE (the reopen_outer term's phase)
        self.reopening = np.zeros(n_envs, bool)

    # ------------------------------------------------------------------ seeding / resets
    def seed(self, seed: int, env_index_offset: int = 0) -> None:
        self.rngs = [
            np.random.default_rng([int(seed), env_index_offset + i]) for i in range(self.n_envs)
        ]

    def set_env_values(self, values: dict[str, float]) -> None:
        """Scheduled config values (`grasp_learning.schedule`), used from the next step on, on
        this env's own copy of its config (the caller's stays as it was)."""
        if not getattr(self, "_own_cfg", False):
            self.cfg, self._own_cfg = copy.deepcopy(self.cfg), True
        schedule.apply_env_values(self.cfg, values)
        if self.cfg.finger_speed_scale != self.sim.finger_speed_scale:
            self.sim.set_finger_speed_scale(self.cfg.finger_speed_scale)

    def get_env_values(self, keys: list[str]) -> list[dict[str, float]]:
        """The values of `keys` this env steps with now (one dict, as ParallelVecEnv's list);
        the finger speed scale as the simulator applies it."""
        out = schedule.read_env_values(self.cfg, keys)
        if "finger_speed_scale" in out:
            out["finger_speed_scale"] = self.sim.finger_speed_scale
        return [out]

    def force_start(self, env: int, **start) -> None:
        """Fix the next reset of `env`: obj, kind, motion, placement (see `draw_start`)."""
        self._forced[env] = start

    def draw_start(self, env: int) -> tuple[EpisodeStart, episode.Start]:
        """The next episode's start of `env` (a forced one if set), drawn from its stream as
        its reset does: the object, the kind of start, the motion, then the start itself."""
        rng = self.rngs[env]
        forced = self._forced.pop(env, {})
        cfg = self.cfg
        n_extra = len(self.specs) - self.n_main
        # (the extras' share is drawn only when they are on: streams unchanged; the object is
        # drawn even where a forced one replaces it, as it always was)
        if n_extra and cfg.p_extra_objects > 0.0 and rng.uniform() < cfg.p_extra_objects:
            obj = self.n_main + int(rng.integers(n_extra))
        else:
            obj = int(rng.integers(self.n_main))
        obj = forced.get("obj", obj)
        u = rng.uniform()
        if u < cfg.p_close_fingers:
            kind = CLOSE_FINGERS
        elif u < cfg.p_close_fingers + cfg.p_shallow_grasp:
            kind = SHALLOW_GRASP
        else:
            kind = NORMAL
        kind = forced.get("kind", kind)
        u = rng.uniform()
        if u < cfg.p_slide:
            motion = SLIDE
        elif u < cfg.p_slide + cfg.p_carried:
            motion = CARRIED
        else:
            motion = STATIC
        motion = forced.get("motion", motion)
        place = forced.get("placement")
        if cfg.p_lying > 0.0 and kind == NORMAL and motion == STATIC and not forced:
            if rng.uniform() < cfg.p_lying:  # (drawn only when lying is on: streams unchanged)
                place = sample_placement(rng, self.specs[obj], motion, lying=True)
        start = episode.draw_start(rng, self.specs[obj], kind, motion, place)
        if cfg.p_push > 0.0 and kind == NORMAL and motion == STATIC and "kind" not in forced:
            if rng.uniform() < cfg.p_push:  # (drawn only when pushes are on: streams unchanged)
                start.push = push_vector(rng)
        shake = False
        if cfg.p_shake > 0.0 and "kind" not in forced:  # (drawn only when on: streams unchanged)
            shake = bool(rng.uniform() < cfg.p_shake)
        shake = bool(forced.get("shake", shake))
        return EpisodeStart(obj, kind, motion, shake), start

    def reset_envs(self, env_ids: np.ndarray) -> np.ndarray:
        """Start new episodes in env_ids; returns their first observations (k, SIZE)."""
        ids = np.asarray(env_ids, np.int64)
        for e in ids:
            self.starts[e], start = self.draw_start(int(e))
            self.filter.reset([e])
            # a key start's policy takes over from the pose the hand holds, not an open hand
            self.filter.lowpass.state[e] = episode.apply_start(
                self.sim, int(e), self.starts[e].obj, start, self.cfg.action
            )
            self.push_armed[e] = np.nan if start.push is None else start.push
            self.reopening[e] = start.key is not None
            self.shaking[e] = self.starts[e].shake
        self.perception.set_object_color(self.obj_rgb[[self.starts[e].obj for e in ids]], ids)
        q = self.sim.finger_q()[ids]
        tau = self.sim.finger_tau()[ids] / hand.TAU_MAX
        self.perception.reset(ids, q, tau)
        self.steps[ids] = 0
        self.returns[ids] = 0.0
        self.lift_ref[ids] = np.nan
        self.start_z[ids] = body_z(self.sim.object_pose()[1][ids])
        res = self._perceive(ids)
        self.obs[ids] = self._observation(res.obs, ids, self.sim.contacts())
        return self.obs[ids].copy()

    def reset(self) -> np.ndarray:
        return self.reset_envs(np.arange(self.n_envs))

    # ------------------------------------------------------------------ stepping
    def _perceive(self, ids: np.ndarray) -> PerceptionResult:
        sim = self.sim
        clouds = sim.cast(env_ids=ids)
        xyz = clouds.xyz
        if self.cfg.noise_sigma > 0:  # drawn for the real points only: batching changes nothing
            xyz = xyz.copy()
            for r, e in enumerate(ids):
                m = clouds.mask[r]
                xyz[r, m] = add_noise(xyz[r, m], self.cfg.noise_sigma, self.rngs[e])
        tau = sim.finger_tau()[ids] / hand.TAU_MAX
        res = self.perception.process(
            xyz,
            clouds.rgb,
            clouds.mask,
            sim.finger_q()[ids],
            sim.wrist_q()[ids],
            tau,
            env_ids=ids,
        )
        return res

    def advance(self, action: np.ndarray):
        """One policy step of every env without auto-reset.

        Returns obs (E, SIZE) float32, reward (E,), terminated (E,), truncated (E,), the reward
        terms by name and the contacts.
        """
        a = self.filter(np.asarray(action, dtype=float).reshape(self.n_envs, -1))
        v, f = actions.to_physical(a, self.cfg.action)
        sim = self.sim
        lifting = self.steps >= self.cfg.max_steps  # the interaction is over: lift phase
        shaken = np.zeros(self.n_envs, bool)
        if lifting.any():
            self._lift_command(lifting)
            shaken = self._training_shake(lifting)
            if self.cfg.lift_frozen:  # the lift test's command: rise only, targets held
                v[lifting] = 0.0
                f[lifting] = self.last_targets[lifting]
        self.last_targets[~lifting] = f[~lifting]
        sim.set_command(v, f)
        sim.step()
        self.steps += 1
        res = self._perceive(np.arange(self.n_envs))
        c = sim.contacts()
        self.secured = secured = secured_contacts(c.inner_parts)
        lost = shaken & (c.links < lift.MIN_LINKS)  # the lift test's rule: no grip, no shake
        self.shaking[lost] = False
        sim.dist.shake[lost] = 0.0
        object_vel = sim.object_vel()[:, :3]
        hand_rise = object_rise = None
        if lifting.any():
            object_vel[:, 2] -= np.where(lifting, sim.vz, 0.0)  # relative to the rising hand
            hand_rise = np.where(lifting, sim.wrist_q()[:, 2] - self.lift_ref[:, 0], np.nan)
            object_rise = np.where(lifting, sim.object_com()[:, 2] - self.lift_ref[:, 1], np.nan)
        terms = reward.reward_terms(
            reward.RewardInputs(
                d=res.d,
                v=res.v,
                normals=res.normals,
                keypoints=res.keypoints,
                dense=res.dense,
                dense_mask=res.dense_mask,
                tau=sim.finger_tau(),
                motor_qdot=sim.motor_qdot(),
                finger_contact=c.fingers,
                object_vel=object_vel,
                secured_contacts=secured,
                self_collision=c.self_collision,
                hand_rise=hand_rise,
                object_rise=object_rise,
                outer_contact=c.outer,
                reopening=self.reopening.copy(),
                relative_speed=relative_speed(sim),
                held=c.links >= lift.MIN_LINKS,
                settle_speed=self.cfg.settle_speed,
                tilt=tilt(body_z(sim.object_pose()[1]), self.start_z),
            )
        )
        rew = reward.total_reward(terms, self.cfg.reward_scales)
        self.reopening &= ~episode.reopened(sim.finger_q()[:, episode.PROX])
        self.returns += rew
        terminated = np.zeros(self.n_envs, bool)
        if self.cfg.terminate_on_self_collision:
            terminated |= c.self_collision
        if self.cfg.terminate_on_ground:
            terminated |= c.ground
        truncated = (self.steps >= self.cfg.max_steps + self.cfg.lift_steps) & ~terminated
        self.last, self.last_contacts = res, c
        self.obs = self._observation(res.obs, np.arange(self.n_envs), c)
        self._training_pushes(res, ~lifting)
        return self.obs.copy(), rew, terminated, truncated, terms, c

    def _observation(self, s: np.ndarray, ids: np.ndarray, c) -> np.ndarray:
        """The observations of envs `ids`: the state S (k, obs_layout.SIZE), then the privileged
        block if the config asks for it (contacts `c` of all envs)."""
        s = np.asarray(s).astype(np.float32)  # a copy: never a view of perception's arrays
        if not self.cfg.privileged_state:
            return s
        obj = np.array([self.starts[e].obj for e in range(self.n_envs)])
        p = privileged.privileged_state(
            self.sim,
            c,
            self.obj_half[obj],
            self.obj_mass[obj],
            self.steps,
            self.cfg.max_steps,
            [st.kind for st in self.starts],
        )
        return np.concatenate([s, p[ids]], axis=1)

    def _training_pushes(self, res: PerceptionResult, interacting: np.ndarray) -> None:
        """Fire each armed training push whose hand is within REACTIVE_DISTANCE of the object
        (true distance, checked only where the perceived one is near), as the trial runner's
        reactive push does after a step: the next step starts from the pushed object."""
        armed = np.isfinite(self.push_armed[:, 0]) & interacting
        if not armed.any():
            return
        near = armed & (np.asarray(res.d).min(axis=1) < 3 * REACTIVE_DISTANCE)
        cand = np.flatnonzero(near)
        if not len(cand):
            return
        for e in cand[hand_object_distance(self.sim, cand) < REACTIVE_DISTANCE]:
            self.sim.push([e], self.push_armed[e][None])
            self.push_armed[e] = np.nan
            self.reopening[e] = True  # the trial runner's failure event

    def _lift_command(self, lifting: np.ndarray) -> None:
        """The lift test's wrist motion for the envs in their lift phase: LIFT_SPEED until the
        wrist has risen LIFT_HEIGHT (by step count, exact to the substep), then hold."""
        sim = self.sim
        begin = lifting & np.isnan(self.lift_ref[:, 0])
        if begin.any():
            self.lift_ref[begin, 0] = sim.wrist_q()[begin, 2]
            self.lift_ref[begin, 1] = sim.object_com()[begin, 2]
        dt = sim.control_dt
        done = (self.steps[lifting] - self.cfg.max_steps) * lift.LIFT_SPEED * dt
        sim.vz[lifting] = np.clip((lift.LIFT_HEIGHT - done) / dt, 0.0, lift.LIFT_SPEED)

    def _training_shake(self, lifting: np.ndarray) -> np.ndarray:
        """The shake test's force on the objects of the shaking envs in their lift phase once
        the wrist has risen LIFT_HEIGHT: SHAKE_FORCE N at the centre of mass, its direction
        drawn uniformly on the sphere (from the env's stream) at the first step at the top and
        every `shake_steps` steps after, until `advance` finds the grip lost. The simulator's
        reset clears it. Returns the envs shaken this step."""
        dt = self.sim.control_dt
        top = int(np.ceil(lift.LIFT_HEIGHT / (lift.LIFT_SPEED * dt) - 1e-9))  # steps of rising
        held = self.steps - self.cfg.max_steps - top  # steps since the wrist reached the top
        on = lifting & self.shaking & (held >= 0)
        for e in np.flatnonzero(on & (held % shake_steps(dt) == 0)):
            self.sim.dist.shake[e] = SHAKE_FORCE * lift.random_unit(self.rngs[e], 1)[0]
        return on

    def step(self, action: np.ndarray):
        """Returns obs (E, SIZE) float32, reward (E,), terminated (E,), truncated (E,), infos.

        Finished envs are reset at once; their last observation is in
        infos[e]["terminal_observation"] and their episode summary in infos[e]["episode"].
        """
        obs, rew, terminated, truncated, terms, c = self.advance(action)
        infos: list[dict] = []
        for e in range(self.n_envs):
            info = {f"r/{k}": float(v[e]) for k, v in terms.items()}
            info["secured_contacts"] = bool(self.secured[e])
            infos.append(info)
        done = np.flatnonzero(terminated | truncated)
        for e in done:
            infos[e]["terminal_observation"] = obs[e].copy()
            infos[e]["episode"] = {
                "r": float(self.returns[e]),
                "l": int(self.steps[e]),
                "kind": self.starts[e].kind,
                "self_collision": bool(c.self_collision[e]),
            }
            infos[e]["TimeLimit.truncated"] = bool(truncated[e])
        if len(done):
            obs[done] = self.reset_envs(done)
        return obs, rew, terminated, truncated, infos


class GraspEnv(gym.Env):
    """Gymnasium single environment (the vector env with E = 1 and no auto-reset)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        config: EnvConfig | None = None,
        objects: list[ObjectSpec] | None = None,
        env_index: int = 0,
        seed: int = 0,
    ):
        self.vec = GraspVecEnv(1, config, seed, objects, env_index_offset=env_index)
        self.env_index = env_index
        self.observation_space = self.vec.observation_space
        self.action_space = self.vec.action_space

    @property
    def sim(self) -> GraspSim:
        return self.vec.sim

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.vec.seed(seed, self.env_index)
        if options:
            self.vec.force_start(0, **options)
        obs = self.vec.reset_envs(np.array([0]))[0]
        return obs, {"start": self.vec.starts[0].__dict__}

    def step(self, action):
        obs, rew, terminated, truncated, terms, _ = self.vec.advance(action)
        info = {f"r/{k}": float(x[0]) for k, x in terms.items()}
        return obs[0], float(rew[0]), bool(terminated[0]), bool(truncated[0]), info
