"""The trial runner: one definition used by training's evaluation, the node tests and `grasp_eval`.

A trial = reset (object, start, seed, task) + up to 8 s of policy control + the lift or shake
test. Seeds are a fixed function of (object, task, trial index). Trials of one object run
batched (one simulation each, independent random streams), so the simulations do not depend on
how many run together; a learned policy's batched inference can differ in the last float32
bits with the batch size (up to 7e-7 in its actions), which a grasp can amplify, so a trial is
repeated exactly in the same batch (`grasp_eval --trials N --first-trial F`).

Definitions:
- secured grasp: inner-surface contacts with the object on >= 2 of {f1, f2, f3, palm}, one of
  them f3 or the palm, and the object's speed relative to the palm below 1 cm/s, both held for
  0.3 s; its time is the end of that 0.3 s window;
- recovery time: from the failure event (the push of the reactive task, or the start of a
  key-initial-state trial) to the first secured grasp after it, in trials whose lift succeeds;
- collision while reopening: an outer-surface (the back or side of a finger link, or the palm's
  back) hand-object contact while the hand reopens: from the failure event until every
  finger's proximal joint has first come below REOPENED_ANGLE (grasp_sim_node.episode, where
  the tracker lives; never, if the fingers never open: then the whole rest of the
  interaction); `outer_contact` also records any outer contact during the whole interaction
  (re-grasps brush the object with a finger's side, as static grasps do).
- ground travel: the path length of the object's centre of mass in the ground plane (x, y),
  summed over control steps, from the first hand-object contact to the end of the interaction
  (the start of the lift); None if the hand never touched the object. A grasp that drags its
  object along passes the lift test but travels far (r5's gentle grasp travels little). In the
  reactive task it includes the push's slide when the push comes after the first contact.
A self-collision or hand-ground contact ends a trial's interaction early (as in training):
that simulation then holds its last command until the batch's lift starts.

Trial indices are split once, by use (`RANGES`): every command draws its trials from its own
range, so no figure is selected on the trials that report it.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Protocol

import numpy as np

from grasp_learning.config import EnvConfig, default_config
from grasp_learning.env import GraspVecEnv
from grasp_msgs_py.services import (
    KEY_STARTS,
    MOTIONS,
    NORMAL,
    REACTIVE_DISTANCE,
    STATIC,
)
from grasp_sim_node import episode, lift
from grasp_sim_node.episode import PROX, GraspTracker, secure_now
from grasp_sim_node.object_spec import ObjectSpec
from grasp_sim_node.reactive import hand_object_distance, push_vector

REACTIVE = "reactive"  # a normal static start whose object is pushed as the hand comes near
TASKS = (*MOTIONS, REACTIVE, *KEY_STARTS)  # a normal start of each motion, the push, key starts
RECOVERY_TASKS = (REACTIVE, *KEY_STARTS)  # the tasks with a failure event to recover from
NOISE_SIGMA = 0.01  # m, Eq. 7

# Trial index ranges, one definition for every command (seeds follow the index).
SELECTION_STATIC = range(0, 10)  # model selection during training: static, training objects
SELECTION_KEY_STATES = range(100, 105)  # model selection: key initial states, training objects
GATE_TRAIN = range(10, 20)  # the training gate on the training objects
GATE_UNSEEN = range(20, 30)  # the training gate on the unseen objects
TABLE = range(30, 40)  # the evaluation report (Table I, `grasp_table`)
ABLATION = range(40, 50)  # the ablation study (Table II)
CURVE = range(50, 60)  # learning-curve points measured after training
RANGES: dict[str, range] = {
    "selection_static": SELECTION_STATIC,
    "selection_key_states": SELECTION_KEY_STATES,
    "gate_train": GATE_TRAIN,
    "gate_unseen": GATE_UNSEEN,
    "table": TABLE,
    "ablation": ABLATION,
    "curve": CURVE,
}


class Policy(Protocol):
    def reset(self, env_ids: np.ndarray | None = None) -> None: ...
    def __call__(self, obs: np.ndarray) -> np.ndarray: ...


def trial_seed(obj: str, task: str, index: int) -> int:
    """A fixed seed per (object, task, trial index), the same on every machine."""
    return zlib.crc32(f"{obj}|{task}|{index}".encode())


@dataclass
class TrialResult:
    obj: str
    task: str
    index: int
    seed: int
    noise: bool
    test: str  # "lift" or "shake"
    success: bool
    reason: str
    time_held: float
    clearance: float
    secured_at: float | None  # s from the start of the interaction
    failure_at: float | None  # s: the push, or 0 for key initial states
    recovery_time: float | None  # s, only for successful trials with a failure event
    outer_contact: bool  # any outer-surface contact during the interaction
    reopen_outer_contact: bool | None  # one while reopening (None: no failure event)
    ended_early: str | None  # "self_collision" or "ground" when the interaction ended early
    interaction_s: float
    first_contact_at: float | None = None  # s: the first hand-object contact (None: never)
    ground_travel: float | None = None  # m: see the module's definitions (None: no contact)

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrialResult:
        """A stored result (`as_dict`); results stored before the newer fields get None."""
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


def reactive_push(env: GraspVecEnv, armed: np.ndarray, rngs) -> np.ndarray:
    """The reactive task's push: each armed env whose hand is within REACTIVE_DISTANCE of the
    object gets REACTIVE_SPEED in a horizontal direction drawn from rngs[e]; returns those envs."""
    cand = np.flatnonzero(armed)
    pushed = cand[hand_object_distance(env.sim, cand) < REACTIVE_DISTANCE]
    for e in pushed:
        env.sim.push([e], push_vector(rngs[e])[None])
    return pushed


def trial_start(
    spec: ObjectSpec, task: str, index: int, config: EnvConfig | None = None
) -> tuple[episode.Start, np.ndarray | None]:
    """Trial `index` of `task` on `spec` as `run_trials` draws it: its start and, for the
    reactive task, its push (world frame), to run the same trial elsewhere (the node stack)."""
    env = GraspVecEnv(1, config or default_config(), objects=[spec])
    seed = prepare_trials(env, spec.name, task, [index])[0]
    _, start = env.draw_start(0)
    push = push_vector(np.random.default_rng([seed, 1])) if task == REACTIVE else None
    return start, push


def prepare_trials(env: GraspVecEnv, obj_name: str, task: str, indices: list[int]) -> list[int]:
    """Give row r of `env` (one object, obj 0) the start and random stream of trial indices[r]
    of `task`, for its next reset; returns the seeds."""
    kind = task if task in KEY_STARTS else NORMAL
    motion = task if task in MOTIONS else STATIC
    seeds = [trial_seed(obj_name, task, i) for i in indices]
    for e, s in enumerate(seeds):
        env.rngs[e] = np.random.default_rng(s)
        env.force_start(e, obj=0, kind=kind, motion=motion)
    return seeds


def run_trials(
    policy: Policy,
    spec: ObjectSpec,
    task: str,
    indices: list[int] | range,
    noise: bool = False,
    test: str = "lift",
    config: EnvConfig | None = None,
    on_step: Callable[[int, GraspVecEnv, np.ndarray], None] | None = None,
    on_end: Callable[[GraspVecEnv], None] | None = None,
) -> list[TrialResult]:
    """Run trials `indices` of one object and task, batched; returns one result each.

    on_step(k, env, action) is called after control step k of the interaction and on_end(env)
    after the lift test (figures record or render there; they change nothing)."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; known: {', '.join(TASKS)}")
    if test not in ("lift", "shake"):
        raise ValueError(f"unknown test {test!r}: lift or shake")
    indices = list(indices)
    n = len(indices)
    # the policies see S alone: a training config's privileged block is for its critic
    cfg = EnvConfig.from_dict(
        {
            **(config or default_config()).to_dict(),
            "noise_sigma": NOISE_SIGMA if noise else 0.0,
            "privileged_state": False,
        }
    )
    env = GraspVecEnv(n, cfg, objects=[spec])
    seeds = prepare_trials(env, spec.name, task, indices)
    obs = env.reset()
    policy.reset(np.arange(n))
    dt = env.sim.control_dt
    active = np.ones(n, bool)
    ended: list[str | None] = [None] * n
    interaction = np.full(n, cfg.max_steps * dt)
    track = GraspTracker(
        n,
        dt,
        failure_at_start=task in KEY_STARTS,
        needs_failure=task == REACTIVE,
    )
    pushed = np.zeros(n, bool)
    push_rng = [np.random.default_rng([s, 1]) for s in seeds]
    held_action = np.zeros((n, 7))
    first_contact = np.full(n, np.nan)
    travel = np.zeros(n)
    xy_prev = env.sim.object_com()[:, :2]
    for k in range(cfg.max_steps):
        act = np.asarray(policy(obs), dtype=float)
        act[~active] = held_action[~active]
        held_action[active] = act[active]
        obs, _, term, _, _, c = env.advance(act)
        t = (k + 1) * dt
        xy = env.sim.object_com()[:, :2]
        moved = active & np.isfinite(first_contact)  # in contact since an earlier step
        travel[moved] += np.linalg.norm(xy - xy_prev, axis=1)[moved]
        xy_prev = xy
        first_contact[active & (c.geom_counts.sum(1) > 0) & np.isnan(first_contact)] = t
        ok = secure_now(env.sim, c.inner_parts) & active
        track.update(t, ok, c.outer & active, env.sim.finger_q()[:, PROX])
        if task == REACTIVE and (~pushed & active).any():
            for e in reactive_push(env, ~pushed & active, push_rng):
                pushed[e] = True
                track.failure(e, t)
        for e in np.flatnonzero(term & active):
            active[e] = False
            ended[e] = "self_collision" if c.self_collision[e] else "ground"
            interaction[e] = t
        if on_step is not None:
            on_step(k, env, act)
        if not active.any():
            break
    res = lift.lift_test(env.sim, shake=(test == "shake"), rng=np.random.default_rng(seeds[0]))
    if on_end is not None:
        on_end(env)
    out = []
    for e, (i, s, r) in enumerate(zip(indices, seeds, res, strict=True)):
        out.append(
            TrialResult(
                obj=spec.name,
                task=task,
                index=i,
                seed=s,
                noise=noise,
                test=test,
                success=r.success,
                reason=r.reason,
                time_held=r.time_held,
                clearance=r.clearance,
                **track.outcome(e, r.success),
                ended_early=ended[e],
                interaction_s=float(interaction[e]),
                first_contact_at=None if np.isnan(first_contact[e]) else float(first_contact[e]),
                ground_travel=None if np.isnan(first_contact[e]) else float(travel[e]),
            )
        )
    return out


def summarize(results: list[TrialResult]) -> dict:
    """Success rate, recovery statistics and reopening collisions of a set of trials."""
    n = len(results)
    if n == 0:
        return {"n": 0}
    succ = [r.success for r in results]
    rec = [r.recovery_time for r in results if r.recovery_time is not None]
    with_failure = [r for r in results if r.failure_at is not None]
    travel = [r.ground_travel for r in results if r.ground_travel is not None]
    return {
        "n": n,
        "success_rate": float(np.mean(succ)),
        "recovered_fraction": (len(rec) / len(with_failure)) if with_failure else None,
        "recovery_time_mean": float(np.mean(rec)) if rec else None,
        "recovery_time_median": float(np.median(rec)) if rec else None,
        # the key-state figure: reopened without touching the object with an outer surface
        # and reached a secured grasp whose lift succeeded (a recovery)
        "clean_reopen_success": float(
            np.mean([r.recovery_time is not None and not r.reopen_outer_contact for r in results])
        ),
        # stricter: a recovery without any outer contact during the whole interaction
        "recovered_without_any_outer_contact": float(
            np.mean([r.recovery_time is not None and not r.outer_contact for r in results])
        ),
        "reopen_outer_contact_fraction": (
            float(np.mean([bool(r.reopen_outer_contact) for r in with_failure]))
            if with_failure
            else None
        ),
        "outer_contact_fraction": float(np.mean([r.outer_contact for r in results])),
        "ground_travel_median": float(np.median(travel)) if travel else None,
    }
