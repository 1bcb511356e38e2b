"""The scripted start (grasp_learning.scripted_start): the actor cloned from the scripted
baseline before PPO's first rollout, once per run, with the observation statistics it was
fitted under."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from policy_parts import not_actor, unchanged

from grasp_learning import scripted_start
from grasp_learning.env import GraspVecEnv
from grasp_learning.reopen_demo import Stopped
from grasp_learning.train import TrainConfig, make_model, make_venv, train
from grasp_msgs_py import obs_layout

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.json"
TINY = {"n_envs": 8, "steps_per_round": 50, "rounds": 2, "epochs": 30, "batch_size": 64}


def _smoke(**over) -> TrainConfig:
    cfg = TrainConfig.from_file(SMOKE)
    cfg.probe_repeats = 0
    cfg.n_workers = 1
    for k, v in over.items():
        setattr(cfg, k, v)
    return cfg


def test_bad_settings_name_the_field(tmp_path):
    cases = [
        ({"n_env": 2}, "scripted_start: unknown fields \\['n_env'\\]"),
        ({"rounds": 0}, "scripted_start: rounds must be a positive integer"),
        ({"restart": "yes"}, "scripted_start: restart must be true or false"),
        ({"reopen_first": 1}, "scripted_start: reopen_first must be true or false"),
        ({"learning_rate": -1.0}, "scripted_start: learning_rate must be positive"),
    ]
    for spec, words in cases:
        p = tmp_path / "c.json"
        p.write_text(json.dumps({**json.loads(SMOKE.read_text()), "scripted_start": spec}))
        with pytest.raises(SystemExit, match=f"{p}: {words}"):
            TrainConfig.from_file(p)
    p.write_text(json.dumps({**json.loads(SMOKE.read_text()), "scripted_start": 3}))
    with pytest.raises(SystemExit, match="scripted_start must be an object or null"):
        TrainConfig.from_file(p)
    assert TrainConfig.from_file(SMOKE).scripted_start is None  # off unless asked for


@pytest.mark.slow
def test_the_fit_moves_the_actor_onto_the_expert_and_sets_the_statistics():
    """The fitted actor's mean, under the statistics the stage leaves in obs_rms, is much closer
    to the scripted baseline's labels on fresh expert states than the random actor was; the
    critic and log std are untouched; a stop leaves the model as it was."""
    cfg = _smoke()
    venv = make_venv(cfg)
    try:
        model = make_model(cfg, venv)
        actor = scripted_start.actor_mean(model)
        frozen = not_actor(model)
        sc = scripted_start.ScriptedStartConfig(**TINY, seed=4)

        # held-out expert states and labels (another seed's episodes)
        env = GraspVecEnv(2, cfg.env, seed=9)
        expert = scripted_start.expert_policy(sc, 2, cfg.env.action)
        x, y, _ = scripted_start.collect(env, expert, None, None, cfg.clip_obs, sc, use_expert=True)

        def error(mean, var) -> float:
            z = scripted_start.normalise(x, mean, var, cfg.clip_obs)
            with torch.no_grad():
                a = actor(torch.as_tensor(z, dtype=torch.float32)).numpy()
            return float(np.abs(a.clip(-1, 1) - y).mean())

        n = obs_layout.SIZE
        before = error(venv.obs_rms.mean[:n].copy(), venv.obs_rms.var[:n].copy())
        with pytest.raises(Stopped):
            scripted_start.run(model, venv.obs_rms, cfg.env, sc, cfg.clip_obs, stop=lambda: True)
        assert error(venv.obs_rms.mean[:n].copy(), venv.obs_rms.var[:n].copy()) == before
        out = scripted_start.run(model, venv.obs_rms, cfg.env, sc, cfg.clip_obs, log=print)
        after = error(venv.obs_rms.mean[:n], venv.obs_rms.var[:n])
        assert after < 0.6 * before, (before, after)
        assert [r["round"] for r in out["rounds"]] == [0, 1]
        assert out["rounds"][1]["samples"] > out["rounds"][0]["samples"] > 0
        assert venv.obs_rms.count == out["rounds"][1]["samples"]
        assert not np.allclose(venv.obs_rms.var[:n], 1.0)
        assert unchanged(frozen, model)
    finally:
        venv.close()


@pytest.mark.slow
def test_a_training_run_starts_scripted_once_and_not_again_on_resume(tmp_path, monkeypatch):
    from grasp_learning import scripted_start as mod

    calls: list[int] = []
    real = mod.run

    def spy(model, *args, **kw):
        calls.append(model.num_timesteps)
        return real(model, *args, **kw)

    monkeypatch.setattr(mod, "run", spy)
    cfg = _smoke(scripted_start=dict(TINY), total_timesteps=64)
    run = tmp_path / "run"
    out = train(cfg, run)
    assert calls == [0]
    rec = out["state"]["scripted_start"]
    assert rec["config"]["seed"] == cfg.seed and len(rec["rounds"]) == 2
    assert out["state"]["wall_s"] >= rec["wall_s"]  # the stage counts in the run's wall time
    cfg.total_timesteps = 128
    out = train(cfg, run, resume=True)
    assert calls == [0] and out["state"]["scripted_start"] == rec
