"""grasp_eval: one scripted trial end to end (JSON contents) and argument errors (exit 2)."""

from __future__ import annotations

import json

import pytest

from grasp_learning import evaluate, trial


def test_scripted_cube_static_lift(tmp_path, capsys):
    out = tmp_path / "results.json"
    argv = [
        "--policy",
        "scripted",
        "--objects",
        "cube",
        "--tasks",
        "static",
        "--test",
        "lift",
        "--trials",
        "1",
        "--out",
        str(out),
    ]
    assert evaluate.main(argv) == 0
    captured = capsys.readouterr()
    assert "lift %" in captured.out and "static" in captured.out  # the table, on stdout
    assert "[1/1] cube static" in captured.err  # progress, on stderr
    data = json.loads(out.read_text())
    assert data["policy"] == "scripted" and data["tests"] == ["lift"]
    assert [o["name"] for o in data["objects"]] == ["cube"]
    (res,) = data["results"]
    assert set(res) == set(trial.TrialResult.__dataclass_fields__)
    assert res["obj"] == "cube" and res["task"] == "static" and res["test"] == "lift"
    assert res["seed"] == trial.trial_seed("cube", "static", 0)
    assert res["noise"] is False and isinstance(res["success"], bool)
    (summary,) = data["summaries"]
    assert summary["n"] == 1 and summary["success_rate"] == float(res["success"])
    assert data["overall"][0]["objects"] == ["cube"]
    # --first-trial shifts the indices (and so the seeds)
    assert evaluate.main([*argv, "--first-trial", "7"]) == 0
    (res,) = json.loads(out.read_text())["results"]
    assert res["index"] == 7 and res["seed"] == trial.trial_seed("cube", "static", 7)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--tasks", "static,juggle"], "--tasks"),
        (["--policy", "magic"], "--policy"),
        (["--objects", "no_such_mesh.stl"], "--objects"),
        (["--trials", "0"], "--trials"),
        (["--first-trial", "-1"], "--first-trial"),
        (["--noise", "--both"], "--both"),
        (["--test", "squeeze"], "--test"),
        (["--policy", "learned", "--model", "no/such/model"], "--model"),
        (["--out", "/no/such/folder/results.json"], "--out"),
    ],
)
def test_bad_arguments_exit_2(argv, needle, capsys):
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--policy", "scripted", *argv] if "--policy" not in argv else argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert needle in err, err
