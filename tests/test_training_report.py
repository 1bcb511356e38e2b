"""docs/training.md is regenerated from stored run logs alone: its figures are the logs'."""

from __future__ import annotations

import json

import pytest

from grasp_learning import gate, training_report, trial
from grasp_learning.train import TrainConfig


def _fake_run(
    folder, seed: int, lifts: list[float], recovered: list[float] | None = None, tol: float = 0.0
) -> None:
    folder.mkdir(parents=True)
    cfg = TrainConfig(seed=seed, total_timesteps=1_000_000, select_tolerance=tol)
    (folder / "config.json").write_text(json.dumps(cfg.to_dict()))
    steps = [250_000 * (i + 1) for i in range(len(lifts))]
    rows = ["steps,wall_s,fps"] + [f"{s},{s / 1000:.1f},1000.0" for s in steps]
    (folder / "progress.csv").write_text("\n".join(rows) + "\n")
    per = json.dumps({"cube": 1.0})
    ev = [f"{s},{s / 1000:.1f},{v:.3f},{per}" for s, v in zip(steps, lifts, strict=True)]
    (folder / "eval.csv").write_text("\n".join(ev) + "\n")
    recovered = recovered or [0.4] * len(steps)
    cf = [f"{s},{s / 1000:.1f},{r:.3f}" for s, r in zip(steps, recovered, strict=True)]
    (folder / "eval_close_fingers.csv").write_text("\n".join(cf) + "\n")


def test_report_reads_every_figure_from_the_stored_runs(tmp_path):
    results, doc = tmp_path / "results", tmp_path / "docs" / "training.md"
    _fake_run(results / "grasp_s1", 1, [0.25, 0.925, 0.85, 0.95])
    _fake_run(results / "grasp_s2", 2, [0.0, 0.5])
    _fake_run(results / "grasp_s3", 3, [0.975, 0.9, 0.95], [0.4, 0.9, 0.6], tol=0.1)
    (results / "grasp_s1" / "gate").mkdir()
    v = gate.verdicts([])
    (results / "grasp_s1" / "gate" / "gate.json").write_text(json.dumps(v))
    text = training_report.report(results, doc)
    assert doc.read_text() == text
    row1 = next(r for r in text.splitlines() if r.startswith("| `grasp_s1`"))
    # best lift 95 % at 1.0M, first 90 % at 0.5M steps (500 s), 4 evaluations, finished
    assert "95.0 % (1.00 M)" in row1 and "0.50 M, 0.14 h" in row1 and "| 4 |" in row1
    assert "0/12 lines" in row1
    # the gated policy, best/, replayed by the trainer's rule: the highest lift without a band
    assert "| 95.0 %, 40.0 % (1.00 M) |" in row1
    # and within a 0.1 band the higher close-fingers recovery, not the highest lift
    row3 = next(r for r in text.splitlines() if r.startswith("| `grasp_s3`"))
    assert "| 97.5 % (0.25 M) | 90.0 %, 90.0 % (0.50 M) |" in row3
    row2 = next(r for r in text.splitlines() if r.startswith("| `grasp_s2`"))
    assert "not gated" in row2 and "50.0 %" in row2
    assert "stopped at 500,000 of its 1,000,000 steps" in text
    assert (doc.parent / "training" / "selection_curves.png").stat().st_size > 10_000


def _curve_records(train_ok: int, unseen_ok: int) -> list[dict]:
    base = {f: None for f in trial.TrialResult.__dataclass_fields__}
    recs = [
        {**base, "cell": "train/static/lift", "success": i < train_ok, "failure_at": None}
        for i in range(10)
    ]
    return recs + [
        {**base, "cell": "test/static/lift", "success": i < unseen_ok, "failure_at": None}
        for i in range(20)
    ]


def test_curve_points_are_collected_and_tabled_by_steps(tmp_path):
    run, results = tmp_path / "runs" / "grasp_s1", tmp_path / "results"
    _fake_run(run, 1, [0.25, 0.925, 0.85, 0.95])
    for steps, ok in ((1_000_000, (9, 15)), (500_000, (3, 4))):
        d = run / "curve" / f"{steps:09d}"
        d.mkdir(parents=True)
        v = gate.verdicts(_curve_records(*ok))
        (d / "gate.json").write_text(json.dumps({**v, "wall_s": 12.0}))
        (d / "trials.jsonl").write_text("{}\n")
    dst = training_report.collect(run, "grasp_s1", results)
    assert sorted(p.name for p in (dst / "curve").iterdir()) == ["000500000", "001000000"]
    text = training_report.report(results, tmp_path / "docs" / "training.md")
    rows = [
        r for r in text.splitlines() if r.startswith("| 0.50 M |") or r.startswith("| 1.00 M |")
    ]
    assert len(rows) == 2 and rows[0].startswith(
        "| 0.50 M | 0.14 h | 30.0 % (3/10) | 20.0 % (4/20)"
    )
    assert rows[1].startswith("| 1.00 M | 0.28 h | 90.0 % (9/10) | 75.0 % (15/20) | - |")


def test_collect_copies_the_small_logs_and_refuses_a_folder_without_them(tmp_path):
    run = tmp_path / "runs" / "grasp_s3"
    _fake_run(run, 3, [0.5])
    (run / "checkpoint.pt").write_bytes(b"x" * 100)
    dst = training_report.collect(run, "grasp_s3", tmp_path / "results")
    assert sorted(p.name for p in dst.iterdir()) == sorted(
        ["config.json", "progress.csv", "eval.csv", "eval_close_fingers.csv"]
    )
    try:
        training_report.collect(tmp_path, "x", tmp_path / "results")
    except SystemExit as e:
        assert "no progress.csv" in str(e)
    else:
        raise AssertionError("collect accepted a folder without progress.csv")


def test_ship_decision_comes_from_the_stored_gates(tmp_path):
    results, doc = tmp_path / "results", tmp_path / "docs" / "training.md"
    _fake_run(results / "grasp_s1", 1, [0.25, 0.95])
    from grasp_learning.train import RECIPE

    recipe = TrainConfig.from_file(RECIPE).to_dict()  # a run of today's recipe
    (results / "grasp_s1" / "config.json").write_text(json.dumps({**recipe, "seed": 1}))
    (results / "grasp_s1" / "gate").mkdir()
    seed = gate.verdicts(_curve_records(10, 17))  # 2 lines measured and passed, 10 not
    (results / "grasp_s1" / "gate" / "gate.json").write_text(json.dumps(seed))
    shipped = tmp_path / "results" / "ppo_grasp" / "gate"
    shipped.mkdir(parents=True)
    (shipped / "gate.json").write_text(json.dumps(gate.verdicts(_curve_records(10, 10))))
    text = training_report.report(results, doc)
    assert "## The shipped policy on the same gate" in text
    assert "`models/ppo_grasp` stays**: no seed of the recipe passes the gate (the best, " in text
    assert "`grasp_s1`, passes 2 of 12 lines; the shipped policy 1; the two not both cast" in text
    assert "its camera rig **not recorded**" in text  # neither gate names its rig


def test_gates_of_another_camera_rig_are_named_and_never_compared(tmp_path):
    """A gate names its rig (identity.json); a seed that passes is not weighed against a
    shipped gate cast from another rig, and the report says so."""
    from grasp_learning.train import RECIPE
    from grasp_sim_node.cameras import rig_record

    results, doc = tmp_path / "results", tmp_path / "docs" / "training.md"
    _fake_run(results / "grasp_s1", 1, [0.25, 0.95])
    recipe = TrainConfig.from_file(RECIPE).to_dict()
    (results / "grasp_s1" / "config.json").write_text(json.dumps({**recipe, "seed": 1}))
    seed_gate = results / "grasp_s1" / "gate"
    seed_gate.mkdir()
    (seed_gate / "gate.json").write_text(
        json.dumps({**gate.verdicts(_curve_records(10, 17)), "all_pass": True})
    )
    (seed_gate / gate.IDENTITY_FILE).write_text(json.dumps({"cameras": rig_record()}))
    shipped = results / "ppo_grasp" / "gate"
    shipped.mkdir(parents=True)
    (shipped / "gate.json").write_text(json.dumps(gate.verdicts(_curve_records(10, 10))))
    old_rig = [{**c, "pos": [0.75, 0.45, 0.55]} for c in rig_record()]
    (shipped / gate.IDENTITY_FILE).write_text(json.dumps({"cameras": old_rig}))
    text = training_report.report(results, doc)
    assert "- the gate: cast from this tree's camera rig" in text
    assert "results/ppo_grasp/gate`), cast from **another camera rig** than this tree's:" in text
    assert "**Ship decision pending**" in text and "replaces" not in text
    (shipped / gate.IDENTITY_FILE).write_text(json.dumps({"cameras": rig_record()}))
    text = training_report.report(results, doc)
    assert "**Ship decision: `grasp_s1`**" in text and "pending" not in text


def test_a_gate_stored_before_the_misses_field_gets_them_from_its_trials(tmp_path):
    folder = tmp_path / "gate"
    folder.mkdir()
    base = {f: None for f in trial.TrialResult.__dataclass_fields__}
    recs = [
        {**base, "cell": "test/shallow_grasp/lift", "success": i < 3, "failure_at": 0.0}
        for i in range(5)
    ]
    old = gate.verdicts(recs)
    del old["recovery_misses"]
    (folder / "gate.json").write_text(json.dumps(old))
    assert "recovery_misses" not in training_report.read_gate(folder)  # no trials stored
    (folder / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    m = training_report.read_gate(folder)["recovery_misses"]
    assert m == {
        "test/shallow_grasp/lift": {
            "failures": 5,
            "recovered": 0,
            "lifted_unsecured": 3,
            "not_lifted": 2,
        }
    }
    assert "shallow grasp 3 lifted without a secured grasp" in gate.table(
        training_report.read_gate(folder)
    )
    assert training_report.read_gate(tmp_path / "none") is None


def test_a_collected_note_is_kept_by_the_next_collect_and_printed(tmp_path):
    run, results = tmp_path / "runs" / "grasp_s4", tmp_path / "results"
    _fake_run(run, 4, [0.5, 0.9])
    (run / "run.json").write_text(json.dumps({"argv": ["grasp_train", "--seed", "4"]}))
    training_report.collect(run, "grasp_s4", results, note="a probe ran beside it")
    training_report.collect(run, "grasp_s4", results)  # again, after a curve point, no note
    info = json.loads((results / "grasp_s4" / "run.json").read_text())
    assert info["note"] == "a probe ran beside it" and info["argv"][-1] == "4"
    text = training_report.report(results, tmp_path / "training.md")
    assert "- a probe ran beside it" in text
    training_report.collect(run, "grasp_s4", results, note="nothing beside it")
    assert "nothing beside it" in (results / "grasp_s4" / "run.json").read_text()


def test_the_command_is_shown_without_a_machines_paths():
    argv = [
        "grasp_train",
        "--config",
        "/work/wt/configs/grasp.json",
        "--run",
        "/work/main/runs/grasp_s1",
    ]
    shown = training_report.shown_command([*argv, "--seed", "1", "--note", "/tmp/x"])
    assert shown == (
        "grasp_train --config configs/grasp.json --run runs/grasp_s1 --seed 1 --note /tmp/x"
    )


def test_training_speed_is_read_from_the_stored_benchmark(tmp_path):
    """The benchmark's figures, its stages of one update cost included, as stored."""
    results, doc = tmp_path / "results", tmp_path / "docs" / "training.md"
    results.mkdir()
    bench = {
        "training": [900.0, 1000.0, 1100.0],
        "env_best_two_workers": [1400.0, 1500.0, 1600.0],
        "ratio": 1000.0 / 1500.0,
        "eval_share": 0.04,
        "machine": {"cpu": "AMD EPYC"},
        "probe_before_text": "probe A",
        "probe_after_text": "probe B",
        "stages": [
            {"share": 1 / 3, "batch_size": 256, "n_epochs": 5},
            {"share": 2 / 3, "batch_size": 512, "n_epochs": 5},
        ],
        "training_stages": [
            [{"rate": 800.0 + 10 * r, "update_share": 0.25}, {"rate": 1100.0, "update_share": 0.1}]
            for r in range(3)
        ],
    }
    (results / "train_throughput.json").write_text(json.dumps(bench))
    text = training_report.report(results, doc)
    assert "training 1000 env steps/s against the env's best two-worker rate 1500 (ratio" in text
    assert "0.67, goal >= 0.80); evaluation 4.0 % of the wall time" in text
    assert "| batch_size 256, n_epochs 5 | 33 % | 810 | 25 % |" in text
    assert "| batch_size 512, n_epochs 5 | 67 % | 1100 | 10 % |" in text


def test_collect_refuses_to_mix_another_runs_results(tmp_path):
    """A results folder holding another run (its first start differs) is not collected into:
    the old run's gate and curve points would stand beside the new one's."""
    run, results = tmp_path / "runs" / "grasp_s5", tmp_path / "results"
    _fake_run(run, 5, [0.5])
    start = {"started": "2026-12-25T11:33:47Z", "git_commit": "690f483"}
    (run / "run.json").write_text(json.dumps({"starts": [start]}))
    training_report.collect(run, "grasp_s5", results)
    training_report.collect(run, "grasp_s5", results)  # the same run again: fine
    (run / "run.json").write_text(json.dumps({"starts": [{**start, "started": "later"}]}))
    with pytest.raises(
        SystemExit, match="holds another run .started 2026-12-25T11:33:47Z at 690f483"
    ):
        training_report.collect(run, "grasp_s5", results)
    assert json.loads((results / "grasp_s5" / "run.json").read_text())["starts"][0] == start
