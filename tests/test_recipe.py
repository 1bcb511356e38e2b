"""The training recipe: schedules in the config reach the running envs (and survive --resume),
Ctrl-C with worker processes saves and exits 0, and configs/grasp.json itself trains and exports."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from grasp_learning.reopen_demo import Stopped
from grasp_learning.schedule import Schedule
from grasp_learning.train import TrainConfig, main, train

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.json"
RECIPE = ROOT / "configs" / "grasp.json"


def _rows(run: Path) -> list[dict]:
    with open(run / "progress.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_schedule_curves_and_their_errors():
    s = Schedule(
        {
            "learning_rate": [[100, 1e-3], [300, 1e-4]],
            "env.p_close_fingers": {"points": [[0, 0.0], [50, 0.2]], "interp": "step"},
        }
    )
    assert s.value("learning_rate", 0, 9.0) == 1e-3  # constant before the first point
    assert s.value("learning_rate", 200, 9.0) == pytest.approx(5.5e-4)
    assert s.value("learning_rate", 10**9, 9.0) == 1e-4
    assert s.value("env.p_close_fingers", 49, 9.0) == 0.0
    assert s.value("env.p_close_fingers", 50, 9.0) == 0.2
    assert s.value("ent_coef", 50, 0.01) == 0.01  # not scheduled: the config's value
    assert s.env_values(60) == {"p_close_fingers": 0.2}
    bad = [
        ({"env.p_close_finger": [[0, 0.1]]}, "unknown keys"),
        ({"env.p_slide": [[0, 1.5]]}, "probabilities"),
        ({"learning_rate": [[10, 1e-3], [5, 1e-4]]}, "increasing"),
        ({"learning_rate": []}, "non-empty"),
        ({"ent_coef": [[0, "x"]]}, "pair"),
        ({"ent_coef": {"points": [[0, 0.0]], "interp": "cubic"}}, "interp"),
        ({"batch_size": [[0, 64], [10, 32]]}, "interp must be 'step'"),
        ({"n_epochs": [[0, 2.5]]}, "positive integers"),
    ]
    for spec, words in bad:
        with pytest.raises(ValueError, match=words):
            Schedule(spec)


def test_bad_recipe_values_name_the_file_and_the_field(tmp_path):
    for patch, words in (
        ({"env": {"n_substeps": 0}}, "n_substeps"),
        ({"batch_size": 100}, "batch_size"),
        ({"n_envs": 5}, "multiple of n_workers"),
        ({"schedule": {"env.reward_scales.nope": [[0, 1.0]]}}, "unknown keys"),
        ({"demo": {"backof_steps": 2}}, "unknown fields"),
        ({"demo": {"rounds": 0}}, "rounds"),
        ({"demo": {"still_after": 0}}, "still_after"),
        ({"demo": {"still_while_held": "yes"}}, "still_while_held"),
        ({"demo_at": -1}, "demo_at"),
        ({"env": {"settle_speed": 0.0}}, "settle_speed"),
        ({"schedule": {"batch_size": [[0, 48]]}}, "batch_size 48 must divide"),
    ):
        d = json.loads(SMOKE.read_text())
        d.update(patch)
        p = tmp_path / "bad.json"
        p.write_text(json.dumps(d))
        with pytest.raises(SystemExit, match=f"bad.json.*{words}"):
            TrainConfig.from_file(p)


def test_scheduled_values_reach_the_running_envs_and_survive_resume(tmp_path):
    """The progress log's sched/ columns are read back from the worker processes' configs
    at each rollout's start: the values of the schedule at that step, also after --resume."""
    cfg = TrainConfig.from_file(SMOKE)  # 4 envs x 16 steps: rollouts start at 0, 64, 128, ...
    assert cfg.n_workers == 2
    cfg.probe_repeats = 0  # (no speed is measured here)
    cfg.schedule = {
        "env.p_close_fingers": {"points": [[0, 0.0], [64, 0.5]], "interp": "step"},
        "env.reward_scales.approach": [[0, 0.0], [128, 1.0]],
        "env.finger_speed_scale": [[0, 4.0], [128, 1.0]],  # read back from the simulators
        "learning_rate": [[0, 1e-3], [256, 1e-4]],
        "batch_size": {"points": [[0, 64], [128, 32]], "interp": "step"},  # SB3's own fields
        "n_epochs": {"points": [[0, 2], [192, 3]], "interp": "step"},
    }
    run = tmp_path / "run"
    out = train(cfg, run)
    assert (out["model"].batch_size, out["model"].n_epochs) == (64, 2)
    assert [(r["steps"], r["sched/env.p_close_fingers"]) for r in _rows(run)] == [
        ("64", "0.0"),
        ("128", "0.5"),
    ]
    assert [float(r["sched/env.reward_scales.approach"]) for r in _rows(run)] == [0.0, 0.5]
    assert [float(r["sched/env.finger_speed_scale"]) for r in _rows(run)] == [4.0, 2.5]
    # SB3 sets the optimiser's rate before each update, at the step the rollout ended
    lr = out["model"].policy.optimizer.param_groups[0]["lr"]
    assert lr == pytest.approx(1e-3 + (1e-4 - 1e-3) * 128 / 256)
    cfg.total_timesteps = 256
    out = train(cfg, run, resume=True)
    rows = _rows(run)
    assert [r["steps"] for r in rows] == ["64", "128", "192", "256"]
    assert [float(r["sched/env.reward_scales.approach"]) for r in rows[2:]] == [1.0, 1.0]
    assert [float(r["sched/env.p_close_fingers"]) for r in rows[2:]] == [0.5, 0.5]
    assert [float(r["sched/env.finger_speed_scale"]) for r in rows[2:]] == [1.0, 1.0]
    assert [float(r["sched/batch_size"]) for r in rows] == [64, 64, 32, 32]
    assert (out["model"].batch_size, out["model"].n_epochs) == (32, 3)
    lr = out["model"].policy.optimizer.param_groups[0]["lr"]
    assert lr == pytest.approx(1e-4)  # the update at 256 steps: the schedule's end


@pytest.mark.slow
def test_ctrl_c_with_two_workers_saves_a_checkpoint_and_exits_0(tmp_path):
    """SIGINT to the whole process group, as a terminal's Ctrl-C: the workers ignore it, the
    trainer stops after the current step, saves and says so in one line."""
    d = json.loads(SMOKE.read_text())
    d.update(total_timesteps=10**6, n_workers=2, checkpoint_minutes=100.0, eval_every=10**6)
    cfg = tmp_path / "long.json"
    cfg.write_text(json.dumps(d))
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "grasp_learning.train", "--config", str(cfg), "--run", str(run)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, like a terminal's foreground job
    )
    try:
        deadline = time.monotonic() + 120  # a hang guard only
        while time.monotonic() < deadline:
            if (run / "progress.csv").exists() and len(_rows(run)) >= 1:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, err
    assert "Traceback" not in err, err
    lines = out.strip().splitlines()
    assert lines[-1].startswith("stopped at "), out
    assert (run / "checkpoint.pt").exists()
    # and the run resumes from it
    stopped_at = int(lines[-1].split()[2])
    budget = str(stopped_at + 64)
    resume = ["--config", str(cfg), "--run", str(run), "--resume", "--total-timesteps", budget]
    assert main(resume) == 0
    assert int(_rows(run)[-1]["steps"]) >= stopped_at + 64


@pytest.mark.slow
def test_the_recipe_itself_trains_and_exports(tmp_path):
    """configs/grasp.json as shipped, only its budget cut to one rollout: it trains, evaluates
    the final policy (the end of a run is a candidate) and exports a loadable model."""
    from grasp_policy_node.policy import LearnedPolicy

    recipe = TrainConfig.from_file(RECIPE)
    one_rollout = recipe.n_envs * recipe.n_steps
    dst = tmp_path / "model"
    args = ["--config", str(RECIPE), "--run", str(tmp_path / "run")]
    assert main([*args, "--total-timesteps", str(one_rollout), "--export", str(dst)]) == 0
    card = json.loads((dst / "policy.json").read_text())
    assert card["total_steps"] == one_rollout
    assert card["config"]["env"]["objects"] == list(recipe.env.objects)
    assert card["training_eval"]["steps"] == one_rollout
    LearnedPolicy(dst)


@pytest.mark.slow
def test_the_demonstration_stage_runs_once_at_its_step_on_the_runs_actor(tmp_path, monkeypatch):
    """`demo_at`: at the first rollout from that env step on, DAgger with the scripted back-off
    refits the run's own actor (its layers change, the critic does not), once: a resumed run
    past it does not run it again, and its record is in the checkpoint's state."""
    from grasp_learning import train as train_mod
    from grasp_learning.export import actor_layers

    cfg = TrainConfig.from_file(SMOKE)  # rollouts start at 0 and 64
    cfg.probe_repeats = 0
    cfg.demo_at = 50
    cfg.demo = {"n_envs": 2, "steps_per_round": 12, "rounds": 2, "epochs": 1, "backoff_steps": 2}
    cfg.demo["p_close_fingers"] = 1.0
    seen: list[tuple[int, bool, bool]] = []
    real = train_mod.run_demo_stage

    def spy(model, venv, *args, **kw):
        def weights(part):
            return [p.detach().clone() for p in part.parameters()]

        actor = [w for layer in actor_layers(model).values() for w in weights(layer)]
        critic = weights(model.policy.value_net)
        out = real(model, venv, *args, **kw)
        actor2 = [w for layer in actor_layers(model).values() for w in weights(layer)]
        changed = any(not (a == b).all() for a, b in zip(actor, actor2, strict=True))
        kept = all(
            (a == b).all() for a, b in zip(critic, weights(model.policy.value_net), strict=True)
        )
        seen.append((model.num_timesteps, changed, kept))
        return out

    monkeypatch.setattr(train_mod, "run_demo_stage", spy)
    run = tmp_path / "run"
    out = train(cfg, run)
    assert seen == [(64, True, True)]
    demo = out["state"]["demo"]
    assert demo["steps"] == 64 and [r["round"] for r in demo["rounds"]] == [0, 1]
    assert all(r["demo_samples"] > 0 for r in demo["rounds"])
    cfg.total_timesteps = 256
    out = train(cfg, run, resume=True)
    assert len(seen) == 1 and out["state"]["demo"]["steps"] == 64
    # a stop asked for during the stage (Ctrl-C) abandons it with the actor as it was
    model, venv = out["model"], out["venv"]
    before = [p.detach().clone() for p in model.policy.parameters()]
    with pytest.raises(Stopped):
        real(model, venv, cfg, cfg.env, {"total_steps": 256}, print, stop=lambda: True)
    after = list(model.policy.parameters())
    assert all((a == b).all() for a, b in zip(before, after, strict=True))
