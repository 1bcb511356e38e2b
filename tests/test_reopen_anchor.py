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
from policy_parts import not_actor, unchanged

from grasp_learning.reopen_anchor import AnchoredOptimizer, ReopenAnchor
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


def test_anchored_steps_pull_the_actor_onto_the_labels_and_leave_the_critic():
    """With PPO's gradient zero, the wrapped optimiser's steps are the anchor's alone: they fit
    the labels, leave critic and log std, and do nothing at weight 0; the wrapper forwards what
    SB3 and the checkpoints use."""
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
        inner = model.policy.optimizer
        opt = AnchoredOptimizer(inner, anchor, model, venv.obs_rms, cfg.clip_obs, 64, 0.5)
        assert opt.param_groups is inner.param_groups and opt.state_dict() == inner.state_dict()
        frozen = not_actor(model)

        def loss() -> float:
            with torch.no_grad():
                return float(anchor.loss(model, venv.obs_rms, cfg.clip_obs))

        def steps(k: int) -> None:
            for _ in range(k):
                opt.zero_grad()
                opt.step()

        before = loss()
        opt.set_update(0.0, np.random.default_rng(1))
        steps(5)
        assert loss() == before and np.isnan(opt.mean_loss())
        opt.set_update(1.0, np.random.default_rng(1))
        steps(60)
        assert loss() < 0.5 * before, (before, loss())
        mean = opt.mean_loss()
        assert math.isfinite(mean) and loss() < mean < 1.5 * before and np.isnan(opt.mean_loss())
        assert unchanged(frozen, model)
    finally:
        venv.close()


@pytest.mark.slow
def test_an_anchored_run_anchors_every_update_and_after_resume(tmp_path, monkeypatch):
    """The scripted start's reopening states go into the checkpoint; each update anchors at
    the weight scheduled for its step, before and after --resume; a run without the data
    refuses to anchor on resume, naming the run."""
    calls: list[tuple[int, float]] = []
    real = AnchoredOptimizer.set_update

    def spy(self, weight, rng):
        calls.append((len(self.anchor), weight))
        return real(self, weight, rng)

    monkeypatch.setattr(AnchoredOptimizer, "set_update", spy)
    cfg = TrainConfig.from_file(SMOKE)
    cfg.probe_repeats, cfg.n_workers, cfg.total_timesteps = 0, 1, 128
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
    assert calls == [(n, 1.0), (n, 0.25)]  # two rollouts of 64 steps, at steps 0 and 64
    cfg.total_timesteps = 192
    train(cfg, run, resume=True)
    assert calls[2:] == [(n, 0.25)]  # the same data, the weight of step 128
    with open(run / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["sched/reopen_anchor"]) for r in rows] == [1.0, 0.25, 0.25]
    # a row logs the update before its rollout (as policy_loss): none before the first
    loss = [float(r["anchor_loss"]) for r in rows]
    assert math.isnan(loss[0]) and math.isfinite(loss[1]) and loss[1] > 0

    # a run whose scripted start kept no anchor data cannot be anchored later
    plain = tmp_path / "plain"
    cfg.reopen_anchor, cfg.schedule, cfg.total_timesteps = 0.0, {}, 64
    train(cfg, plain)
    cfg.reopen_anchor, cfg.total_timesteps = 1.0, 128
    with pytest.raises(SystemExit, match=f"reopen_anchor: {plain} has no scripted-start data"):
        train(cfg, plain, resume=True)
