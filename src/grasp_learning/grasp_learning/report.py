"""`grasp_report`: docs/results.md from a stored `grasp_table` run, without rerunning trials.

Every figure in the report is computed here from <results>/trials.jsonl and <results>/run.json
(the paper's numbers come from `PAPER_TABLE_I`, transcribed once); nothing is typed in.
--figures also renders the PNGs the report links (replays of stored trials by their seeds,
`grasp_learning.figures`); without it the report links the PNGs already in the figure folder.

    grasp_report --results results/table --out docs/results.md --figures
    grasp_report --results results/table --headline   # the README's short table, to stdout
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from grasp_learning import stats, table

# The paper's Table I (lift %, shake %, recovery s; None: not applicable), noise-free and with
# the Eq. 7 noise. Source: ../shared/paper/reactive-reaching-and-grasping.md, section IV,
# "TABLE I: Success rate of the policy statistically evaluated in different tasks with and
# without sensor noises" (14 unseen objects x 10 trials per task).
PAPER_SOURCE = "reactive-reaching-and-grasping.md, section IV, Table I"
PAPER_TABLE_I: dict[str, dict[str, tuple[float, float, float | None]]] = {
    "Baseline on Static Object": {"clean": (82, 64, None), "noisy": (84, 61, None)},
    "Static Object": {"clean": (94, 85, None), "noisy": (85, 78, None)},
    "Moving Object": {"clean": (88, 79, None), "noisy": (77, 69, None)},
    "Reactive Grasp": {"clean": (83, 76, 1.59), "noisy": (80, 74, 1.44)},
    "Close Fingers Recovery": {"clean": (92, 85, 0.87), "noisy": (84, 73, 0.98)},
    "Shallow Grasp Recovery": {"clean": (97, 88, 0.72), "noisy": (78, 66, 0.62)},
}

# Goals of the evaluation issue, noise-free: (lift %, shake %) at least.
GOALS = {
    "static": (95, 90),
    "moving": (90, 85),
    "carried": (90, 85),
    "reactive": (90, 85),
    "close_fingers": (95, 90),
    "shallow_grasp": (95, 90),
}
# the training env's probability of each row's start (how the row relates to training)
TRAINING_KEYS = {
    "slide": "p_slide",
    "carried": "p_carried",
    "reactive": "p_push",
    "close_fingers": "p_close_fingers",
    "shallow_grasp": "p_shallow_grasp",
}
SHAKE_MARGIN = 15  # points: the policy's static shake above the baseline's
FIGURES_DIR = "results"  # next to the report: docs/results/*.png
FIGURES = {
    "fig5": (
        "fig5_unseen_grasps.png",
        "Fig. 5-like: successful static grasps of the unseen objects",
    ),
    "fig6": (
        "fig6_static_grasp.png",
        "Fig. 6-like: finger positions, torques and hand velocities over one static grasp",
    ),
    "fig7a": ("fig7a_close_fingers.png", "Fig. 7a-like: a close-fingers recovery"),
    "fig7b": ("fig7b_shallow_grasp.png", "Fig. 7b-like: a shallow-grasp recovery"),
    "fig7c": ("fig7c_carried_chase.png", "Fig. 7c-like: the chase of a carried object"),
    "fig8": ("fig8_learning_curves.png", "Fig. 8-like: learning curves"),
    "fig8_eval": ("fig8_eval_success.png", "periodic evaluation during training"),
    "fig9": ("fig9_noisy_clouds.png", "Fig. 9-like: downsampled clouds with the Eq. 7 noise"),
}


wilson = stats.wilson  # the 95 % Wilson interval shared with the gate and the study


def failure_reason(r: dict) -> str | None:
    """Why a trial failed (None: it succeeded), one reason each, the earliest in the trial."""
    if r["success"]:
        return None
    if r.get("ended_early") == "self_collision":
        return "self-collision"
    if r.get("ended_early") == "ground":
        return "collision (hand on the ground)"
    if r.get("reason") == "unstable":
        return "unstable simulation"
    if r.get("secured_at") is None:
        return "missed (no secured grasp)"
    return "slipped in the lift" if r["test"] == "lift" else "dropped in the shake"


REASONS = (
    "missed (no secured grasp)",
    "slipped in the lift",
    "dropped in the shake",
    "collision (hand on the ground)",
    "self-collision",
    "unstable simulation",
)


@dataclass
class Cell:
    """One row x noise condition: both tests' success and the lift trials' recovery/travel."""

    row: str
    noise: bool
    n: dict = field(default_factory=dict)  # test -> trials
    k: dict = field(default_factory=dict)  # test -> successes
    recovery: list = field(default_factory=list)  # s, lift trials that recovered
    with_failure: int = 0  # lift trials with a failure event
    travel: list = field(default_factory=list)  # m, lift trials with a contact

    def rate(self, test: str) -> float | None:
        return self.k[test] / self.n[test] if self.n.get(test) else None

    def interval(self, test: str) -> tuple[float, float]:
        return wilson(self.k.get(test, 0), self.n.get(test, 0))

    @property
    def recovered(self) -> float | None:
        return len(self.recovery) / self.with_failure if self.with_failure else None

    @property
    def rec_mean(self) -> float | None:
        return float(np.mean(self.recovery)) if self.recovery else None

    @property
    def rec_median(self) -> float | None:
        return float(np.median(self.recovery)) if self.recovery else None

    @property
    def travel_median(self) -> float | None:
        return float(np.median(self.travel)) if self.travel else None


def load(results: Path) -> tuple[dict, list[dict]]:
    """run.json and the stored trial records (the last record of a repeated trial wins)."""
    path = results / table.RUN_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path}: no stored table (run grasp_table --out {results})")
    meta = json.loads(path.read_text())
    recs: dict[tuple, dict] = {}
    for r in table.read_records(results):
        recs[(r["row"], r["noise"], r["test"], r["obj"], r["index"])] = r
    return meta, list(recs.values())


def cells(records: list[dict]) -> dict[tuple[str, bool], Cell]:
    out: dict[tuple[str, bool], Cell] = {}
    for r in records:
        c = out.setdefault((r["row"], r["noise"]), Cell(r["row"], r["noise"]))
        c.n[r["test"]] = c.n.get(r["test"], 0) + 1
        c.k[r["test"]] = c.k.get(r["test"], 0) + int(r["success"])
        if r["test"] == "lift":
            if r.get("failure_at") is not None:
                c.with_failure += 1
            if r.get("recovery_time") is not None:
                c.recovery.append(r["recovery_time"])
            if r.get("ground_travel") is not None:
                c.travel.append(r["ground_travel"])
    return out


def min_recovery_time(task: str) -> float:
    """The rate-limited hand's own minimum time to reopen, re-close and hold a secured grasp:
    2 (q - REOPENED_ANGLE) / QDOT_MAX + SECURE_HOLD, with q the key state's proximal angle
    (close fingers: the middle of its range; shallow grasp and the push: the shallow grasp's
    closing target, a typical grasp angle)."""
    from grasp_msgs_py import hand
    from grasp_sim_node import key_states
    from grasp_sim_node.episode import REOPENED_ANGLE
    from grasp_sim_node.grasp_state import SECURE_HOLD

    q = (
        float(np.mean(key_states.CLOSED_PROX))
        if task == "close_fingers"
        else float(key_states.SHALLOW_TARGET)
    )
    return 2.0 * (q - REOPENED_ANGLE) / float(hand.QDOT_MAX[1]) + float(SECURE_HOLD)


# ----------------------------------------------------------------------------- formatting
def pct(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.0f}"


def sec(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def rate_ci(c: Cell | None, test: str) -> str:
    if c is None or not c.n.get(test):
        return "-"
    lo, hi = c.interval(test)
    return f"{pct(c.rate(test))} [{pct(lo)}-{pct(hi)}] (n={c.n[test]})"


def recovery_text(c: Cell | None) -> str:
    if c is None or not c.with_failure:
        return "-"
    return f"{sec(c.rec_median)} / {sec(c.rec_mean)} ({pct(c.recovered)} %)"


def travel_text(c: Cell | None) -> str:
    return "-" if c is None or c.travel_median is None else f"{100 * c.travel_median:.1f}"


def paper_text(row: table.Row, noisy: bool) -> str:
    if row.paper is None:
        return "-"
    lift, shake, rec = PAPER_TABLE_I[row.paper]["noisy" if noisy else "clean"]
    return f"{lift:g} / {shake:g} / {'-' if rec is None else f'{rec:.2f}'}"


def _md_table(head: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def goal_checks(cs: dict[tuple[str, bool], Cell]) -> list[tuple[str, str, str, str]]:
    """(goal, measured, target, "met"/"short"/"not measured") for every goal of the issue."""
    out = []

    def mark(ok: bool | None) -> str:
        return "not measured" if ok is None else ("met" if ok else "short")

    for name, (gl, gs) in GOALS.items():
        c = cs.get((name, False))
        label = table.ROW_BY_NAME[name].label
        for test, goal in (("lift", gl), ("shake", gs)):
            v = None if c is None else c.rate(test)
            out.append(
                (
                    f"{label}: {test}",
                    f"{pct(v)} %",
                    f">= {goal} %",
                    mark(None if v is None else 100 * v >= goal),
                )
            )
    for name in ("reactive", "close_fingers", "shallow_grasp"):
        row = table.ROW_BY_NAME[name]
        paper = PAPER_TABLE_I[row.paper]["clean"][2]
        floor = 1.5 * min_recovery_time(row.task)
        target = max(paper, floor)
        c = cs.get((name, False))
        v = None if c is None else c.rec_mean
        out.append(
            (
                f"{row.label}: mean recovery time",
                f"{sec(v)} s",
                f"<= {target:.2f} s (max of the paper's {paper:.2f} s and 1.5 x the hand's "
                f"minimum {min_recovery_time(row.task):.2f} s)",
                mark(None if v is None else v <= target),
            )
        )
    for row in table.ROWS:
        clean, noisy = cs.get((row.name, False)), cs.get((row.name, True))
        for test in table.TESTS:
            if clean is None or noisy is None or not clean.n.get(test) or not noisy.n.get(test):
                continue
            lo, hi = clean.interval(test)
            v = noisy.rate(test)
            out.append(
                (
                    f"{row.label}: noisy {test} inside the noise-free 95 % interval",
                    f"{pct(v)} %",
                    f"{pct(lo)}-{pct(hi)} %",
                    mark(lo - 1e-12 <= v <= hi + 1e-12),
                )
            )
    pol, base = cs.get(("static", False)), cs.get(("baseline_static", False))
    ok = None
    meas = "-"
    if pol and base and pol.n.get("shake") and base.n.get("shake"):
        d = 100 * (pol.rate("shake") - base.rate("shake"))
        meas, ok = f"{d:+.0f} points", d >= SHAKE_MARGIN
    out.append(
        ("Static shake: policy above the baseline", meas, f">= +{SHAKE_MARGIN} points", mark(ok))
    )
    pol, base = cs.get(("reactive", False)), cs.get(("baseline_restart_reactive", False))
    ok, meas = None, "-"
    if pol and base and pol.rec_mean is not None and base.rec_mean is not None:
        meas, ok = f"{pol.rec_mean:.2f} s vs {base.rec_mean:.2f} s", pol.rec_mean < base.rec_mean
    out.append(
        ("Reactive: policy recovers faster than the restarting baseline", meas, "faster", mark(ok))
    )
    return out


def stack_lines(records: list[dict]) -> list[str]:
    """The stack rows beside the same trials offline (same objects, indices and seeds)."""
    stack = [r for r in records if r["row"] in table.STACK_ROW_BY_NAME]
    if not stack:
        return []
    L = [
        "## Through the node stack",
        "",
        "The first trials of two rows again, through sim_node, perception_node and policy_node "
        "in lockstep (`grasp_learning.stack_trials`: the same starts, pushes and seeds, an 8 s "
        "interaction, then /grasp/lift_test), noise-free, beside the same trials offline. The "
        "clouds travel as float32, and a trial in contact can part ways from its offline twin "
        "(or from its own rerun); the rates, not single trials, are what should agree.",
        "",
    ]
    offline = {
        (r["row"], r["obj"], r["index"]): r
        for r in records
        if not r["noise"] and r["test"] == "lift"  # (the shake trial has the same key)
    }
    body = []
    for row in table.STACK_ROWS:
        got = [r for r in stack if r["row"] == row.name]
        if not got:
            continue
        twin = [offline.get((table.STACK_OF[row.name], r["obj"], r["index"])) for r in got]
        pairs = [(g, t) for g, t in zip(got, twin, strict=True) if t is not None]
        same = sum(g["success"] == t["success"] for g, t in pairs)
        st, off = cells(got).get((row.name, False)), cells([t for _, t in pairs])
        off = off.get((table.STACK_OF[row.name], False))
        body.append(
            [
                row.label,
                str(len(got)),
                rate_ci(st, "lift"),
                rate_ci(off, "lift") if off else "-",
                recovery_text(st) if row.recovery else "-",
                recovery_text(off) if row.recovery and off else "-",
                f"{same} of {len(pairs)}",
            ]
        )
    head = ["row", "trials", "lift % (stack)", "lift % (offline)", "recovery (stack)"]
    L += _md_table(head + ["recovery (offline)", "same outcome"], body)
    L.append("")
    return L


def per_object_lines(records: list[dict], rows: list[str], noise: bool) -> list[str]:
    objs = list(dict.fromkeys(r["obj"] for r in records))
    head = ["object"] + [f"{table.ROW_BY_NAME[r].label} lift / shake" for r in rows]
    body = []
    for o in objs:
        line = [o]
        for row in rows:
            parts = []
            for test in table.TESTS:
                sel = [
                    r
                    for r in records
                    if (r["obj"], r["row"], r["noise"], r["test"]) == (o, row, noise, test)
                ]
                parts.append(f"{sum(r['success'] for r in sel)}/{len(sel)}" if sel else "-")
            line.append(" / ".join(parts))
        body.append(line)
    return _md_table(head, body)


def reason_lines(records: list[dict], rows: list[str]) -> list[str]:
    head = (
        ["row", "noise", "test", "trials", "failed"]
        + list(REASONS)
        + ["outer contact while reopening"]
    )
    body = []
    for row in rows:
        for noise in table.NOISES:
            for test in table.TESTS:
                sel = [
                    r for r in records if (r["row"], r["noise"], r["test"]) == (row, noise, test)
                ]
                if not sel:
                    continue
                why = [failure_reason(r) for r in sel]
                reopen = [r for r in sel if r.get("reopen_outer_contact") is not None]
                body.append(
                    [
                        table.ROW_BY_NAME[row].label,
                        "noisy" if noise else "noise-free",
                        test,
                        str(len(sel)),
                        str(sum(w is not None for w in why)),
                    ]
                    + [str(why.count(x)) for x in REASONS]
                    + [
                        f"{sum(bool(r['reopen_outer_contact']) for r in reopen)}/{len(reopen)}"
                        if reopen
                        else "-"
                    ]
                )
    return _md_table(head, body)


SEED_ROWS = ("static", "reactive", "close_fingers", "shallow_grasp")


def seed_lines(cs: dict, seeds: list[tuple[dict, list[dict]]]) -> list[str]:
    """Noise-free static and recovery rows of other stored tables (one per trained seed): the
    shipped policy's figure beside the seeds' mean and range."""
    per = [cells(recs) for _, recs in seeds]
    head = ["row", "figure", "shipped policy", "seeds: mean (min-max)"]
    body = []
    for name in SEED_ROWS:
        label = table.ROW_BY_NAME[name].label
        figs = [
            ("lift %", lambda c: c.rate("lift"), 100),
            ("shake %", lambda c: c.rate("shake"), 100),
        ]
        if table.ROW_BY_NAME[name].recovery:
            figs.append(("mean recovery s", lambda c: c.rec_mean, 1))
        for fig, get, scale in figs:
            ship = cs.get((name, False))
            vals = [get(c[(name, False)]) for c in per if (name, False) in c]
            vals = [scale * v for v in vals if v is not None]
            fmt = "{:.0f}" if scale == 100 else "{:.2f}"
            sv = None if ship is None else get(ship)
            body.append(
                [
                    label,
                    fig,
                    "-" if sv is None else fmt.format(scale * sv),
                    "-"
                    if not vals
                    else f"{fmt.format(np.mean(vals))} ({fmt.format(min(vals))}-"
                    f"{fmt.format(max(vals))}), {len(vals)} seed(s)",
                ]
            )
    return _md_table(head, body)


def headline(meta: dict, records: list[dict], link: str = "docs/results.md") -> str:
    """The README's short table: noise-free lift / shake per row, from the same results."""
    cs = cells(records)
    body = []
    for row in table.ROWS:
        c = cs.get((row.name, False))
        if c is None:
            continue
        body.append(
            [
                row.label,
                pct(c.rate("lift")),
                pct(c.rate("shake")),
                recovery_text(c) if row.recovery else "-",
                paper_text(row, False),
            ]
        )
    head = ["noise-free, unseen objects", "lift %", "shake %"]
    head += ["recovery s median / mean (recovered)", "paper: lift / shake / recovery s"]
    lines = _md_table(head, body)
    return "\n".join(lines) + f"\n\nFull table, intervals, noise and figures: [{link}]({link}).\n"


def render_markdown(
    meta: dict,
    records: list[dict],
    out: Path,
    note: str | None = None,
    seeds: list[tuple[dict, list[dict]]] | None = None,
) -> str:
    cs = cells(records)
    rows = [r for r in meta["identity"]["rows"]]
    sessions = meta.get("sessions", [])
    wall = sum(s.get("wall_s", 0.0) for s in sessions)
    n_trials = len(records)
    ident = meta["identity"]
    idx = ident["indices"]
    L: list[str] = []
    L.append("# Results: the paper's Table I on this stack")
    L.append("")
    L.append(
        f"Generated by `grasp_report` from the stored trials of `{meta['command']}` "
        f"({n_trials} trials, {len(ident['objects'])} objects); do not edit by hand, rerun "
        "`grasp_report`."
        + (" **Quick mode: a CI-sized run, not the table.**" if meta.get("quick") else "")
    )
    L.append("")
    L.append("## Table I")
    L.append("")
    L.append(
        "Per row: lift and shake success % with the 95 % Wilson interval and the number of "
        "trials, recovery time median / mean in s with the fraction of failure events "
        "recovered (recovery rows, lift trials), and the median ground travel of the object "
        "between the first hand contact and the lift (cm, lift trials). The paper's figures "
        f"(lift / shake / recovery s) are from {PAPER_SOURCE}."
    )
    L.append("")
    head = ["row", "noise", "lift %", "shake %", "recovery s (recovered)", "travel cm", "paper"]
    body = []
    for name in rows:
        row = table.ROW_BY_NAME[name]
        for noise in table.NOISES:
            c = cs.get((name, noise))
            if c is None:
                continue
            body.append(
                [
                    row.label,
                    "noisy" if noise else "noise-free",
                    rate_ci(c, "lift"),
                    rate_ci(c, "shake"),
                    recovery_text(c) if row.recovery else "-",
                    travel_text(c),
                    paper_text(row, noise),
                ]
            )
    L += _md_table(head, body)
    L.append("")
    L.append("How each row relates to training:")
    L.append("")
    env = meta.get("env_config", {})
    for name in rows:
        row = table.ROW_BY_NAME[name]
        key = TRAINING_KEYS.get(row.task)
        train = "" if key is None else f" This policy's training env: {key} = {env.get(key)}."
        L.append(f"- **{row.label}** (trial task `{row.task}`): {row.setting}.{train}")
    L.append("")
    L += stack_lines(records)
    L.append("## Goals (noise-free unless stated)")
    L.append("")
    checks = goal_checks(cs)
    L += _md_table(["goal", "measured", "target", "mark"], [list(c) for c in checks])
    L.append("")
    L.append(
        "The hand's minimum recovery time: reopen every proximal joint from the grasp angle q "
        "to the trial runner's reopened angle and close it again at the rate-limited flexion "
        "speed, then hold the secured grasp: 2 (q - REOPENED_ANGLE) / QDOT_MAX + SECURE_HOLD, "
        "with q the close-fingers key state's middle angle (close fingers) or the shallow "
        "grasp's closing target (shallow grasp, push); `report.min_recovery_time`."
    )
    L.append("")
    if seeds:
        L.append("## Trained seeds (noise-free)")
        L.append("")
        L.append(
            "The same rows for each seed's policy, from their own stored tables: "
            + ", ".join(f"`{m['command']}`" for m, _ in seeds)
            + "."
        )
        L.append("")
        L += seed_lines(cs, seeds)
        L.append("")
    L.append("## Per object (successes / trials)")
    for noise in table.NOISES:
        if not any(r["noise"] == noise for r in records):
            continue
        L.append("")
        L.append(f"### {'Noisy' if noise else 'Noise-free'} cloud")
        L.append("")
        L += per_object_lines(records, rows, noise)
    L.append("")
    L.append("## Failure reasons (trials)")
    L.append("")
    L.append(
        "One reason per failed trial, the earliest: the interaction ended by a self-collision "
        "or the hand on the ground, no secured grasp before the lift (missed), else lost in "
        "the lift test (slipped) or in the shake test (dropped). The last column counts "
        "outer-surface contacts while reopening among the trials with a failure event."
    )
    L.append("")
    L += reason_lines(records, rows)
    L.append("")
    L.append("## How it was run")
    L.append("")
    L.append(f"- Command: `{meta['command']}`; report: `grasp_report --results <that --out>`.")
    L.append(f"- Policy: `{ident['model']}` (card: {json.dumps(meta.get('model_card', {}))}).")
    bp = meta.get("baseline_params", {})
    L.append(
        f"- Baseline: threshold {bp.get('threshold')} m, torque {bp.get('torque')} N m "
        "(`BaselineParams`, from `baseline_search`); restart after "
        f"{bp.get('fail_steps')} steps farther than {bp.get('restart_distance')} m, backing off "
        f"{bp.get('backoff_steps')} steps at {bp.get('backoff_speed')} m/s."
    )
    bs = meta.get("baseline_search") or {}
    if bs:
        L.append(
            f"- Baseline search behind it: `{bs.get('command')}` on {bs.get('objects')}, best "
            f"{json.dumps(bs.get('best'))} (`grasp_policy_node/data/baseline_search.json`; rerun "
            "`baseline_search` whenever the simulator changes)."
        )
    L.append(f"- Objects: {', '.join(o['name'] for o in ident['objects'])}.")
    L.append(
        f"- Trial indices {idx[0]}-{idx[-1]} of the table's range "
        f"{meta['index_ranges']['table'][0]}-{meta['index_ranges']['table'][1]} "
        f"(all ranges: {json.dumps(meta['index_ranges'])}); seeds: {meta['seed_rule']}; lift and "
        "shake are separate trials of the same seeds."
    )
    L.append(f"- Wall time: {wall / 60:.1f} min over {len(sessions)} session(s).")
    for i, s in enumerate(sessions, 1):
        g, m, p = s.get("git", {}), s.get("machine", {}), s.get("probe", {})
        L.append(
            f"- Session {i}: {s.get('started')} to {s.get('ended', '?')}, {s.get('jobs')} jobs / "
            f"{s.get('trials')} trials in {s.get('wall_s', 0.0) / 60:.1f} min on "
            f"{s.get('workers')} process(es); git {g.get('commit')}"
            f"{' (working tree modified)' if g.get('dirty') else ''}; {m.get('cpu')}, "
            f"{m.get('cpus')} CPUs (load {m.get('load')} at the start); "
            f"{p.get('text') or p.get('error')}."
        )
    L.append("")
    L.append("## Figures")
    L.append("")
    fig_dir = out.parent / FIGURES_DIR
    info_path = fig_dir / "figures.json"
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    for fname, caption in FIGURES.values():
        made = info.get(fname, {})
        if (fig_dir / fname).exists():
            L.append(f"![{caption}]({FIGURES_DIR}/{fname})")
            L.append("")
            src = made.get("source")
            L.append(f"*{caption}.*" + (f" From: {src}." if src else ""))
        else:
            why = made.get("note") or "run `grasp_report --figures`"
            L.append(f"- {caption}: not rendered ({why}).")
        L.append("")
    L.append("## Closing note")
    L.append("")
    short = [c for c in checks if c[3] == "short"]
    L.append(
        f"{sum(c[3] == 'met' for c in checks)} goal checks met, {len(short)} short, "
        f"{sum(c[3] == 'not measured' for c in checks)} not measured."
        + ("" if not short else " Short: " + "; ".join(f"{c[0]} ({c[1]})" for c in short) + ".")
    )
    if note:
        L.append("")
        L.append(note.strip())
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="grasp_report", description=__doc__.split("\n")[0])
    ap.add_argument("--results", default="results/table", help="a grasp_table --out folder")
    ap.add_argument("--out", default="docs/results.md", help="the report (figures beside it)")
    ap.add_argument("--figures", action="store_true", help="render the figures (replays)")
    ap.add_argument(
        "--only",
        help="with --figures: comma-separated subset of "
        + ",".join(k for k in FIGURES if k != "fig8_eval"),
    )
    ap.add_argument("--curves", help="run folder with progress.csv/eval.csv for Fig. 8")
    ap.add_argument("--note", help="markdown file appended to the closing note")
    ap.add_argument(
        "--seed-results",
        nargs="+",
        default=[],
        metavar="DIR",
        help="grasp_table folders of the recipe's trained seeds (static and recovery rows)",
    )
    ap.add_argument("--headline", action="store_true", help="print the README's short table")
    args = ap.parse_args(argv)
    try:
        meta, records = load(Path(args.results))
    except (FileNotFoundError, json.JSONDecodeError) as e:
        ap.error(f"--results: {e}")
    if args.headline:
        print(headline(meta, records), end="")
        return 0
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.figures:
        from grasp_learning import figures

        only = None if args.only is None else set(args.only.split(","))
        figures.render_all(meta, records, out.parent / FIGURES_DIR, only, args.curves)
    note = Path(args.note).read_text() if args.note else None
    try:
        seeds = [load(Path(d)) for d in args.seed_results]
    except (FileNotFoundError, json.JSONDecodeError) as e:
        ap.error(f"--seed-results: {e}")
    out.write_text(render_markdown(meta, records, out, note, seeds))
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
