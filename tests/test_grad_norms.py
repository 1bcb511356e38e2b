"""scripts/grad_norms.py: both heads' norms recorded at every update, the clip left in place."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from script_module import load_script

from grasp_learning.train import TrainConfig, train

SMOKE = Path(__file__).resolve().parents[1] / "configs" / "smoke.json"


@pytest.mark.slow
def test_norms_of_both_heads_at_every_update(tmp_path, capsys):
    probe = load_script("grad_norms")
    cfg = TrainConfig.from_file(SMOKE)
    train(cfg, tmp_path / "run")
    clip = torch.nn.utils.clip_grad_norm_
    out = probe.measure(tmp_path / "run", envs=4, rollouts=2)
    assert torch.nn.utils.clip_grad_norm_ is clip  # put back
    # 2 rollouts of 4 x 16 transitions in minibatches of 32, n_epochs 1: 4 updates
    assert out["updates"] == 4 and out["steps"] == cfg.total_timesteps + 128
    assert out["actor_median"] > 0 and out["critic_median"] > 0
    assert 0.0 <= out["clipped_share"] <= 1.0
    assert probe.main(["--run", str(tmp_path / "run"), "--envs", "4", "--rollouts", "1"]) == 0
    assert "median actor" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="checkpoint"):
        probe.measure(tmp_path, envs=4, rollouts=1)
