"""The reopen anchor (grasp_learning.reopen_anchor): behaviour cloning on the scripted start's
reopening states during PPO, its data kept through a resume."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from grasp_learning.reopen_anchor import ReopenAnchor
from grasp_learning.train import TrainConfig, make_model, make_venv, train
from grasp_msgs_py import obs_layout
from grasp_msgs_py.actions import ACTION_SIZE

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.json"
TINY = {"n_envs": 8, "steps_per_round": 30, "rounds": 1, "epochs": 2, "batch_size": 64}


def _config(tmp_path, **over) -> Path:
    p = tmp_path / "c.json"
    p.write_text(json.dumps({**json.loads(SMOKE.read_text()), **over}))
    return p


def test_bad_settings_name_themselves(tmp_path):
    with pytest.raises(SystemExit, match="reopen_anchor needs the scripted start"):
        TrainConfig.from_file(_config(tmp_path, reopen_anchor=1.0))
    with pytest.raises(SystemExit, match="reopen_anchor must be >= 0"):
        TrainConfig.from_file(_config(tmp_path, reopen_anchor=-1.0, scripted_start={}))
    sched = {"reopen_anchor": [[0, 1.0], [100, -0.5]]}
    with pytest.raises(SystemExit, match="schedule 'reopen_anchor': values must be >= 0"):
        TrainConfig.from_file(_config(tmp_path, schedule=sched, scripted_start={}))
    # a schedule that turns it on needs the scripted start as the weight does
    with pytest.raises(SystemExit, match="reopen_anchor needs the scripted start"):
        TrainConfig.from_file(_config(tmp_path, schedule={"reopen_anchor": [[0, 0.0], [9, 1.0]]}))
    cfg = TrainConfig.from_file(SMOKE)
    assert cfg.reopen_anchor == 0.0 and not cfg.anchored()  # off unless asked for
    with pytest.raises(ValueError, match="no reopening state"):
        ReopenAnchor(np.zeros((0, obs_layout.SIZE)), np.zeros((0, ACTION_SIZE)))
    with pytest.raises(ValueError, match=f"\\(n, {obs_layout.SIZE}\\)"):
        ReopenAnchor(np.zeros((3, 4)), np.zeros((3, ACTION_SIZE)))


def test_steps_pull_the_actor_onto_the_labels_and_leave_the_critic():
    cfg = TrainConfig.from_file(SMOKE)
    cfg.n_workers = 1
    venv = make_venv(cfg)
    try:
        model = make_model(cfg, venv)
        rng = np.random.default_rng(0)
        obs = rng.normal(size=(200, obs_layout.SIZE))
        labels = np.tanh(obs[:, :ACTION_SIZE])  # a function of the state the actor can fit
        anchor = ReopenAnchor.from_tensors(ReopenAnchor(obs, labels).to_tensors())
        np.testing.assert_allclose(anchor.obs, obs.astype(np.float32))
        critic = [p.detach().clone() for p in model.policy.value_net.parameters()]
        log_std = model.policy.log_std.detach().clone()
        rms = venv.obs_rms
        with torch.no_grad():
            before = float(anchor.loss(model, rms, cfg.clip_obs))
        kw = {"n_steps": 60, "batch_size": 64, "max_grad_norm": 0.5}
        mean = anchor.step(model, rms, cfg.clip_obs, 1.0, rng=np.random.default_rng(1), **kw)
        with torch.no_grad():
            after = float(anchor.loss(model, rms, cfg.clip_obs))
        assert after < 0.5 * before, (before, after)
        assert math.isfinite(mean) and after < mean < before * 1.5
        for a, b in zip(critic, model.policy.value_net.parameters(), strict=True):
            assert (a == b).all()
        assert (log_std == model.policy.log_std).all()
    finally:
        venv.close()


@pytest.mark.slow
def test_an_anchored_run_anchors_every_update_and_after_resume(tmp_path, monkeypatch):
    """The scripted start's reopening states go into the checkpoint; each rollout starts with
    anchor steps at the scheduled weight, before and after --resume; a run without the data
    refuses to anchor on resume, naming the run."""
    calls: list[tuple[int, float]] = []
    real = ReopenAnchor.step

    def spy(self, model, obs_rms, clip_obs, weight, **kw):
        calls.append((len(self), weight))
        return real(self, model, obs_rms, clip_obs, weight, **kw)

    monkeypatch.setattr(ReopenAnchor, "step", spy)
    cfg = TrainConfig.from_file(SMOKE)
    cfg.probe_repeats, cfg.n_workers, cfg.total_timesteps = 0, 1, 64
    cfg.env.p_close_fingers, cfg.env.p_shallow_grasp = 0.5, 0.5
    cfg.scripted_start = dict(TINY)
    cfg.reopen_anchor = 1.0
    cfg.schedule = {"reopen_anchor": {"points": [[0, 1.0], [64, 0.25]], "interp": "step"}}
    cfg.validate()
    run = tmp_path / "run"
    train(cfg, run)
    ckpt = torch.load(run / "checkpoint.pt", weights_only=True)
    n = len(ckpt["tensors"]["anchor"]["obs"])
    assert n > 0 and ckpt["tensors"]["anchor"]["labels"].shape == (n, ACTION_SIZE)
    assert calls == [(n, 1.0)]  # one rollout of 64 steps, at step 0
    cfg.total_timesteps = 128
    train(cfg, run, resume=True)
    assert calls == [(n, 1.0), (n, 0.25)]  # the same data, the weight of step 64
    with open(run / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["sched/reopen_anchor"]) for r in rows] == [1.0, 0.25]
    assert all(math.isfinite(float(r["anchor_loss"])) for r in rows)

    # a run whose scripted start kept no anchor data cannot be anchored later
    plain = tmp_path / "plain"
    cfg.reopen_anchor, cfg.schedule, cfg.total_timesteps = 0.0, {}, 64
    train(cfg, plain)
    cfg.reopen_anchor, cfg.total_timesteps = 1.0, 128
    with pytest.raises(SystemExit, match=f"reopen_anchor: {plain} has no scripted-start data"):
        train(cfg, plain, resume=True)
