"""grasp_study: rows derived by one switch, marks from Wilson intervals, the report, and the
Ray layer on a tiny budget (killed once, resumed: only the unfinished run runs again)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from grasp_learning import study, trial
from grasp_learning.config import EXTRA_REWARD_SCALES, PAPER_REWARD_SCALES
from grasp_learning.train import TrainConfig

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "configs" / "grasp.json"
SMOKE = ROOT / "configs" / "smoke.json"


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and k != "schedule":
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def _changes(a: dict, b: dict) -> set[str]:
    fa, fb = _flat(a), _flat(b)
    return {k for k in fa if fa[k] != fb[k]}


def test_rows_derive_from_the_recipe_by_one_switch():
    recipe = study.load_recipe(RECIPE)
    budget = study.study_budget(recipe)
    assert budget == min(3_000_000, recipe["total_timesteps"])
    base = study.derive(recipe, "complete", 1, budget)
    assert base["total_timesteps"] == budget and base["seed"] == 1
    assert _changes(recipe, base) <= {"total_timesteps", "seed"}
    no_keys = study.derive(recipe, "no_key_states", 1, budget)
    scheduled = [
        k for k in recipe.get("schedule") or {} if k.startswith("env.p_") and "push" not in k
    ]
    assert _changes(base, no_keys) == {
        "env.p_close_fingers",
        "env.p_shallow_grasp",
        *(["demo_at"] if recipe.get("demo_at") else []),  # its expert starts at close fingers
        *(["schedule"] if scheduled else []),  # a scheduled share would bring them back
        *(["reopen_anchor"] if recipe.get("reopen_anchor") else []),  # nothing to anchor on
    }
    assert no_keys["reopen_anchor"] == 0.0 and "reopen_anchor" not in no_keys["schedule"]
    assert not set(scheduled) & set(no_keys["schedule"])
    for r, term in study.R_TERMS.items():
        d = study.derive(recipe, f"no_{r}", 1, budget)
        assert d["env"]["reward_scales"][term] == 0.0
        assert _changes(base, d) == {f"env.reward_scales.{term}"}
    paper = study.derive(recipe, "paper_only", 1, budget)
    assert paper["env"]["reward_scales"] == {
        **PAPER_REWARD_SCALES,
        **{t: 0.0 for t in EXTRA_REWARD_SCALES},
    }
    assert paper["env"]["reward_scales"]["object_speed"] == 0.3
    assert paper["env"]["lift_seconds"] == 0.0
    assert list(paper["env"]["objects"]) == [
        "cube",
        "005_tomato_soup_can",
        "006_mustard_bottle",
        "013_apple",
    ]
    assert paper["env"]["action"]["f3_max"] > 2.4  # finger 3's full range
    assert paper["env"]["p_close_fingers"] == base["env"]["p_close_fingers"]
    assert paper["env"]["p_push"] == 0.0 and paper["demo_at"] == 0  # static objects, reward only
    assert paper["env"]["p_lying"] == 0.0  # standing upright
    assert paper["scripted_start"] is None and paper["reopen_anchor"] == 0.0  # random weights
    assert paper["learning_rate"] == base["learning_rate"] and paper["n_envs"] == base["n_envs"]
    # the plan: seed 1 of each row, seed 2 of the complete recipe; one directory each
    jobs = study.plan(recipe, Path("runs/study"), [r.name for r in study.ROWS], None, 1000, 10)
    names = [j.name for j in jobs]
    assert len(names) == len(set(names)) == len(study.ROWS) + 1 and "complete_s2" in names
    assert all(j.config["total_timesteps"] == 1000 for j in jobs)
    assert all(j.config["seed"] == int(j.name[-1]) for j in jobs)
    one = study.plan(recipe, Path("runs/study"), ["no_r3"], [2], 1000, 10)
    assert [j.name for j in one] == ["no_r3_s2"] and one[0].run_dir.endswith("study/no_r3_s2")


def test_switches_remove_their_schedule_entries(tmp_path):
    recipe = study.load_recipe(RECIPE)
    recipe["schedule"] = {
        "learning_rate": [[0, 3e-4], [10, 1e-4]],
        "env.p_close_fingers": [[0, 0.0], [100, 0.2]],
        "env.reward_scales.enclose": [[0, 1.0], [100, 2.0]],
        "env.reward_scales.approach": [[0, 1.0], [100, 0.0]],
        "reopen_anchor": [[0, 1.0], [100, 0.5]],
    }
    recipe["reopen_anchor"], recipe["scripted_start"] = 1.0, {}
    rows = {r.name: study.derive(recipe, r.name, 1, 1000) for r in study.ROWS}
    sched = {name: set(d["schedule"]) for name, d in rows.items()}
    assert sched["complete"] == set(recipe["schedule"])
    # the anchor's states are the key states' reopening and the scripted start's
    assert sched["no_key_states"] == set(recipe["schedule"]) - {
        "env.p_close_fingers",
        "reopen_anchor",
    }
    assert sched["no_r3"] == set(recipe["schedule"]) - {"env.reward_scales.enclose"}
    assert sched["paper_only"] == {"learning_rate", "env.p_close_fingers"}
    for name, d in rows.items():
        anchored = name not in ("no_key_states", "paper_only")
        assert (d["reopen_anchor"] == 1.0) is anchored, name
        (tmp_path / f"{name}.json").write_text(json.dumps(d))
        TrainConfig.from_file(tmp_path / f"{name}.json")  # every row is a valid config


def test_trial_range_and_paper_table():
    assert trial.ABLATION == range(40, 50) and study.ABLATION is trial.ABLATION
    assert set(study.PAPER_TABLE_II) == {r.paper for r in study.ROWS}
    assert study.PAPER_TABLE_II["no_key_states"] == (True, True, False, True)
    assert study.PAPER_TABLE_II["no_r1"] == (False,) * 4


def test_wilson_marks():
    lo, hi = study.wilson(8, 10)
    assert lo == pytest.approx(0.490, abs=1e-3) and hi == pytest.approx(0.943, abs=1e-3)
    assert study.decide(40, 40, 0.8) is True  # 91-100 %
    assert study.decide(0, 40, 0.5) is False
    assert study.decide(26, 40, 0.5) is None  # 65 %: 50-78 % straddles 50 %
    assert study.combine([True, None]) is None and study.combine([True, False]) is False
    assert study.combine([True, True]) is True


def _trial(task, **kw) -> dict:
    base = {
        "obj": "cube",
        "task": task,
        "index": 40,
        "success": False,
        "secured_at": None,
        "reopen_outer_contact": None if task == "static" else False,
        "min_distance": 0.1,
        "reason": "dropped",
        "ended_early": None,
        "first_contact_at": None,
    }
    return {**base, **kw}


OBJECTS = ("cube", "005_tomato_soup_can", "006_mustard_bottle", "013_apple")


def _fake_runs(results: Path) -> None:
    """Two evaluated runs (no training logs needed for the tables)."""
    good = dict(success=True, secured_at=2.0, min_distance=0.0, first_contact_at=1.0)
    for name, ok in (("complete_s1", True), ("no_r1_s1", False)):
        trials = []
        for obj in OBJECTS:  # 40 trials per start kind, as in the study
            for kind in study.START_KINDS:
                for i in range(10):
                    trials.append(_trial(kind, obj=obj, index=40 + i, **(good if ok else {})))
        ev = {
            "run": name,
            "policy": "best",
            "policy_steps": 1000,
            "objects": list(OBJECTS),
            "trial_indices": list(range(40, 50)),
            "trials": trials,
        }
        (results / name).mkdir(parents=True)
        (results / name / study.EVAL).write_text(json.dumps(ev))


def test_marks_from_trials(tmp_path):
    _fake_runs(tmp_path)
    ev = json.loads((tmp_path / "complete_s1" / study.EVAL).read_text())
    assert study.marks_of(study.measure(ev["trials"])) == (True, True, True, True)
    ev = json.loads((tmp_path / "no_r1_s1" / study.EVAL).read_text())
    m = study.measure(ev["trials"])
    assert study.marks_of(m) == (False, False, False, False)
    assert set(m["failure_recovery"]["per_kind"]) == set(study.KEY_KINDS)
    # an outer contact while reopening is no clean recovery
    bad = [_trial("close_fingers", secured_at=1.0, reopen_outer_contact=True)] * 40
    bad += [_trial("shallow_grasp", secured_at=1.0)] * 40
    fr = study.measure(bad)["failure_recovery"]
    assert fr["per_kind"]["close_fingers"]["k"] == 0 and fr["mark"] is False
    assert fr["per_kind"]["shallow_grasp"]["mark"] is True
    # second seed only where a row differs from the paper (no_r1 agrees, complete agrees)
    assert study.differing_rows(tmp_path, ["complete", "no_r1", "no_r5"]) == []
    (tmp_path / "no_r5_s1").mkdir()  # no r5 failing everything: the paper ticks it all
    (tmp_path / "no_r5_s1" / study.EVAL).write_text(
        (tmp_path / "no_r1_s1" / study.EVAL).read_text()
    )
    assert study.differing_rows(tmp_path, ["complete", "no_r1", "no_r5"]) == ["no_r5"]


def test_the_kept_parts_are_read_from_the_recipe():
    """The report's "stay on in every row" names what the study's recipe has, not a fixed list."""
    recipe = study.load_recipe(RECIPE)
    recipe["env"]["reward_scales"].update(settled=1.0, carried=0.0)
    recipe["env"]["p_push"], recipe["schedule"], recipe["demo_at"] = 0.0, {}, 0
    text = study.kept_parts(recipe)
    assert "`settled`" in text and "`carried`" not in text and "`approach`" in text
    assert "pushes" not in text and "demonstration" not in text
    assert "lying" not in text
    recipe["schedule"] = {"env.p_push": [[0, 0.0], [1000, 0.3]]}  # pushes from a later step on
    assert "pushes" in study.kept_parts(recipe)
    recipe["env"]["p_lying"] = 0.3
    assert "the lying starts (`env.p_lying`)" in study.kept_parts(recipe)
    recipe["demo_at"], recipe["demo"] = 1000, {"still_while_held": True}
    assert "demonstration stage (`demo_at`, its expert's wrist still while it holds)" in (
        study.kept_parts(recipe)
    )


def test_report_without_runs_claims_nothing(tmp_path):
    out = study.report(tmp_path / "none", tmp_path / "docs" / "ablation.md")
    text = out.read_text()
    table = text.split("## Table II")[1].split("## Criteria")[0]
    rows = [line for line in table.splitlines() if line.startswith("| ") and "---" not in line]
    assert len(rows) == len(study.ROWS) + 1  # the header and one line per row
    for r in study.ROWS:
        line = next(x for x in rows if x.startswith(f"| {r.label} |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[2:6] == ["not measured yet"] * 4  # ours: nothing, whatever the paper says
    assert "No run evaluated yet." in text and "No learning curves yet" in text
    assert "Ray's overhead: no measurement stored" in text


def test_report_of_stored_runs(tmp_path):
    _fake_runs(tmp_path / "results")
    bench = {
        "command": "python benchmarks/ray_overhead.py --json x.json",
        "steps": 1024,
        "jobs": 2,
        "plain_s": [40.0],
        "ray_s": [46.0],
        "ratio": 1.15,
        "ray_cost_s": 6.0,
        "study_run_s": 3600.0,
        "projected_ratio": 1.0008,
        "load_before": 0.1,
        "load_after": 1.9,
        "probe_before_text": "machine probe (...)",
        "machine": {"cpu": "AMD EPYC", "cpus": 2},
    }
    (tmp_path / "results" / study.RAY_OVERHEAD).write_text(json.dumps(bench))
    text = study.report(tmp_path / "results", tmp_path / "docs" / "ablation.md").read_text()
    assert (
        "| Complete reward set | seed 1 | ✓ 100 % | ✓ 100 % | ✓ 100 % / 100 % | ✓ 100 % |" in text
    )
    assert "| No r1 | seed 1 | ✗ 0 % | ✗ 0 % | ✗ 0 % / 0 % | ✗ 0 % |" in text
    assert "| complete_s1 | `best/` @ 1000 | static | 40/40 = 100 % (91 %-100 %) ✓" in text
    assert text.count("not measured yet") == 4 * (len(study.ROWS) - 2)
    assert "## Where we disagree with the paper" in text and "None among" in text
    assert "plain 40.0 s, through Ray 46.0 s, ratio 1.150" in text
    assert "a ratio of 1.0008 (limit 1.05). Machine: AMD EPYC (2 CPUs)" in text


def _study_cmd(root: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "grasp_learning.study",
        "--recipe",
        str(SMOKE),
        "--root",
        str(root),
        "--rows",
        "complete,no_r1",
        "--seeds",
        "1",
        "--trials",
        "1",
        "--no-probe",
    ]


def _wait_gone(pid: int, timeout: float) -> bool:
    t = time.time() + timeout
    while time.time() < t:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.5)
    return False


@pytest.mark.slow
def test_study_through_ray_killed_and_resumed(tmp_path):
    root = tmp_path / "study"
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env.setdefault("MUJOCO_GL", "egl")
    log = open(tmp_path / "first.log", "w")
    p = subprocess.Popen(
        _study_cmd(root),
        cwd=ROOT,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    names = ["complete_s1", "no_r1_s1"]
    try:
        deadline = time.time() + 600
        while not any((root / n / study.DONE).exists() for n in names):
            assert p.poll() is None, (tmp_path / "first.log").read_text()
            assert time.time() < deadline, "no run finished in 10 minutes"
            time.sleep(0.2)
        # killed at once: on a fast machine the other (tiny) job would finish within seconds
    finally:
        os.killpg(p.pid, signal.SIGKILL)  # the driver and the local Ray instance it started
        p.wait()
        log.close()
    first = next(n for n in names if (root / n / study.DONE).exists())
    other = next(n for n in names if n != first)
    assert not (root / other / study.DONE).exists()
    job_log = root / other / study.JOB_LOG
    if job_log.exists():  # the killed job's worker goes with its Ray instance
        pid = int(job_log.read_text().split(" pid ")[1].split()[0])
        assert _wait_gone(pid, 60), f"job worker {pid} outlived its Ray instance"
    done_before = (root / first / study.DONE).read_text()

    out = subprocess.run(
        _study_cmd(root), cwd=ROOT, env=env, capture_output=True, text=True, timeout=900
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert f"{first}: finished\n" in out.stdout
    # resumed, restarted, or (trained to the budget before the kill) only evaluated
    states = (f"{other}: resume at ", f"{other}: new\n", f"{other}: evaluate\n")
    assert any(s in out.stdout for s in states), out.stdout
    assert f"{other}: finished, marks" in out.stdout
    inv = json.loads((root / study.STUDY).read_text())["invocations"]
    assert len(inv) == 2
    assert inv[-1]["launched"] == [other] and inv[-1]["skipped"] == [first]
    assert inv[-1]["finished"] == [other]
    assert (root / first / study.DONE).read_text() == done_before  # not run again
    assert len(json.loads((root / first / "attempts.json").read_text())) == 1
    attempts = json.loads((root / other / "attempts.json").read_text())
    assert attempts[-1]["end"] and all("end" not in a for a in attempts[:-1])  # killed ones
    for n in names:
        ev = json.loads((root / n / study.EVAL).read_text())
        assert [t["task"] for t in ev["trials"]] == list(study.START_KINDS)
        assert all(t["index"] == 40 and 0 <= t["min_distance"] < 1.0 for t in ev["trials"])
        assert set(ev["measured"]) == {c.key for c in study.CRITERIA}
        assert (root / n / "final" / "policy.safetensors").exists()

    results, doc = tmp_path / "results", tmp_path / "docs" / "ablation.md"
    argv = ["--root", str(root), "--results", str(results), "--out", str(doc)]
    assert study.main(["--collect", "--report", *argv]) == 0
    assert {p.name for p in (results / first).iterdir()} >= {"progress.csv", study.EVAL}
    text = doc.read_text()
    for section in ("## Table II", "## Criteria", "## Measured values", "## Wall time"):
        assert section in text
    assert "## Learning curves (Fig. 8)" in text
    assert "| Complete reward set | seed 1 |" in text and "| No r1 | seed 1 |" in text
    assert text.count("not measured yet") == 4 * (len(study.ROWS) - 2)
    figs = doc.parent / "ablation"
    assert (figs / "learning_curves.png").exists() and (figs / "reward_reach.png").exists()
    assert "![reward_reach](ablation/reward_reach.png)" in text
    assert f"| {first} | 128 | " in text and f"| {other} | 128 | " in text
