"""The privileged state and the asymmetric critic: S unchanged, the block right, the actor blind
to it, and a CI-sized run that trains, resumes and exports a policy reading S alone."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from grasp_learning import privileged
from grasp_learning.config import EnvConfig
from grasp_learning.env import GraspVecEnv
from grasp_learning.evaluate import load_env_config
from grasp_learning.train import TrainConfig, train
from grasp_msgs_py import obs_layout
from grasp_msgs_py.services import CLOSE_FINGERS, INITIAL_STATES
from grasp_policy_node.policy import LearnedPolicy

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.json"


def _field(block: np.ndarray, name: str) -> np.ndarray:
    start = 0
    for f in privileged.FIELDS:
        if f.name == name:
            return block[..., start : start + f.size]
        start += f.size
    raise KeyError(name)


def _env(on: bool, n: int = 3) -> GraspVecEnv:
    cfg = EnvConfig(objects=("cube", "013_apple"), episode_seconds=1.0, privileged_state=on)
    return GraspVecEnv(n, cfg, seed=4)


def test_the_block_follows_S_and_leaves_it_as_it_was():
    plain, priv = _env(False), _env(True)
    priv.force_start(1, kind=CLOSE_FINGERS)
    plain.force_start(1, kind=CLOSE_FINGERS)
    o0, o1 = plain.reset(), priv.reset()
    assert o0.shape == (3, obs_layout.SIZE)
    assert o1.shape == (3, privileged.observation_size(True)) == (3, *priv.observation_space.shape)
    np.testing.assert_array_equal(o1[:, : obs_layout.SIZE], o0)
    rng = np.random.default_rng(0)
    for k in range(1, 30):  # past the 25-step episode: resets inside
        a = rng.uniform(-1, 1, (3, 7))
        o0, *_ = plain.step(a)
        o1, *_ = priv.step(a)
        np.testing.assert_array_equal(o1[:, : obs_layout.SIZE], o0)
        if k == 10:
            block = o1[:, obs_layout.SIZE :]
            r, p = priv.sim.palm_pose()
            com = np.einsum("eji,ej->ei", r, priv.sim.object_com() - p)
            np.testing.assert_allclose(_field(block, "object_pos"), com, atol=1e-5)
            np.testing.assert_allclose(_field(block, "time")[:, 0], 10 / priv.cfg.max_steps)
            start = _field(block, "start")
            assert start[1, INITIAL_STATES.index(CLOSE_FINGERS)] == 1 and np.all(start.sum(1) == 1)
            rot = _field(block, "object_rot").reshape(3, 2, 3)
            np.testing.assert_allclose(np.linalg.norm(rot, axis=2), 1.0, atol=1e-5)
            half = _field(block, "object_half_size")
            objs = [priv.starts[e].obj for e in range(3)]
            np.testing.assert_allclose(half, privileged.half_sizes(priv.specs)[objs], atol=1e-6)
            assert np.all(np.isin(_field(block, "inner_contacts"), (0.0, 1.0)))


def test_consumers_of_a_policy_see_S_alone():
    """A training config with the block: the trial runner and grasp_eval's config drop it."""
    cfg = EnvConfig(privileged_state=True)
    card = {"config": {"env": cfg.to_dict()}}
    assert load_env_config(None, card).privileged_state is False
    with pytest.raises(ValueError, match="privileged_state"):
        EnvConfig(privileged_state=1).validate()


def test_the_actor_is_blind_to_the_block_and_the_critic_is_not():
    from stable_baselines3 import PPO

    from grasp_learning.asymmetric import AsymmetricPolicy
    from grasp_learning.sb3_vec import SB3VecEnv

    venv = SB3VecEnv(_env(True, 2))
    model = PPO(AsymmetricPolicy, venv, n_steps=8, batch_size=8, device="cpu", seed=0)
    first = model.policy.mlp_extractor.policy_net[0]
    assert first.in_features == obs_layout.SIZE
    assert model.policy.mlp_extractor.value_net[0].in_features == venv.observation_space.shape[0]
    x = torch.as_tensor(np.random.default_rng(1).normal(size=(5, venv.observation_space.shape[0])))
    y = x.clone()
    y[:, obs_layout.SIZE :] += 3.0
    with torch.no_grad():
        pol = model.policy
        a_x, a_y = (pol.get_distribution(t.float()).distribution.mean for t in (x, y))
        v_x, v_y = pol.predict_values(x.float()), pol.predict_values(y.float())
    torch.testing.assert_close(a_x, a_y)
    assert not torch.allclose(v_x, v_y)


@pytest.mark.slow
def test_an_asymmetric_run_trains_resumes_and_exports_S_alone(tmp_path):
    run = tmp_path / "run"
    d = json.loads(SMOKE.read_text())
    d["env"]["privileged_state"] = True
    d.pop("comment")
    (tmp_path / "cfg.json").write_text(json.dumps(d))
    cfg = TrainConfig.from_file(tmp_path / "cfg.json")
    out = train(cfg, run)
    full = obs_layout.SIZE + privileged.SIZE
    assert out["venv"].obs_rms.mean.shape == (full,)
    cfg.total_timesteps = 192
    out = train(cfg, run, resume=True)
    assert out["model"].num_timesteps == 192
    policy = LearnedPolicy(run / "best")  # selection ran it on the trial runner's S
    assert policy.obs_mean.shape == (obs_layout.SIZE,)
    np.testing.assert_allclose(policy.obs_mean, out["venv"].obs_rms.mean[: obs_layout.SIZE])
    a = policy(np.zeros((2, obs_layout.SIZE)))
    assert a.shape == (2, 7)
    # the DAgger stage's way back in: S's statistics replaced, the block's kept
    from grasp_learning.export import load_actor

    venv = out["venv"]
    tail = venv.obs_rms.mean[obs_layout.SIZE :].copy()
    venv.obs_rms.mean[: obs_layout.SIZE] = 0.0
    load_actor(out["model"], venv, run / "best")
    np.testing.assert_array_equal(venv.obs_rms.mean[obs_layout.SIZE :], tail)
    np.testing.assert_allclose(venv.obs_rms.mean[: obs_layout.SIZE], policy.obs_mean)


def test_the_trial_runner_runs_a_policy_on_S_from_a_privileged_config():
    from grasp_learning import trial
    from grasp_sim_node.objects import load_object

    policy = LearnedPolicy(ROOT / "models" / "ppo_grasp")
    with pytest.raises(ValueError, match="entries"):
        policy(np.zeros((2, obs_layout.SIZE + privileged.SIZE)))
    cfg = EnvConfig(episode_seconds=0.4, privileged_state=True)
    (res,) = trial.run_trials(policy, load_object("cube"), "static", [0], config=cfg)
    assert res.success in (True, False)
