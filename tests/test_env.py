"""The learning environment: Gymnasium API, vector == single, resets, key initial states."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from grasp_learning.config import EnvConfig
from grasp_learning.env import GraspEnv, GraspVecEnv
from grasp_msgs_py import obs_layout
from grasp_sim_node import objects


@pytest.fixture(scope="module")
def specs():
    return [objects.load_object(n) for n in ("cube", "013_apple")]


def test_check_env(specs):
    env = GraspEnv(objects=specs)
    check_env(env, skip_render_check=True)


def test_observation_layout_and_spaces(specs):
    env = GraspVecEnv(3, objects=specs, seed=4)
    obs = env.reset()
    assert obs.shape == (3, obs_layout.SIZE) and obs.dtype == np.float32
    assert np.isfinite(obs).all()
    valid = obs[:, obs_layout.SLICES["valid"]]
    assert np.all(valid > 0)  # the object is seen at the start
    obs, rew, term, trunc, infos = env.step(np.zeros((3, 7)))
    assert set(k for k in infos[0] if k.startswith("r/")) == {
        "r/reach", "r/align", "r/enclose", "r/contact", "r/object_speed", "r/secured_contact",
        "r/self_collision", "r/approach",
    }  # fmt: skip


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_vector_and_single_env_agree(specs, noise):
    cfg = EnvConfig(p_close_fingers=0.3, p_shallow_grasp=0.3, noise_sigma=noise)
    n = 3
    vec = GraspVecEnv(n, cfg, seed=9, objects=specs)
    singles = [GraspEnv(cfg, objects=specs, env_index=i, seed=9) for i in range(n)]
    obs_v = vec.reset()
    obs_s = [s.reset()[0] for s in singles]
    rng = np.random.default_rng(0)
    for e in range(n):
        np.testing.assert_array_equal(obs_v[e], obs_s[e])
    for _ in range(15):
        a = rng.uniform(-0.3, 0.3, (n, 7))
        obs_v, rew_v, term_v, trunc_v, _ = vec.step(a)
        for e in range(n):
            o, r, te, tr, _ = singles[e].step(a[e])
            if term_v[e] or trunc_v[e]:
                continue  # the vector env has already auto-reset this one
            np.testing.assert_array_equal(obs_v[e], o)
            assert rew_v[e] == r


def test_truncation_after_8_seconds_and_auto_reset(specs):
    cfg = EnvConfig(episode_seconds=0.2, p_close_fingers=0.0, p_shallow_grasp=0.0)
    env = GraspVecEnv(2, cfg, seed=1, objects=specs)
    env.reset()
    for _ in range(cfg.max_steps):
        obs, rew, term, trunc, infos = env.step(np.zeros((2, 7)))
    assert trunc.all() and not term.any()
    assert "terminal_observation" in infos[0] and infos[0]["episode"]["l"] == cfg.max_steps
    assert (env.steps == 0).all()


def test_zero_action_is_an_open_hand(specs):
    cfg = EnvConfig(p_close_fingers=0.0, p_shallow_grasp=0.0)
    env = GraspVecEnv(1, cfg, seed=2, objects=specs)
    env.reset()
    for _ in range(10):
        env.step(np.zeros((1, 7)))
    assert np.abs(env.sim.finger_q()).max() < 0.05
    assert not env.last_contacts.self_collision.any()


def test_key_initial_states(specs):
    env = GraspVecEnv(2, objects=specs, seed=3)
    env.force_start(0, obj=0, kind="shallow_grasp")
    env.force_start(1, obj=1, kind="close_fingers")
    env.reset()
    c = env.sim.contacts()
    # shallow grasp: held by the distal links only
    names = [g.name for g in __import__("grasp_sim_node.scene").scene.HAND_GEOMS]
    touching = {names[i] for i in np.flatnonzero(c.geom_counts[0])}
    assert touching and all("dist" in n for n in touching)
    # close fingers: curled, nothing touched yet, object in front of the fingers
    q = env.sim.finger_q()[1]
    assert q[1] > np.radians(100) and not c.geom_counts[1].any()
    assert env.starts[0].kind == "shallow_grasp" and env.starts[1].kind == "close_fingers"


def test_parallel_workers_give_the_same_episodes():
    from grasp_learning.parallel_env import ParallelVecEnv

    cfg = EnvConfig(objects=("cube", "013_apple"))
    par = ParallelVecEnv(2, cfg, seed=6, n_workers=2)
    try:
        one = GraspVecEnv(2, cfg, seed=6)
        np.testing.assert_array_equal(par.reset(), one.reset())
        a = np.random.default_rng(1).uniform(-0.3, 0.3, (2, 7))
        for _ in range(3):
            p, q = par.step(a), one.step(a)
            np.testing.assert_array_equal(p[0], q[0])
            np.testing.assert_array_equal(p[1], q[1])
        with pytest.raises(ValueError, match="seed"):
            par.seed(7)
    finally:
        par.close()
