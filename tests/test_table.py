"""grasp_table / grasp_report: the trial index ranges, a CI-sized table that resumes, and a
report whose structure is checked and whose every figure comes from the stored results."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from grasp_learning import report, table, trial
from grasp_policy_node.baseline import BaselineController, BaselineParams
from grasp_policy_node.policy import weights_sha256
from grasp_sim_node.cameras import rig_record

ROWS = "static,baseline_restart_reactive"
OBJECT = "cube"


def test_trial_ranges_are_disjoint_and_named():
    seen: set[int] = set()
    for name, r in trial.RANGES.items():
        assert not seen & set(r), f"{name} overlaps another range"
        seen |= set(r)
    assert trial.TABLE == range(30, 40) and trial.GATE_UNSEEN == range(20, 30)
    assert trial.SELECTION_KEY_STATES == range(100, 105) and trial.CURVE == range(50, 60)


def test_wilson_interval():
    assert report.wilson(0, 10)[0] == 0.0
    assert report.wilson(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)
    assert report.wilson(10, 10)[0] == pytest.approx(0.7225, abs=1e-4)
    lo, hi = report.wilson(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))


def test_old_results_load_without_the_new_fields():
    d = {f: None for f in trial.TrialResult.__dataclass_fields__}
    del d["ground_travel"], d["first_contact_at"]
    r = trial.TrialResult.from_dict({**d, "something_else": 1})
    assert r.ground_travel is None and r.first_contact_at is None


def test_restarting_baseline_reopens_backs_off_and_approaches_again():
    p = BaselineParams(restart=True, fail_steps=2, backoff_steps=3)
    ctl = BaselineController(1, p)
    centroid, seen = np.array([[0.05, 0.0, 0.0]]), np.array([True])
    q_closed, q_open = np.full((1, 8), 1.2), np.zeros((1, 8))
    ctl.act(centroid, seen, np.array([0.01]), q_open)  # close to the object: closing
    assert ctl.closing[0]
    for _ in range(2):  # the object has left the hand for fail_steps steps
        v, f = ctl.act(centroid, seen, np.array([0.2]), q_closed)
    assert ctl.restarts[0] == 1 and not ctl.closing[0]
    assert v[0, 0] == -p.backoff_speed and (f[0, 1:] == 0.0).all()  # reopen and back off
    for _ in range(2):
        v, _ = ctl.act(centroid, seen, np.array([0.2]), q_closed)
    v, _ = ctl.act(centroid, seen, np.array([0.2]), q_closed)  # backed off; fingers not open
    assert (v == 0.0).all() and ctl.reopening[0]
    v, _ = ctl.act(centroid, seen, np.array([0.2]), q_open)  # open: the approach again
    assert not ctl.reopening[0] and v[0, 0] > 0.0
    plain = BaselineController(1, BaselineParams())
    plain.act(centroid, seen, np.array([0.01]), q_open)
    plain.act(centroid, seen, np.array([0.2]), q_closed)
    plain.act(centroid, seen, np.array([0.2]), q_closed)
    assert plain.closing[0] and plain.restarts[0] == 0  # the plain baseline never restarts


def test_reopen_first_backs_off_from_a_key_state_start_before_the_approach():
    """An episode that starts with curled fingers: with `reopen_first` the restarting baseline
    opens them while backing off, waits until they are open, then approaches; without it, it
    drives at the object at once while they open. Curled fingers later in an episode, with
    nothing grasped, are opened on the way."""
    p = BaselineParams(restart=True, reopen_first=True, backoff_steps=2)
    centroid, seen, far = np.array([[0.1, 0.0, 0.0]]), np.array([True]), np.array([0.08])
    q_curled, q_open = np.full((1, 8), 1.2), np.zeros((1, 8))
    ctl = BaselineController(1, p)
    for _ in range(2):
        v, f = ctl.act(centroid, seen, far, q_curled)
        assert v[0, 0] == -p.backoff_speed and (f[0, 1:] == 0.0).all()
    v, _ = ctl.act(centroid, seen, far, q_curled)  # backed off, fingers still curled: wait
    assert (v == 0.0).all() and ctl.reopening[0] and ctl.restarts[0] == 1
    v, _ = ctl.act(centroid, seen, far, q_open)
    assert v[0, 0] > 0.0 and not ctl.reopening[0]
    for _ in range(3):  # open and approaching: no second restart
        ctl.act(centroid, seen, far, q_open)
    assert ctl.restarts[0] == 1
    v, f = ctl.act(centroid, seen, far, q_curled)  # curled mid-approach: open on the way
    assert v[0, 0] > 0.0 and (f[0, 1:] == 0.0).all() and ctl.restarts[0] == 1
    ctl.reset(np.array([0]))  # a new episode that starts curled: a restart again
    v, _ = ctl.act(centroid, seen, far, q_curled)
    assert v[0, 0] == -p.backoff_speed and ctl.restarts[0] == 1
    for params in (BaselineParams(restart=True), BaselineParams(reopen_first=True)):
        v, f = BaselineController(1, params).act(centroid, seen, far, q_curled)
        assert v[0, 0] > 0.0 and (f[0, 1:] == 0.0).all()  # drives at it while opening


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """A quick table: 2 rows x 2 noise x 2 tests on one object, 1 trial per cell, run,
    interrupted (its last two jobs' records removed) and resumed."""
    out = tmp_path_factory.mktemp("table")
    argv = ["--quick", "--objects", OBJECT, "--rows", ROWS, "--out", str(out)]
    argv += ["--workers", "1", "--probe-repeats", "2", "--stack-trials", "0"]
    assert table.main(argv) == 0
    lines = (out / table.TRIALS_FILE).read_text().splitlines()
    assert len(lines) == 8
    (out / table.TRIALS_FILE).write_text("\n".join(lines[:-2]) + "\n" + lines[-2][:20])
    assert table.main(argv) == 0  # resumes: runs the two missing jobs only
    return out, argv, lines


def _records(out) -> list[dict]:
    return report.load(out)[1]


def test_quick_table_resumes_and_stores_every_trial(quick):
    out, argv, first = quick
    meta = json.loads((out / table.RUN_FILE).read_text())
    assert [s["jobs"] for s in meta["sessions"]] == [8, 2]
    assert meta["identity"]["indices"] == [trial.TABLE[0]]
    recs = _records(out)
    assert len(recs) == 8
    keys = {(r["row"], r["noise"], r["test"]) for r in recs}
    assert len(keys) == 8
    for r in recs:
        assert r["seed"] == trial.trial_seed(r["obj"], r["task"], r["index"])
        assert set(r) >= {"seed", "obj", "success", "reason", "ground_travel", "row"}
    rerun = {
        json.loads(line)["row"]
        + str(json.loads(line)["noise"])
        + json.loads(line)["test"]: json.loads(line)
        for line in first
    }
    for r in recs:  # the resumed jobs reproduce the interrupted run's trials
        old = rerun[r["row"] + str(r["noise"]) + r["test"]]
        assert {k: v for k, v in r.items() if k != "job_s"} == {
            k: v for k, v in old.items() if k != "job_s"
        }
    s = meta["sessions"][0]
    assert s["machine"]["cpu"] and "one_core_us" in s["probe"] and s["git"]["commit"]
    assert table.main(argv) == 0  # nothing left to run: no new session
    assert len(json.loads((out / table.RUN_FILE).read_text())["sessions"]) == 2


def test_other_table_in_the_same_folder_is_refused(quick, capsys):
    out, argv, _ = quick
    with pytest.raises(SystemExit):
        table.main([a if a != ROWS else "static" for a in argv])
    assert "another table" in capsys.readouterr().err


def test_a_table_of_another_camera_rig_is_refused(quick, tmp_path, capsys):
    """The rig is part of a table's identity: trials cast from other cameras never mix."""
    out, argv, _ = quick
    other = tmp_path / "other_rig"
    other.mkdir()
    meta = json.loads((out / table.RUN_FILE).read_text())
    assert meta["identity"]["cameras"] == rig_record()
    meta["identity"]["cameras"][0]["pos"] = [0.75, 0.45, 0.55]
    (other / table.RUN_FILE).write_text(json.dumps(meta))
    with pytest.raises(SystemExit):
        table.main([str(other) if a == str(out) else a for a in argv])
    assert "differs in cameras" in capsys.readouterr().err


def test_a_table_of_other_weights_in_the_same_folder_is_refused(quick, tmp_path, capsys):
    """A policy retrained into the same model folder is another table: its weights' hash is
    part of the identity, not only the folder's path."""
    out, argv, _ = quick
    other = tmp_path / "retrained"
    other.mkdir()
    meta = json.loads((out / table.RUN_FILE).read_text())
    assert meta["identity"]["weights_sha256"] == weights_sha256("models/ppo_grasp")
    meta["identity"]["weights_sha256"] = "0" * 64
    (other / table.RUN_FILE).write_text(json.dumps(meta))
    with pytest.raises(SystemExit):
        table.main([str(other) if a == str(out) else a for a in argv])
    assert "differs in weights_sha256" in capsys.readouterr().err


def _table_rows(md: str) -> dict[tuple[str, str], list[str]]:
    sec = md.split("## Table I", 1)[1].split("## ", 1)[0]
    rows = {}
    for line in sec.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 7 and cells[1] in ("noise-free", "noisy"):
            rows[(cells[0], cells[1])] = cells
    return rows


def _expected(recs: list[dict], row: str, noise: bool, test: str) -> str:
    sel = [r for r in recs if (r["row"], r["noise"], r["test"]) == (row, noise, test)]
    k, n = sum(r["success"] for r in sel), len(sel)
    lo, hi = report.wilson(k, n)
    return f"{round(100 * k / n)} [{round(100 * lo)}-{round(100 * hi)}] (n={n})"


def _check_numbers(md: str, recs: list[dict]) -> None:
    rows = _table_rows(md)
    assert len(rows) == 4
    for name in ROWS.split(","):
        label = table.ROW_BY_NAME[name].label
        for noise in (False, True):
            cells = rows[(label, "noisy" if noise else "noise-free")]
            assert cells[2] == _expected(recs, name, noise, "lift")
            assert cells[3] == _expected(recs, name, noise, "shake")
            lift = [
                r
                for r in recs
                if (r["row"], r["noise"], r["test"]) == (name, noise, "lift")
                and r["ground_travel"] is not None
            ]
            want = "-" if not lift else f"{100 * np.median([r['ground_travel'] for r in lift]):.1f}"
            assert cells[5] == want
            rec = [
                r["recovery_time"]
                for r in recs
                if (r["row"], r["noise"], r["test"]) == (name, noise, "lift")
                and r["recovery_time"] is not None
            ]
            if rec:
                assert cells[4].startswith(f"{np.median(rec):.2f} / {np.mean(rec):.2f}")
    paper = report.PAPER_TABLE_I["Static Object"]
    assert rows[("Static", "noise-free")][6] == f"{paper['clean'][0]} / {paper['clean'][1]} / -"


def test_report_structure_and_numbers_from_the_stored_results(quick, tmp_path):
    out, _, _ = quick
    doc = tmp_path / "results.md"
    assert report.main(["--results", str(out), "--out", str(doc)]) == 0
    md = doc.read_text()
    for head in (
        "# Results",
        "## Table I",
        "## Goals",
        "## Per object",
        "## Failure reasons",
        "## How it was run",
        "## Figures",
        "## Closing note",
    ):
        assert head in md, head
    meta = json.loads((out / table.RUN_FILE).read_text())
    assert meta["command"] in md and meta["sessions"][0]["git"]["commit"] in md
    assert meta["sessions"][0]["machine"]["cpu"] in md and "machine probe" in md
    assert "Quick mode" in md and f"indices {trial.TABLE[0]}-{trial.TABLE[0]}" in md
    recs = _records(out)
    _check_numbers(md, recs)
    # every checked goal is marked; the ones without rows are "not measured"
    goals = md.split("## Goals", 1)[1].split("## ", 1)[0]
    marks = re.findall(r"\| (met|short|not measured) \|", goals)
    assert len(marks) == len(report.goal_checks(report.cells(recs)))
    # the same report from altered stored results: its figures follow the records
    altered = tmp_path / "altered"
    altered.mkdir()
    (altered / table.RUN_FILE).write_text((out / table.RUN_FILE).read_text())
    flipped = []
    for r in recs:
        r = {**r, "success": not r["success"], "ground_travel": 0.123 + r["index"]}
        flipped.append(json.dumps(r))
    (altered / table.TRIALS_FILE).write_text("\n".join(flipped) + "\n")
    doc2 = tmp_path / "altered.md"
    assert report.main(["--results", str(altered), "--out", str(doc2)]) == 0
    md2 = doc2.read_text()
    _check_numbers(md2, _records(altered))
    assert md2 != md
    # the recipe's seeds (here the same stored table twice): mean and range beside the shipped
    doc3 = tmp_path / "seeds.md"
    argv = ["--results", str(out), "--out", str(doc3), "--seed-results", str(out), str(out)]
    assert report.main(argv) == 0
    seeds = doc3.read_text().split("## Trained seeds", 1)[1].split("## ", 1)[0]
    lift = _expected(recs, "static", False, "lift").split()[0]
    assert f"| Static | lift % | {lift} | {lift} ({lift}-{lift}), 2 seed(s) |" in seeds
    headline = report.headline(*report.load(out))
    assert "lift %" in headline and "docs/results.md" in headline


def test_figures_from_a_stored_trial(quick, tmp_path):
    """Fig. 6 (a replayed static trial's log) and Fig. 9 (noisy clouds); the report links them."""
    out, _, _ = quick
    doc = tmp_path / "results.md"
    argv = ["--results", str(out), "--out", str(doc), "--figures", "--only", "fig6,fig9"]
    assert report.main(argv) == 0
    md = doc.read_text()
    for key in ("fig6", "fig9"):
        fname = report.FIGURES[key][0]
        assert (tmp_path / report.FIGURES_DIR / fname).stat().st_size > 10_000
        assert f"]({report.FIGURES_DIR}/{fname})" in md
    assert "not rendered" in md  # the others


def test_stack_rows_are_reported_beside_their_offline_lift_trials():
    """Each stack trial meets the offline lift trial of the same row, object and index, though
    a shake trial with the same key is stored after it."""

    def rec(row: str, index: int, test: str, success: bool, noise: bool = False) -> dict:
        return {
            "row": row,
            "obj": OBJECT,
            "task": "static",
            "index": index,
            "noise": noise,
            "test": test,
            "success": success,
            "reason": "ok" if success else "dropped",
            "recovery_time": None,
            "failure_at": None,
            "ground_travel": None,
        }

    records = [
        rec("static", 30, "lift", True),
        rec("static", 30, "shake", False),
        rec("static", 31, "lift", False),
        rec("static", 31, "shake", False),
        rec("static", 30, "lift", False, noise=True),
        rec("stack_static", 30, "lift", True),
        rec("stack_static", 31, "lift", True),
    ]
    line = next(x for x in report.stack_lines(records) if x.startswith("| Static, node stack"))
    cols = [c.strip() for c in line.strip("|").split("|")]
    assert cols[1] == "2" and cols[2].startswith("100 ") and cols[3].startswith("50 "), cols
    assert cols[-1] == "1 of 2", cols


@pytest.mark.slow
def test_stack_rows_run_the_offline_trials_through_the_nodes(tmp_path, monkeypatch):
    """--stack-trials: the Static and Reactive rows' first trial again through the three nodes
    (same object, index and seed), stored as their own rows and reported beside them."""
    from ros_domain import set_ros_domain

    set_ros_domain(monkeypatch, 95)
    out = tmp_path / "table"
    argv = ["--quick", "--objects", OBJECT, "--rows", "static,reactive", "--out", str(out)]
    argv += ["--workers", "1", "--probe-repeats", "2", "--noise", "off", "--tests", "lift"]
    assert table.main(argv) == 0
    recs = _records(out)
    stack = {r["row"]: r for r in recs if r["row"] in table.STACK_ROW_BY_NAME}
    assert set(stack) == {"stack_static", "stack_reactive"}
    for name, r in stack.items():
        twin = next(o for o in recs if o["row"] == table.STACK_OF[name])
        assert (r["obj"], r["index"], r["seed"], r["task"]) == (
            twin["obj"],
            twin["index"],
            twin["seed"],
            twin["task"],
        )
        assert r["interaction_s"] == pytest.approx(8.0) and isinstance(r["success"], bool)
    assert stack["stack_reactive"]["disturbances"] in (0, 1)
    assert table.main(argv) == 0  # stored: nothing runs again
    assert len(_records(out)) == len(recs)
    doc = tmp_path / "results.md"
    assert report.main(["--results", str(out), "--out", str(doc)]) == 0
    text = doc.read_text()
    assert "## Through the node stack" in text and "Reactive (push), node stack" in text
