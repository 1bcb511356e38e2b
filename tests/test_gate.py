"""The training gate: verdicts from stored trial records, resumable runs, the CLI's exit code."""

from __future__ import annotations

import json

import pytest

from grasp_learning import gate, trial


def _record(cell: str, obj: str, index: int, **kw) -> dict:
    r = trial.TrialResult(
        obj=obj,
        task=cell.split("/")[1],
        index=index,
        seed=0,
        noise=False,
        test=cell.split("/")[2],
        success=kw.get("success", True),
        reason="ok" if kw.get("success", True) else "dropped",
        time_held=10.0,
        clearance=0.1,
        secured_at=1.0,
        failure_at=kw.get("failure_at"),
        recovery_time=kw.get("recovery_time"),
        outer_contact=False,
        reopen_outer_contact=kw.get("reopen_outer_contact"),
        ended_early=None,
        interaction_s=8.0,
    )
    return {"cell": cell, **r.as_dict()}


def test_verdicts_follow_the_lines_thresholds_and_intervals():
    recs = [_record("train/static/lift", "cube", i, success=i < 9) for i in range(10)]  # 90 %
    recs += [_record("test/static/lift", "mug", i, success=i < 8) for i in range(10)]  # 80 %
    # close fingers: 8 of 10 recovered, 5 of them without an outer contact while reopening
    recs += [
        _record(
            "test/close_fingers/lift",
            "mug",
            i,
            failure_at=0.0,
            recovery_time=1.0 if i < 8 else None,
            reopen_outer_contact=i >= 5,
        )
        for i in range(10)
    ]
    # the push: only 5 trials saw it, 3 of them recovered -> 60 % of those with a failure
    recs += [
        _record(
            "test/reactive/lift",
            "mug",
            i,
            failure_at=1.0 if i < 5 else None,
            recovery_time=2.0 if i < 3 else None,
            reopen_outer_contact=False if i < 5 else None,
        )
        for i in range(10)
    ]
    recs += [_record("test/carried/lift", "mug", i, success=i < 5) for i in range(10)]  # 50 %
    v = gate.verdicts(recs)
    by = {x["line"]: x for x in v["lines"]}
    assert by["training objects, static lift"]["pass"] is True  # 90 % on the 90 % line
    assert by["unseen static lift"]["pass"] is False and by["unseen static lift"]["k"] == 8
    assert by["unseen close-fingers recovered"]["value"] == pytest.approx(0.8)
    assert by["unseen push recovered"]["n"] == 5 and by["unseen push recovered"]["pass"] is True
    clean = by["unseen key states recovered without an outer contact while reopening"]
    assert (clean["k"], clean["n"]) == (5, 10) and clean["pass"] is False
    # carried 5/10: Wilson (0.24, 0.76) reaches the reference 0.74 -> not below it
    assert by["unseen carried lift"]["pass"] is True
    assert by["unseen shallow-grasp lift"]["pass"] is None  # not measured
    assert not v["all_pass"] and v["measured"] == 8
    assert v["recovery_time_mean_unseen"] == pytest.approx((8 * 1.0 + 3 * 2.0) / 11)
    assert "not measured" in gate.table(v)


def test_unrecovered_trials_are_split_into_lifted_unsecured_and_not_lifted():
    # close fingers: 4 recovered, 3 lifted without a secured grasp, 3 dropped
    recs = [
        _record(
            "test/close_fingers/lift",
            "mug",
            i,
            failure_at=0.0,
            recovery_time=1.0 if i < 4 else None,
            success=i < 7,
        )
        for i in range(10)
    ]
    # the push reached 2 of 4 trials; the 2 it missed are no recovery trials at all
    recs += [
        _record("test/reactive/lift", "mug", i, failure_at=1.0 if i < 2 else None) for i in range(4)
    ]
    recs += [_record("test/static/lift", "mug", i, success=False) for i in range(3)]
    v = gate.verdicts(recs)
    m = v["recovery_misses"]
    assert set(m) == {"test/close_fingers/lift", "test/reactive/lift"}  # no shallow trials
    assert m["test/close_fingers/lift"] == {
        "failures": 10,
        "recovered": 4,
        "lifted_unsecured": 3,
        "not_lifted": 3,
    }
    assert m["test/reactive/lift"] == {
        "failures": 2,
        "recovered": 0,
        "lifted_unsecured": 2,
        "not_lifted": 0,
    }
    text = gate.table(v)
    assert "close fingers 3 lifted without a secured grasp, 3 not lifted (of 6)" in text
    assert "reactive 2 lifted without a secured grasp, 0 not lifted (of 2)" in text
    assert gate.misses_text({}) == ""


@pytest.mark.slow
def test_a_gate_run_stores_every_trial_and_resumes_without_rerunning(tmp_path, capsys):
    cells = (gate.Cell("train", "static", "lift"),)
    recs = gate.run("", tmp_path, policy="scripted", cells=cells, only=["cube"])
    assert len(recs) == len(trial.GATE_TRAIN)
    assert {r["index"] for r in recs} == set(trial.GATE_TRAIN)
    stored = (tmp_path / "trials.jsonl").read_text()
    assert gate.run("", tmp_path, policy="scripted", cells=cells, only=["cube"]) == recs
    assert (tmp_path / "trials.jsonl").read_text() == stored  # nothing ran twice
    # the store names its gate: another policy, cell set or camera rig is refused
    with pytest.raises(gate.StoreMismatch, match="differs in model, policy, weights_sha256"):
        gate.run("models/ppo_grasp", tmp_path, cells=cells, only=["cube"])
    ident = json.loads((tmp_path / gate.IDENTITY_FILE).read_text())
    (tmp_path / gate.IDENTITY_FILE).write_text(json.dumps({**ident, "cameras": []}))
    with pytest.raises(SystemExit):
        gate.main(["--model", "", "--policy", "scripted", "--out", str(tmp_path)])
    assert "another gate (differs in cells, cameras)" in capsys.readouterr().err  # all CELLS
    (tmp_path / gate.IDENTITY_FILE).unlink()
    with pytest.raises(gate.StoreMismatch, match="unknown origin"):
        gate.run("", tmp_path, policy="scripted", cells=cells, only=["cube"])
    # the CLI reports from the stored trials; a gate with unmeasured lines exits 1
    assert gate.main(["--model", "", "--out", str(tmp_path), "--report-only"]) == 1
    out = json.loads((tmp_path / "gate.json").read_text())
    assert out["measured"] == 1 and out["lines"][0]["n"] == 10
