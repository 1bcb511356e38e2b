"""The training gate: the lines a trained policy must pass to be shipped (issue "One training
recipe"), measured through the trial runner on its gate ranges, noise-free, exactly 10 trials
per object and task.

    grasp_gate --model runs/grasp/best --out results/grasp_s1/gate

Lines: the four training objects static (trials 10-19) >= 90 % lift; on the 14 unseen objects
(trials 20-29): static >= 85 % lift and >= 75 % shake; reactive, close-fingers and shallow-grasp
starts >= 85 % lift each; >= 70 % recovered from each key state and >= 60 % from the push;
>= 60 % of the key-state trials recovered without an outer-surface contact while reopening;
slide and carried not below the figures of the policy shipped before the recipe beyond their
95 % Wilson intervals. Every trial is stored as it finishes (`trials.jsonl`), so an interrupted
gate resumes (into its own folder only: `identity.json` names the policy, cells and camera rig);
`gate.json` holds each line's value, threshold and verdict.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from grasp_learning import trial
from grasp_learning.evaluate import load_env_config, make_policy
from grasp_learning.stats import wilson
from grasp_sim_node import objects as objmod
from grasp_sim_node.cameras import rig_record

# The previously shipped policy's unseen slide and carried lift (5 trials per object, trials
# 20-24, 2026-12-18, Intel Xeon: issue "One training recipe", "The gate"): the recipe's policy
# may not fall below them beyond its own 95 % interval.
REFERENCE_LIFT = {"slide": 0.91, "carried": 0.74}


@dataclass(frozen=True)
class Cell:
    """One batch of trials: an object set, a task and a test, on a trial range."""

    objects: str  # "train" or "test"
    task: str
    test: str  # "lift" or "shake"
    trials: range | None = None  # default: the gate's range of the object set

    @property
    def key(self) -> str:
        return f"{self.objects}/{self.task}/{self.test}"

    @property
    def indices(self) -> range:
        if self.trials is not None:
            return self.trials
        return trial.GATE_TRAIN if self.objects == "train" else trial.GATE_UNSEEN


CELLS = (
    Cell("train", "static", "lift"),
    Cell("test", "static", "lift"),
    Cell("test", "static", "shake"),
    Cell("test", "reactive", "lift"),
    Cell("test", "close_fingers", "lift"),
    Cell("test", "shallow_grasp", "lift"),
    Cell("test", "slide", "lift"),
    Cell("test", "carried", "lift"),
)


# A learning-curve point of a saved policy (trials 50-59): the gate's headline cells only.
CURVE_CELLS = (
    Cell("train", "static", "lift", trial.CURVE),
    Cell("test", "static", "lift", trial.CURVE),
    Cell("test", "close_fingers", "lift", trial.CURVE),
)


@dataclass(frozen=True)
class Line:
    name: str
    cell: str  # Cell.key
    figure: str  # "lift", "recovered" or "clean_reopen"
    threshold: float
    rule: str = "at_least"  # or "within": the 95 % interval's upper end reaches the threshold


LINES = (
    Line("training objects, static lift", "train/static/lift", "lift", 0.90),
    Line("unseen static lift", "test/static/lift", "lift", 0.85),
    Line("unseen static shake", "test/static/shake", "lift", 0.75),
    Line("unseen reactive lift", "test/reactive/lift", "lift", 0.85),
    Line("unseen close-fingers lift", "test/close_fingers/lift", "lift", 0.85),
    Line("unseen shallow-grasp lift", "test/shallow_grasp/lift", "lift", 0.85),
    Line("unseen push recovered", "test/reactive/lift", "recovered", 0.60),
    Line("unseen close-fingers recovered", "test/close_fingers/lift", "recovered", 0.70),
    Line("unseen shallow-grasp recovered", "test/shallow_grasp/lift", "recovered", 0.70),
    Line(
        "unseen key states recovered without an outer contact while reopening",
        "test/key_states/lift",
        "clean_reopen",
        0.60,
    ),
    Line("unseen slide lift", "test/slide/lift", "lift", REFERENCE_LIFT["slide"], "within"),
    Line("unseen carried lift", "test/carried/lift", "lift", REFERENCE_LIFT["carried"], "within"),
)
GOAL_RECOVERY_S = 1.5  # mean recovery time on the unseen objects: the goal, not a line
RECOVERY_CELLS = ("test/reactive/lift", "test/close_fingers/lift", "test/shallow_grasp/lift")


def _objects(which: str, only: list[str] | None = None) -> list[str]:
    names = objmod.TRAIN_OBJECTS if which == "train" else objmod.TEST_OBJECTS
    return [n for n in names if only is None or n in only]


def load_trials(path: Path) -> list[dict]:
    if not path.exists():
        return []
    out = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as e:  # a line cut by a kill: the cell runs again
            print(f"{path}:{n}: unreadable trial record dropped ({e})", file=sys.stderr)
    return out


IDENTITY_FILE = "identity.json"


class StoreMismatch(ValueError):
    """`--out` holds trials of another policy, trial set or camera rig."""


def identity(model: str, policy: str, cells) -> dict:
    """What must not change between the sessions of one stored gate: the policy (its weights'
    hash), the cells and the camera rig the clouds are cast from."""
    from grasp_policy_node.policy import weights_sha256

    return {
        "model": os.path.normpath(model) if model else "",
        "policy": policy,
        "weights_sha256": weights_sha256(model) if policy == "learned" else None,
        "cells": [c.key for c in cells],
        "cameras": rig_record(),
    }


def check_store(out: Path, ident: dict, records: list[dict]) -> None:
    """Refuse to resume into trials another gate stored; record this gate's identity."""
    path = out / IDENTITY_FILE
    if path.exists():
        stored = json.loads(path.read_text())
        diff = [k for k in ident if stored.get(k) != ident[k]]
        if diff:
            raise StoreMismatch(f"{out} holds another gate (differs in {', '.join(diff)})")
    elif records:
        raise StoreMismatch(f"{out} holds trials without {IDENTITY_FILE}: of unknown origin")
    path.write_text(json.dumps(ident, indent=2) + "\n")


def run(
    model: str,
    out: Path,
    policy: str = "learned",
    cells=CELLS,
    only: list[str] | None = None,
) -> list[dict]:
    """Run every missing (cell, object) batch of the gate (objects limited to `only`, for
    tests); returns all stored trial records. Raises StoreMismatch if `out` holds another
    gate's trials."""
    from grasp_policy_node.policy import read_card

    out.mkdir(parents=True, exist_ok=True)
    path = out / "trials.jsonl"
    records = load_trials(path)
    check_store(out, identity(model, policy, cells), records)
    done = {(r["cell"], r["obj"]) for r in records}
    card = read_card(model) if policy == "learned" else None
    cfg = load_env_config(None, card)
    policy_for = make_policy(policy, model, cfg)
    todo = [(c, o) for c in cells for o in _objects(c.objects, only) if (c.key, o) not in done]
    t0 = time.time()
    for k, (cell, obj) in enumerate(todo, 1):
        res = trial.run_trials(
            policy_for(len(cell.indices)),
            objmod.load_object(obj),
            cell.task,
            cell.indices,
            test=cell.test,
            config=cfg,
        )
        rows = [{"cell": cell.key, **r.as_dict()} for r in res]
        with open(path, "a") as f:
            f.write("".join(json.dumps(r) + "\n" for r in rows))
        records += rows
        left = (time.time() - t0) / k * (len(todo) - k)
        ok = sum(r.success for r in res)
        print(
            f"[{k}/{len(todo)}] {cell.key} {obj}: {ok}/{len(res)} (about {left / 60:.0f} min left)",
            file=sys.stderr,
            flush=True,
        )
    return records


def recovery_misses(records: list[dict]) -> dict[str, dict]:
    """Why the unseen recovery trials were not recovered, per cell: a trial with a failure event
    either lifts without a secured grasp after it (the hand holds the object but it keeps moving
    in the hand, as a dragged object does) or does not lift at all."""
    out = {}
    for cell in RECOVERY_CELLS:
        res = [r for r in records if r["cell"] == cell and r.get("failure_at") is not None]
        if not res:
            continue
        missed = [r for r in res if r.get("recovery_time") is None]
        out[cell] = {
            "failures": len(res),
            "recovered": len(res) - len(missed),
            "lifted_unsecured": sum(bool(r["success"]) for r in missed),
            "not_lifted": sum(not r["success"] for r in missed),
        }
    return out


def misses_text(misses: dict[str, dict]) -> str:
    """One sentence for a report: what the unrecovered trials of each recovery cell did."""
    parts = [
        f"{cell.split('/')[1].replace('_', ' ')} {m['lifted_unsecured']} lifted without a secured "
        f"grasp, {m['not_lifted']} not lifted (of {m['failures'] - m['recovered']})"
        for cell, m in misses.items()
    ]
    return "Unrecovered unseen trials: " + "; ".join(parts) + "." if parts else ""


def verdicts(records: list[dict]) -> dict:
    """Each line's measured value, interval and verdict from the stored trial records."""
    by: dict[str, list[trial.TrialResult]] = {}
    for r in records:
        by.setdefault(r["cell"], []).append(trial.TrialResult.from_dict(r))
    by["test/key_states/lift"] = by.get("test/close_fingers/lift", []) + by.get(
        "test/shallow_grasp/lift", []
    )
    lines = []
    for line in LINES:
        res = by.get(line.cell, [])
        n = len(res)
        if line.figure == "lift":
            k = sum(r.success for r in res)
        elif line.figure == "recovered":  # as trial.summarize: among trials with a failure
            res = [r for r in res if r.failure_at is not None]
            n = len(res)
            k = sum(r.recovery_time is not None for r in res)
        else:
            k = sum(r.recovery_time is not None and not r.reopen_outer_contact for r in res)
        value = k / n if n else None
        lo, hi = wilson(k, n)
        if n == 0:
            ok = None
        elif line.rule == "within":
            ok = hi >= line.threshold
        else:
            ok = value >= line.threshold - 1e-9
        lines.append(
            {
                "line": line.name,
                "cell": line.cell,
                "figure": line.figure,
                "k": k,
                "n": n,
                "value": value,
                "interval": [lo, hi] if n else None,
                "threshold": line.threshold,
                "rule": line.rule,
                "pass": ok,
            }
        )
    rec = [
        r.recovery_time
        for c in RECOVERY_CELLS
        for r in by.get(c, [])
        if r.recovery_time is not None
    ]
    measured = [x["pass"] for x in lines if x["pass"] is not None]
    return {
        "lines": lines,
        "passed": sum(measured),
        "measured": len(measured),
        "all_pass": len(measured) == len(lines) and all(measured),
        "mean_of_percentages": (
            sum(x["value"] for x in lines if x["value"] is not None) / max(1, len(measured))
        ),
        "recovery_time_mean_unseen": sum(rec) / len(rec) if rec else None,
        "recovery_time_goal_s": GOAL_RECOVERY_S,
        "recovery_misses": recovery_misses(records),
    }


def table(v: dict) -> str:
    rows = ["| line | measured | 95 % interval | threshold | verdict |", "|---|---|---|---|---|"]
    for x in v["lines"]:
        if x["n"] == 0:
            rows.append(f"| {x['line']} | not measured | | {100 * x['threshold']:.0f} % | - |")
            continue
        lo, hi = x["interval"]
        rule = "interval reaches" if x["rule"] == "within" else ">="
        mark = "pass" if x["pass"] else "FAIL"
        rows.append(
            f"| {x['line']} | {100 * x['value']:.0f} % ({x['k']}/{x['n']}) | "
            f"{100 * lo:.0f}-{100 * hi:.0f} % | {rule} {100 * x['threshold']:.0f} % | {mark} |"
        )
    t = v["recovery_time_mean_unseen"]
    rows.append(
        f"\n{v['passed']} of {len(v['lines'])} lines pass ({v['measured']} measured); "
        f"mean recovery time on the unseen objects {'-' if t is None else f'{t:.2f} s'} (goal < "
        f"{v['recovery_time_goal_s']} s)."
    )
    if v.get("recovery_misses"):
        rows.append(misses_text(v["recovery_misses"]))
    m = v.get("machine")
    if m is not None and "wall_s" in v:
        probe = m.get("probe_after", {})
        rows.append(
            f"Measured in {v['wall_s'] / 60:.1f} min at commit {v.get('git_commit') or '?'} on "
            f"{m.get('cpu')} ({m.get('cpus')} CPUs); at the end, "
            f"{probe.get('text') or probe.get('error', 'no probe')}."
        )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="grasp_gate", description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True, help="an exported policy (policy.json + weights)")
    ap.add_argument("--out", type=Path, required=True, help="folder for trials.jsonl, gate.json")
    ap.add_argument("--policy", choices=("learned", "scripted"), default="learned")
    ap.add_argument("--report-only", action="store_true", help="no trials: verdicts of the stored")
    ap.add_argument(
        "--curve",
        action="store_true",
        help="a learning-curve point instead (trials 50-59: training static, unseen static and "
        "close fingers)",
    )
    args = ap.parse_args(argv)
    from grasp_policy_node.policy import PolicyLoadError

    t0 = time.time()
    try:
        records = (
            load_trials(args.out / "trials.jsonl")
            if args.report_only
            else run(args.model, args.out, args.policy, CURVE_CELLS if args.curve else CELLS)
        )
    except PolicyLoadError as e:
        ap.error(f"--model: {e}")
    except StoreMismatch as e:
        ap.error(f"--out: {e}: use a new --out")
    v = verdicts(records)
    v.update(
        model=str(args.model),
        policy=args.policy,
        trials="curve" if args.curve else "gate",
        wall_s=round(time.time() - t0, 1),
    )
    from grasp_learning import machine
    from grasp_learning.export import git_commit

    v["git_commit"] = git_commit()
    v["machine"] = {**machine.describe(), "probe_after": machine.probe(3)}
    (args.out / "gate.json").write_text(json.dumps(v, indent=2) + "\n")
    print(table(v))
    return 0 if v["all_pass"] or args.curve else 1


if __name__ == "__main__":
    sys.exit(main())
