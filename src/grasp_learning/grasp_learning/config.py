"""The environment's configuration: timesteps, action scale, reward scales by name, resets.

As in MuJoCo Playground, one `default_config()` holds every number the environment uses; an
experiment file (configs/*.json) overrides a subset by name (`EnvConfig.from_dict`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from grasp_msgs_py import contract
from grasp_msgs_py.actions import ActionScale
from grasp_policy_node.action_filter import DEFAULT_CUTOFF_HZ

# The paper's Eq. 1 weights [2, 1, 1, 2, 0.3] by term name (Eq. 2-6).
PAPER_REWARD_SCALES = {
    "reach": 2.0,  # r1 = exp(-sum_i |p_i^o - p_i^h|)
    "align": 1.0,  # r2 = mean_i n_i . v_i
    "enclose": 1.0,  # r3 = N_in / N_obj inside the key points' convex hull
    "contact": 2.0,  # r4 = mean(tau / tau_max * exp(-(qdot / qdot_max)^2)), touching fingers
    "object_speed": 0.3,  # r5 = exp(-|v_obj|) - 1
}
SETTLE_SPEED = 0.05  # m/s, default speed scale of the settled term (EnvConfig.settle_speed)
# Terms beyond the paper's: named, switchable, off (0) in the paper configuration.
EXTRA_REWARD_SCALES = {
    "secured_contact": 0.0,  # 1 while inner contacts on >= 2 parts incl. finger 3 or palm
    "held_still": 0.0,  # secured contacts * exp(-object speed relative to the hand / 1 cm/s)
    "settled": 0.0,  # secured contacts * exp(-object speed / settle_speed): no dragging
    "self_collision": 0.0,  # -1 on the step that ends an episode by self-collision
    "approach": 0.0,  # exp(-mean_i d_i / 0.1 m): a reach signal that lasts from 30 cm away
    "carried": 0.0,  # in the training lift phase: exp(-lag / 1 cm) of the object behind the hand
    "outer_contact": 0.0,  # -1 while the back of a finger or of the palm touches the object
    "reopen_outer": 0.0,  # outer_contact, only while the hand reopens after a failure
    "toppled": 0.0,  # -1 while the object, not held, is tilted past TOPPLE_TILT from its start
}

# EnvConfig's probability fields (validated in [0, 1]; schedulable as env.<name>)
PROBABILITIES = (
    "p_close_fingers",
    "p_shallow_grasp",
    "p_slide",
    "p_carried",
    "p_push",
    "p_lying",
    "p_shake",
    "p_extra_objects",
)


@dataclass
class EnvConfig:
    episode_seconds: float = contract.EPISODE_S  # the paper's 8 s of interaction
    # A training lift phase after the interaction (0 = none, the paper's episodes): the wrist
    # rises as in the lift test (LIFT_SPEED up to LIFT_HEIGHT, then holds), so that a grasp that
    # only presses the object onto the ground is seen to fail.
    # The trial runner always runs episode_seconds of interaction, then the lift test itself.
    lift_seconds: float = 0.0
    # In the lift phase: False, the policy keeps acting (fingers and wrist); True, as in the
    # lift test, the finger targets keep their last interaction values, the wrist only rises and
    # the policy's actions are ignored, so the phase scores the grasp the interaction ended with.
    lift_frozen: bool = False
    n_substeps: int = contract.N_SUBSTEPS  # PD substeps (PHYSICS_DT each) per policy step
    # the fingers' speed limit as a multiple of the BH8's (hand.QDOT_MAX): 1 is the hand; a
    # schedule (env.finger_speed_scale) can start training faster and end at 1
    finger_speed_scale: float = 1.0
    action: ActionScale = field(default_factory=ActionScale)
    action_cutoff_hz: float = DEFAULT_CUTOFF_HZ  # low-pass of the actions (alpha 0.5 at 25 Hz)
    reward_scales: dict[str, float] = field(
        default_factory=lambda: {**PAPER_REWARD_SCALES, **EXTRA_REWARD_SCALES}
    )
    # m/s, the settled term's speed scale: a narrow one is flat at the speeds a dragging
    # policy moves at (exp(-6) at 0.3 m/s for 5 cm/s), a broader one leaves a gradient there
    settle_speed: float = SETTLE_SPEED
    objects: tuple[str, ...] = ("cube", "005_tomato_soup_can", "006_mustard_bottle", "013_apple")
    # More objects (stretched copies, say), loaded with `objects` but drawn only in the share
    # p_extra_objects of the episodes, uniformly among themselves; the rest draw from `objects`.
    # A schedule (env.p_extra_objects) can add the variety once grasping is learned (a run with
    # 32 more objects and a training shake from the start stalled: docs/design_notes.md).
    extra_objects: tuple[str, ...] = ()
    p_extra_objects: float = 0.0
    # Start kinds (probabilities; the rest are normal random starts): paper section III-F.
    p_close_fingers: float = 0.15
    p_shallow_grasp: float = 0.15
    # Motion of normal starts (probabilities; the rest are static).
    p_slide: float = 0.0
    p_carried: float = 0.0
    # Of the normal static starts: the share whose object gets the reactive task's push (the
    # trial runner's, services.REACTIVE_SPEED once the hand is within REACTIVE_DISTANCE), a
    # failure to recover from during training (beyond the paper; the trial runner ignores it)
    p_push: float = 0.0
    # Of the normal static starts: the share whose object lies on its side (a quarter turn about
    # a horizontal body axis of random direction, resting on the ground), as the reactive push
    # leaves tall objects (beyond the paper; the trial runner's starts stand upright)
    p_lying: float = 0.0
    # Of the training episodes (with a lift phase): the share whose lift phase shakes the object
    # once the wrist is at the top, as the shake test does (SHAKE_FORCE at the centre of mass,
    # direction redrawn on the sphere), so a grasp that would not survive that test loses the
    # carried term (beyond the paper; the trial runner's starts never shake)
    p_shake: float = 0.0
    # Append the privileged state (`grasp_learning.privileged`: true object pose and velocity,
    # contacts, the episode clock) to each observation for an asymmetric critic; the actor, the
    # exported policy and the trial runner see S alone (beyond the paper; off there)
    privileged_state: bool = False
    noise_sigma: float = 0.0  # Eq. 7 noise on the raw cloud (m); the paper trains noise-free
    terminate_on_self_collision: bool = True
    terminate_on_ground: bool = True  # the hand touching the ground ends the episode too
    nthread: int = 2  # mujoco.batch threads

    @property
    def control_dt(self) -> float:
        return contract.PHYSICS_DT * self.n_substeps

    @property
    def max_steps(self) -> int:
        """Steps of interaction (the trial runner's episode)."""
        return int(round(self.episode_seconds / self.control_dt))

    @property
    def lift_steps(self) -> int:
        """Steps of the training lift phase after the interaction (a training episode's tail)."""
        return int(round(self.lift_seconds / self.control_dt))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def validate(self) -> None:
        """Refuse values that would fail later (`n_substeps: 0` divides by zero in the timing)."""
        if not isinstance(self.n_substeps, int) or isinstance(self.n_substeps, bool):
            raise ValueError(f"n_substeps must be an integer, not {self.n_substeps!r}")
        if self.n_substeps < 1:
            raise ValueError(f"n_substeps must be >= 1, not {self.n_substeps}")
        if not self.episode_seconds >= self.control_dt:
            raise ValueError("episode_seconds must be at least one control period")
        if not self.lift_seconds >= 0:
            raise ValueError(f"lift_seconds must be >= 0, not {self.lift_seconds!r}")
        if not self.action_cutoff_hz > 0:
            raise ValueError(f"action_cutoff_hz must be positive, not {self.action_cutoff_hz!r}")
        if not self.settle_speed > 0:
            raise ValueError(f"settle_speed must be positive, not {self.settle_speed!r}")
        if not self.finger_speed_scale > 0:
            raise ValueError(
                f"finger_speed_scale must be positive, not {self.finger_speed_scale!r}"
            )
        for name in PROBABILITIES:
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], not {getattr(self, name)!r}")
        if self.p_close_fingers + self.p_shallow_grasp > 1.0 + 1e-9:
            raise ValueError("p_close_fingers + p_shallow_grasp must not exceed 1")
        if self.p_slide + self.p_carried > 1.0 + 1e-9:
            raise ValueError("p_slide + p_carried must not exceed 1")
        if not self.noise_sigma >= 0:
            raise ValueError(f"noise_sigma must be >= 0, not {self.noise_sigma!r}")
        if not self.objects:
            raise ValueError("objects must name at least one object")
        if self.p_extra_objects > 0.0 and not self.extra_objects:
            raise ValueError("p_extra_objects > 0 needs extra_objects to draw from")
        if not isinstance(self.privileged_state, bool):
            raise ValueError(f"privileged_state must be a bool, not {self.privileged_state!r}")
        if not isinstance(self.nthread, int) or self.nthread < 1:
            raise ValueError(f"nthread must be a positive integer, not {self.nthread!r}")

    @classmethod
    def from_dict(cls, d: dict) -> EnvConfig:
        d = dict(d)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown environment config keys: {sorted(unknown)}")
        if "action" in d and isinstance(d["action"], dict):
            d["action"] = ActionScale(**d["action"])
        for key in ("objects", "extra_objects"):
            if key in d:
                d[key] = tuple(d[key])
        if "reward_scales" in d:
            scales = {**PAPER_REWARD_SCALES, **EXTRA_REWARD_SCALES}
            bad = set(d["reward_scales"]) - set(scales)
            if bad:
                raise ValueError(f"unknown reward terms: {sorted(bad)}; known: {sorted(scales)}")
            scales.update(d["reward_scales"])
            d["reward_scales"] = scales
        cfg = cls(**d)
        cfg.validate()
        return cfg


def default_config() -> EnvConfig:
    """The full-reward, key-initial-states configuration (the default experiment)."""
    return EnvConfig()
