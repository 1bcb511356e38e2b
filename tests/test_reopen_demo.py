"""The back-off expert and the demonstration fine-tune (grasp_learning.reopen_demo)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from grasp_learning import reopen_demo
from grasp_learning.evaluate import load_env_config
from grasp_msgs_py import actions
from grasp_msgs_py.services import REACTIVE_SPEED
from grasp_policy_node.policy import LearnedPolicy, read_card

SHIPPED = Path(__file__).resolve().parents[1] / "models" / "ppo_grasp"


class Constant:
    def __init__(self, value: float):
        self.value, self.resets = value, 0

    def reset(self, env_ids=None) -> None:
        self.resets += 1

    def __call__(self, obs):
        return np.full((len(obs), actions.ACTION_SIZE), self.value)


def test_backoff_action_moves_straight_back_with_the_fingers_curled():
    a = reopen_demo.backoff_action(3)
    v, f = actions.to_physical(a)
    np.testing.assert_allclose(v, [[-actions.ActionScale().v, 0.0, 0.0]] * 3)
    np.testing.assert_allclose(f[:, 0], 0.0)  # no spread
    scale = actions.ActionScale()
    np.testing.assert_allclose(f[:, 1:], [[scale.prox_max, scale.prox_max, scale.f3_max]] * 3)


def test_backoff_expert_overrides_the_first_steps_only_and_resets():
    inner = Constant(0.25)
    ex = reopen_demo.BackoffExpert(inner, steps=2)
    ex.reset(np.arange(4))
    obs = np.zeros((4, 5))
    out = [ex(obs) for _ in range(4)]
    for a in out[:2]:
        np.testing.assert_array_equal(a, reopen_demo.backoff_action(4))
    for a in out[2:]:
        np.testing.assert_array_equal(a, 0.25)
    ex.reset()
    np.testing.assert_array_equal(ex(obs), reopen_demo.backoff_action(4))
    assert inner.resets == 2
    off = reopen_demo.BackoffExpert(Constant(0.1), steps=0)
    off.reset()
    np.testing.assert_array_equal(off(obs), 0.1)


def test_open_still_keeps_the_wrist_still_and_opens_until_each_hand_has_reopened():
    """After the back-off each row's wrist stays still with every finger's target open until
    its proximal joints (the observation's q) are all below the reopened angle; from then on,
    even if they close again, the inner policy acts."""
    from grasp_msgs_py import obs_layout
    from grasp_sim_node.episode import PROX, REOPENED_ANGLE

    def obs_with(prox: list[list[float]]) -> np.ndarray:
        obs = np.zeros((len(prox), obs_layout.SIZE))
        q = np.zeros((len(prox), obs_layout.SLICES["q"].stop - obs_layout.SLICES["q"].start))
        q[:, PROX] = prox
        obs[:, obs_layout.SLICES["q"]] = q
        return obs

    ex = reopen_demo.BackoffExpert(Constant(0.25), steps=1, open_still=True)
    ex.reset()
    closed, low = 2.0, REOPENED_ANGLE - 0.01
    np.testing.assert_array_equal(ex(obs_with([[closed] * 3] * 2)), reopen_demo.backoff_action(2))
    a = ex(obs_with([[closed] * 3, [low, low, closed]]))  # neither has reopened
    np.testing.assert_array_equal(a, reopen_demo.open_still_action(2))
    v, f = actions.to_physical(a)
    assert not v.any() and not f.any()
    a = ex(obs_with([[low] * 3, [low, low, closed]]))  # the first has
    np.testing.assert_array_equal(a[0], 0.25)
    np.testing.assert_array_equal(a[1], reopen_demo.open_still_action(1)[0])
    a = ex(obs_with([[closed] * 3, [low] * 3]))  # the first closes again: the policy's
    np.testing.assert_array_equal(a, 0.25)


@pytest.mark.slow
def test_fine_tune_fits_the_demonstrations_and_writes_a_loadable_model(tmp_path):
    cfg = load_env_config(None, read_card(SHIPPED))
    cfg.objects = ("cube",)
    dc = reopen_demo.DemoConfig(
        n_envs=4,
        steps_per_round=12,
        rounds=2,
        epochs=150,
        learning_rate=1e-3,
        batch_size=32,
        p_close_fingers=1.0,
        backoff_steps=3,
    )
    info = reopen_demo.run(SHIPPED, cfg, tmp_path / "m", dc, log=lambda *_: None)
    first, last = info["rounds"]
    assert first["demo_samples"] == 12 and last["samples"] == 2 * 4 * 12
    assert last["demo_abs_error"] < 0.1  # the learner now backs off where it was shown to
    policy = LearnedPolicy(tmp_path / "m")
    card = json.loads((tmp_path / "m" / "policy.json").read_text())
    assert card["demo_finetune"]["config"]["backoff_steps"] == 3
    assert "evaluations" not in card and card["total_steps"] == read_card(SHIPPED)["total_steps"]
    shipped = LearnedPolicy(SHIPPED)
    np.testing.assert_array_equal(policy.obs_mean, shipped.obs_mean)


def test_collection_pushes_armed_episodes_once_the_hand_is_near(monkeypatch):
    from grasp_learning import trial
    from grasp_learning.env import GraspVecEnv

    cfg = load_env_config(None, read_card(SHIPPED))
    cfg.objects = ("cube",)
    env = GraspVecEnv(3, cfg, seed=2)
    env.reset()
    dist = np.array([0.0, 0.5, 0.0])
    monkeypatch.setattr(trial, "hand_object_distance", lambda sim, envs: dist[envs])
    before = env.sim.object_vel()[:, :3].copy()
    pushed = trial.reactive_push(
        env, np.array([True, True, False]), [np.random.default_rng(0)] * 3
    )  # as reopen_demo.collect calls it
    assert pushed.tolist() == [0]  # armed and near; env 1 is armed but far, env 2 not armed
    dv = env.sim.object_vel()[:, :3] - before
    assert np.linalg.norm(dv[0]) == pytest.approx(REACTIVE_SPEED) and dv[0, 2] == 0.0
    np.testing.assert_allclose(dv[1:], 0.0)


def test_the_expert_keeps_the_wrist_still_once_secured_contacts_have_held(monkeypatch):
    from grasp_learning.env import GraspVecEnv

    cfg = load_env_config(None, read_card(SHIPPED))
    cfg.objects = ("cube",)
    cfg.p_close_fingers = cfg.p_shallow_grasp = cfg.p_carried = cfg.p_push = 0.0
    policy = LearnedPolicy(SHIPPED)
    # env 0 holds at every step, env 1 never
    monkeypatch.setattr(reopen_demo, "secured_contacts", lambda parts: np.array([True, False]))
    dc = reopen_demo.DemoConfig(n_envs=2, steps_per_round=5, still_while_held=True, still_after=2)
    x, y, demo, still = reopen_demo.collect(
        GraspVecEnv(2, cfg, seed=3), policy, policy.actor, dc, use_expert=True
    )
    assert still.reshape(5, 2).tolist() == [[s >= 2, False] for s in range(5)]  # held 0-4 steps
    assert not demo.any()
    np.testing.assert_array_equal(y[still, :3], 0.0)  # the wrist stops, the fingers do not
    mean = reopen_demo._mean(policy.actor, policy, x)  # batched differently: float32 bits
    np.testing.assert_allclose(y[still, 3:], mean[still, 3:], atol=1e-5)
    np.testing.assert_allclose(y[~still], mean[~still], atol=1e-5)
    assert np.abs(mean[still, :3]).max() > 0.01  # the policy alone would have moved
    off = reopen_demo.DemoConfig(n_envs=2, steps_per_round=5)
    *_, none = reopen_demo.collect(GraspVecEnv(2, cfg, seed=3), policy, policy.actor, off, True)
    assert not none.any()


def test_the_expert_opens_with_the_wrist_still_until_the_hand_has_reopened():
    """open_still: at a close-fingers start, after the back-off steps, the labels are the
    open-still action exactly while the env's reopening phase lasts, and count as demonstrated;
    normal starts keep the policy's labels."""
    from grasp_learning.env import GraspVecEnv

    cfg = load_env_config(None, read_card(SHIPPED))
    cfg.objects = ("cube",)
    cfg.p_carried = cfg.p_push = cfg.p_shallow_grasp = 0.0
    policy = LearnedPolicy(SHIPPED)
    env = GraspVecEnv(2, cfg, seed=3)
    env.force_start(0, obj=0, kind="close_fingers")
    env.force_start(1, obj=0, kind="normal", motion="static")
    phase = []
    real_step = env.step

    def step(a):
        phase.append(env.reopening.copy())
        return real_step(a)

    env.step = step
    dc = reopen_demo.DemoConfig(n_envs=2, steps_per_round=30, backoff_steps=2, open_still=True)
    x, y, demo, _ = reopen_demo.collect(env, policy, policy.actor, dc, use_expert=True)
    phase = np.array(phase)
    opening = phase[:, 0] & (np.arange(30) >= 2)
    assert opening[2] and not opening[-1]  # the hand reopens within the round
    y, demo = y.reshape(30, 2, -1), demo.reshape(30, 2)
    np.testing.assert_array_equal(y[:2, 0], reopen_demo.backoff_action(2))
    np.testing.assert_array_equal(y[opening, 0], reopen_demo.open_still_action(int(opening.sum())))
    assert demo[:, 0].tolist() == ((np.arange(30) < 2) | opening).tolist()
    assert not demo[:, 1].any()
    with pytest.raises(ValueError, match="open_still"):
        reopen_demo.DemoConfig(open_still=1).validate()
