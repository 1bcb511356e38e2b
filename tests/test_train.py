"""PPO end to end at CI size: env, update, checkpoint, resume, export, reload for inference."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from grasp_learning.train import TrainConfig, main, train
from grasp_msgs_py import obs_layout
from grasp_msgs_py.actions import ActionScale
from grasp_policy_node.policy import LearnedPolicy, PolicyLoadError, action_mismatches

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.json"
SHIPPED = ROOT / "models" / "ppo_grasp"


@pytest.mark.slow
def test_two_iterations_checkpoint_resume_export(tmp_path):
    run = tmp_path / "run"
    cfg = TrainConfig.from_file(SMOKE)
    out = train(cfg, run)
    assert out["model"].num_timesteps == cfg.total_timesteps
    assert (run / "checkpoint.pt").exists() and (run / "progress.csv").exists()
    rows = (run / "progress.csv").read_text().splitlines()
    assert rows[0].startswith("steps,") and "r/reach" in rows[0] and len(rows) == 3
    assert (run / "best" / "policy.safetensors").exists()
    # resume: picks up the step count and trains the rest
    cfg.total_timesteps = 192
    out2 = train(cfg, run, resume=True)
    assert out2["model"].num_timesteps == 192
    np.testing.assert_array_equal(out2["venv"].obs_rms.count > 0, True)
    # export through the CLI and reload with the inference class (torch + numpy only)
    dst = tmp_path / "model"
    assert (
        main(
            [
                "--config",
                str(SMOKE),
                "--run",
                str(run),
                "--resume",
                "--total-timesteps",
                "192",
                "--export",
                str(dst),
            ]
        )
        == 0
    )
    policy = LearnedPolicy(dst)
    a = policy(np.zeros((3, obs_layout.SIZE)))
    assert a.shape == (3, 7) and np.all(np.abs(a) <= 1.0)
    card = json.loads((dst / "policy.json").read_text())
    assert card["obs_layout_version"] == obs_layout.VERSION and card["total_steps"] > 0
    # grasp_eval --record writes its summary into the card (the same command replaces it)
    from grasp_learning import evaluate

    argv = ["--policy", "learned", "--model", str(dst), "--objects", "cube", "--trials", "1"]
    for _ in range(2):
        assert evaluate.main([*argv, "--record"]) == 0
    card = json.loads((dst / "policy.json").read_text())
    (entry,) = card["evaluations"].values()
    assert entry["command"] == "grasp_eval " + " ".join(argv)
    assert entry["overall"][0]["objects"] == ["cube"] and entry["overall"][0]["n"] == 1
    LearnedPolicy(dst)  # still loads
    with pytest.raises(SystemExit):
        evaluate.main(["--policy", "scripted", "--objects", "cube", "--record"])


@pytest.mark.slow
def test_resume_on_another_task_restarts_selection_and_evaluates_the_base_objects(
    tmp_path, monkeypatch
):
    """Resuming with scaled variants added: they train, only the base object is evaluated."""
    from grasp_learning import trial

    run_trials, calls = trial.run_trials, []

    def spy(policy, spec, task, indices, **kw):
        res = run_trials(policy, spec, task, indices, **kw)
        calls.append((spec.name, task, list(indices), res))
        return res

    monkeypatch.setattr(trial, "run_trials", spy)
    run = tmp_path / "run"
    cfg = TrainConfig.from_file(SMOKE)
    out = train(cfg, run)
    out["state"]["best_lift"] = 2.0  # a best no new evaluation can beat, as if from another task
    from grasp_learning.train import save_checkpoint

    save_checkpoint(run / "checkpoint.pt", out["model"], out["venv"], out["state"])
    cfg.env.objects = ("cube", "cube@1.3x0.7x1.5")
    cfg.total_timesteps = 192
    cfg.eval_key_trials = 1  # and close-fingers recovery joins the evaluation
    out2 = train(cfg, run, resume=True)
    ev = out2["state"]["evals"][-1]
    assert ev["steps"] > 128 and list(ev["per_object"]) == ["cube"]
    # the selection's recovery: the trial runner's summary of the base object's key trials only
    name, task, indices, res = calls[-1]
    assert (name, task, len(indices)) == ("cube", "close_fingers", 1)
    assert ev["close_fingers_recovered"] == trial.summarize(res)["recovered_fraction"]
    row = (run / "eval_close_fingers.csv").read_text().splitlines()[-1].split(",")
    assert int(row[0]) == ev["steps"] and float(row[2]) == ev["close_fingers_recovered"]
    assert out2["state"]["best_lift"] == ev["lift_success"]  # selection started afresh
    assert json.loads((run / "best" / "policy.json").read_text())["training_eval"] == ev


@pytest.mark.slow
def test_init_actor_warm_starts_once_from_a_shipped_policy(tmp_path):
    """--init-actor: the shipped actor and observation statistics replace the checkpoint's (its
    critic stays); a later resume of the same run does not load them again."""
    from safetensors.numpy import load_file

    from grasp_learning.export import actor_tensors

    cfg = TrainConfig.from_file(SMOKE)
    train(cfg, tmp_path / "a")
    shipped = load_file(str(tmp_path / "a" / "best" / "policy.safetensors"))
    cfg.seed = 2
    train(cfg, tmp_path / "b")
    with pytest.raises(SystemExit, match="needs --resume"):
        train(cfg, tmp_path / "b", init_actor=tmp_path / "a" / "best")
    import torch

    critic = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=True)["policy"]
    for total, expect_copy in ((128, True), (192, False)):
        cfg.total_timesteps = total
        out = train(cfg, tmp_path / "b", resume=True, init_actor=tmp_path / "a" / "best")
        got = {
            k: v.numpy()
            for k, v in actor_tensors(
                out["model"], out["venv"].obs_rms.mean, out["venv"].obs_rms.var
            ).items()
        }
        same = all(np.array_equal(got[k], shipped[k]) for k in shipped)
        assert same == expect_copy  # the first: nothing trained after the copy (128 reached)
        assert out["state"]["init_actor"] == {
            "from": str(tmp_path / "a" / "best"),
            "steps": 128,
            "run": str(tmp_path / "b"),
        }
        if expect_copy:
            vf = out["model"].policy.value_net.weight.detach()
            assert torch.equal(vf, critic["value_net.weight"])  # run b's own critic
    # a continuation in another run directory from b's checkpoint: applied there again
    (tmp_path / "c").mkdir()
    for f in ("checkpoint.pt", "config.json"):
        (tmp_path / "c" / f).write_bytes((tmp_path / "b" / f).read_bytes())
    out = train(cfg, tmp_path / "c", resume=True, init_actor=tmp_path / "a" / "best")
    got = actor_tensors(out["model"], out["venv"].obs_rms.mean, out["venv"].obs_rms.var)
    assert all(np.array_equal(got[k].numpy(), shipped[k]) for k in shipped)
    assert out["state"]["init_actor"]["run"] == str(tmp_path / "c")
    bad = tmp_path / "bad"
    bad.mkdir()
    with pytest.raises(SystemExit, match="init-actor"):
        train(cfg, tmp_path / "a", resume=True, init_actor=bad)


@pytest.mark.slow
def test_loading_refuses_a_layout_mismatch_and_corrupt_files(tmp_path):
    run = tmp_path / "run"
    train(TrainConfig.from_file(SMOKE), run)
    model = run / "best"
    card = json.loads((model / "policy.json").read_text())
    card["obs_layout_version"] = "grasp-obs-v0"
    (model / "policy.json").write_text(json.dumps(card))
    with pytest.raises(PolicyLoadError, match="does not match"):
        LearnedPolicy(model)
    card["obs_layout_version"] = obs_layout.VERSION
    (model / "policy.json").write_text(json.dumps(card))
    (model / "policy.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(PolicyLoadError, match="policy.safetensors"):
        LearnedPolicy(model)
    (model / "policy.json").write_text("{")
    with pytest.raises(PolicyLoadError, match="policy.json"):
        LearnedPolicy(model)


def test_bad_config_file_names_itself(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"n_envz": 3}')
    with pytest.raises(SystemExit, match="bad.json"):
        TrainConfig.from_file(bad)


@pytest.mark.skipif(not SHIPPED.exists(), reason="no committed policy in models/ppo_grasp yet")
def test_committed_policy_matches_the_current_layout():
    card = json.loads((SHIPPED / "policy.json").read_text())
    assert card["obs_layout_version"] == obs_layout.VERSION
    assert card["obs_layout"] == json.loads(json.dumps(obs_layout.describe()))
    for key in ("config", "total_steps", "wall_s", "git_commit", "evaluations"):
        assert key in card
    # the gate's figures (grasp_eval --record): training objects and the unseen set; each is the
    # share of successes among the trial records committed under the command's --out
    evals = card["evaluations"].values()
    for objects in ("train", "test"):
        (ev,) = [
            e
            for e in evals
            if f"--objects {objects} --tasks static --trials 10 --out" in e["command"]
            and "--first-trial" not in e["command"]
        ]
        assert ev["overall"][0]["n"] == (40 if objects == "train" else 140)
        out = json.loads((ROOT / ev["command"].split("--out ")[1].split()[0]).read_text())
        records = out["results"]
        assert len(records) == ev["overall"][0]["n"]
        wins = sum(r["success"] for r in records)
        assert ev["overall"][0]["success_rate"] == pytest.approx(wins / len(records))
        assert out["overall"] == ev["overall"]
    policy = LearnedPolicy(SHIPPED)
    assert policy(np.zeros((1, obs_layout.SIZE))).shape == (1, 7)
    # the stack's simulator applies the action mapping the policy was trained with
    assert action_mismatches(card) == []


def test_action_mismatches_name_the_field():
    """A card trained with finger 3's old range (the joint limit) differs from the contract's."""
    old = {"config": {"env": {"action": {"v": 0.35, "f3_max": 2.443460952792061}}}}
    (diff,) = action_mismatches(old)
    assert diff.startswith("f3_max: trained 2.44") and "here 1.4" in diff
    assert action_mismatches({}) == [] and action_mismatches({"config": {"env": {}}}) == []
    assert action_mismatches(old, ActionScale(f3_max=2.443460952792061)) == []
    (bad,) = action_mismatches({"config": {"env": {"action": {"v": "fast"}}}})
    assert bad.startswith("v: the card says 'fast'")


def test_resumed_progress_csv_gains_new_columns(tmp_path):
    """A run resumed by a version that logs another reward term keeps its old rows."""
    from grasp_learning.train import _extend_columns

    path = tmp_path / "progress.csv"
    path.write_text("steps,r/reach\n100,0.5\n200,0.6\n")
    _extend_columns(path, ["steps", "r/reach", "r/carried"])
    assert path.read_text().splitlines() == ["steps,r/reach,r/carried", "100,0.5,", "200,0.6,"]
    with pytest.raises(SystemExit, match="r/reach"):
        _extend_columns(path, ["steps", "r/carried"])
