"""docs/training.md from the recipe's stored runs: seeds, budgets, wall time, selection curves
against env steps and wall time, and each seed's gate, regenerated from `results/<run>/` alone.

    grasp_training_report --collect runs/grasp_s1 --as grasp_s1   # copy a run's small logs
    grasp_training_report                                          # rewrite docs/training.md

A collected run folder holds `config.json`, `progress.csv`, `eval.csv`,
`eval_close_fingers.csv`, `run.json` (command, seed, commit, machine, when `grasp_train` wrote
one), once gated, `gate/gate.json` + `gate/trials.jsonl` (`grasp_gate --out`), and the
learning-curve points of saved policies, `curve/<steps>/` (`grasp_gate --curve --model
runs/<run>/policies/<steps> --out runs/<run>/curve/<steps>`, trials 50-59).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from grasp_learning import gate
from grasp_learning.plot import LogError, read_eval, read_progress
from grasp_learning.selection import selected

ROOT = Path(__file__).resolve().parents[3]
RESULTS = ROOT / "results"
DOC = ROOT / "docs" / "training.md"
SMALL = ("config.json", "progress.csv", "eval.csv", "eval_close_fingers.csv", "run.json")


def collect(run: Path, name: str, results: Path = RESULTS, note: str | None = None) -> Path:
    """Copy a run's small logs (and its gate, if any) to results/<name>/. `note` (what ran
    beside it, how it was stopped) goes into the copy's run.json, printed under the run; a
    collect without one keeps the note an earlier collect stored."""
    dst = results / name
    found = [f for f in SMALL if (run / f).exists()]
    if "progress.csv" not in found:
        raise SystemExit(f"{run}: no progress.csv (is this a grasp_train run folder?)")
    old_start, start = _first_start(dst / "run.json"), _first_start(run / "run.json")
    if old_start and start and old_start != start:
        raise SystemExit(
            f"{dst} holds another run (started {old_start['started']} at "
            f"{str(old_start['git_commit'])[:7]}): its gate and curve points would mix with this "
            "one's; remove it first or collect with another --as"
        )
    dst.mkdir(parents=True, exist_ok=True)
    info = dst / "run.json"
    old = json.loads(info.read_text()).get("note") if info.exists() else None
    for f in found:
        shutil.copy2(run / f, dst / f)
    if note or old:
        data = json.loads(info.read_text()) if info.exists() else {}
        info.write_text(json.dumps({**data, "note": note or old}, indent=2) + "\n")
    gated = [run / "gate"] + sorted((run / "curve").glob("*"))
    for src in gated:
        for f in ("gate.json", "trials.jsonl", gate.IDENTITY_FILE):
            if (src / f).exists():
                to = dst / src.relative_to(run)
                to.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src / f, to / f)
    return dst


def _first_start(path: Path) -> dict | None:
    """What names a run: its first start's time and commit (run.json), None without one."""
    if not path.exists():
        return None
    info = json.loads(path.read_text())
    first = (info.get("starts") or [info])[0]
    return {"started": first.get("started"), "git_commit": first.get("git_commit")}


# The learning-curve points' figures: (column, gate.json line)
CURVE_LINES = (
    ("training objects, static lift", "training objects, static lift"),
    ("unseen static lift", "unseen static lift"),
    ("unseen close-fingers lift", "unseen close-fingers lift"),
    ("unseen close-fingers recovered", "unseen close-fingers recovered"),
)


def curve_points(folder: Path) -> list[dict]:
    """The stored learning-curve points of a run, by env steps: each CURVE_LINES figure."""
    out = []
    for path in sorted((folder / "curve").glob("*/gate.json")):
        v = json.loads(path.read_text())
        by = {x["line"]: x for x in v["lines"]}
        out.append(
            {
                "steps": int(path.parent.name),
                "wall_s": v.get("wall_s"),
                "figures": {col: by.get(line) for col, line in CURVE_LINES},
            }
        )
    return sorted(out, key=lambda p: p["steps"])


def _close_fingers(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    if not path.exists():
        return None
    rows = [r.split(",") for r in path.read_text().splitlines() if r.strip()]
    return np.array([float(r[0]) for r in rows]), np.array([float(r[2]) for r in rows])


def _diff(a, b, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two config dicts."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [
            d for k in sorted(set(a) | set(b)) for d in _diff(a.get(k), b.get(k), f"{prefix}{k}.")
        ]
    return [] if a == b else [prefix.rstrip(".")]


def recipe_differences(cfg: dict) -> list[str]:
    """What a stored run's config changed against today's recipe (seed and budget aside)."""
    from grasp_learning.config import EnvConfig
    from grasp_learning.train import RECIPE, TrainConfig

    recipe = json.loads(json.dumps(TrainConfig.from_file(RECIPE).to_dict()))  # as stored
    cfg = dict(cfg)
    try:  # env fields added since the run was stored took their defaults there: no difference
        cfg["env"] = json.loads(json.dumps(EnvConfig.from_dict(cfg["env"]).to_dict()))
    except (KeyError, TypeError, ValueError):
        pass  # an env config today's code cannot read: compared as stored
    # so did the trainer's (probe_repeats, ...): their defaults where the stored run has none
    defaults = json.loads(json.dumps(TrainConfig().to_dict()))
    cfg = {**{k: v for k, v in defaults.items() if k != "env"}, **cfg}
    return [k for k in _diff(cfg, recipe) if k not in ("seed", "total_timesteps")]


def gate_rig(folder: Path) -> str:
    """Which camera rig a stored gate's clouds were cast from: "this" (the tree's own,
    `cameras.rig_record`), "another", or "unrecorded" (a gate stored before gates named it)."""
    from grasp_sim_node.cameras import rig_record

    path = folder / gate.IDENTITY_FILE
    if not path.exists():
        return "unrecorded"
    return "this" if json.loads(path.read_text()).get("cameras") == rig_record() else "another"


RIG_WORDS = {
    "this": "cast from this tree's camera rig",
    "another": "cast from **another camera rig** than this tree's",
    "unrecorded": "its camera rig **not recorded** (stored before gates named theirs)",
}


def read_gate(folder: Path) -> dict | None:
    """A stored gate's verdicts and camera rig (`rig`: gate_rig's word); what its trials say
    about unrecovered trials is recomputed from its `trials.jsonl` when its `gate.json`
    predates that field."""
    if not (folder / "gate.json").exists():
        return None
    v = json.loads((folder / "gate.json").read_text())
    if "recovery_misses" not in v and (folder / "trials.jsonl").exists():
        v["recovery_misses"] = gate.recovery_misses(gate.load_trials(folder / "trials.jsonl"))
    v["rig"] = gate_rig(folder)
    return v


def summarize_run(folder: Path) -> dict:
    cfg = json.loads((folder / "config.json").read_text())
    prog = read_progress(folder / "progress.csv")
    ev = read_eval(folder / "eval.csv")
    cf = _close_fingers(folder / "eval_close_fingers.csv")
    info = json.loads((folder / "run.json").read_text()) if (folder / "run.json").exists() else {}
    gate_v = read_gate(folder / "gate")
    out = {
        "name": folder.name,
        "seed": cfg["seed"],
        "budget": cfg["total_timesteps"],
        "steps": int(prog["steps"][-1]),
        "wall_s": float(prog["wall_s"][-1]),
        "fps_median": float(np.nanmedian(prog["fps"])),
        "info": info,
        "differs": recipe_differences(cfg),
        "gate": gate_v,
        "curve": curve_points(folder),
        "evals": 0,
    }
    if ev is not None:
        i = int(np.argmax(ev["lift"]))
        first90 = np.flatnonzero(ev["lift"] >= 0.9 - 1e-9)
        out.update(
            evals=len(ev["steps"]),
            best_lift=float(ev["lift"][i]),
            best_lift_steps=int(ev["steps"][i]),
            last_lift=float(ev["lift"][-1]),
            first_90=(
                (int(ev["steps"][first90[0]]), float(ev["wall_s"][first90[0]]))
                if len(first90)
                else None
            ),
        )
    if cf is not None:
        out["best_close_fingers"] = float(cf[1].max())
        out["last_close_fingers"] = float(cf[1][-1])
    if ev is not None:
        rec = {} if cf is None else dict(zip(cf[0].astype(int), cf[1], strict=True))
        evals = [
            {"steps": int(n), "lift_success": float(v), "close_fingers_recovered": rec.get(int(n))}
            for n, v in zip(ev["steps"], ev["lift"], strict=True)
        ]
        out["selected"] = selected(evals, float(cfg.get("select_tolerance", 0.0)))
    return out


def figure(folders: list[Path], out: Path) -> Path:
    """Selection figures (training-object lift, close-fingers recovery) against env steps and
    wall time, one line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), squeeze=False)
    for folder in folders:
        ev = read_eval(folder / "eval.csv")
        cf = _close_fingers(folder / "eval_close_fingers.csv")
        if ev is None:
            continue
        for col, x, unit in ((0, ev["steps"] / 1e6, "M env steps"), (1, ev["wall_s"] / 3600, "h")):
            axes[0, col].plot(x, 100 * ev["lift"], marker="o", ms=3, label=folder.name)
            axes[0, col].set_xlabel(unit)
            axes[0, col].set_ylabel("training-object lift (%)")
        if cf is not None:
            wall = np.interp(cf[0], ev["steps"], ev["wall_s"])
            for col, x in ((0, cf[0] / 1e6), (1, wall / 3600)):
                axes[1, col].plot(x, 100 * cf[1], marker="o", ms=3, label=folder.name)
        axes[1, 0].set_xlabel("M env steps")
        axes[1, 1].set_xlabel("h")
        for col in (0, 1):
            axes[1, col].set_ylabel("close-fingers recovered (%)")
    for ax in axes.flat:
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Model-selection figures of the recipe's runs (trials 0-9 and 100-104)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def shown_command(argv: list[str]) -> str:
    """The recorded `grasp_train` command as typed from the repository root: an absolute path
    into a checkout's `runs/` or `configs/` (a run started from another worktree) loses the
    checkout's own prefix, so the report shows no machine's paths."""
    out = []
    for a in argv:
        for part in ("/runs/", "/configs/"):
            if a.startswith("/") and part in a:
                a = a[a.rindex(part) + 1 :]
                break
        out.append(a)
    return " ".join(out)


def _selected(ev: dict | None) -> str:
    """The evaluation the run's best/ (the policy gated) holds, replayed from its eval logs."""
    if ev is None:
        return "-"
    return (
        f"{_pct(ev['lift_success'])}, {_pct(ev.get('close_fingers_recovered'))} "
        f"({ev['steps'] / 1e6:.2f} M)"
    )


def curve_lines(s: dict, folder: Path) -> list[str]:
    """The learning-curve points' table: the gate's headline figures at saved policies."""
    prog = read_progress(folder / "progress.csv")
    head = ["env steps", "training wall time"] + [c for c, _ in CURVE_LINES]
    lines = [
        f"Learning-curve points (trials 50-59, noise-free, 10 per object; `grasp_gate --curve "
        f"--model runs/{s['name']}/policies/<steps> --out runs/{s['name']}/curve/<steps>`):",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for p in s["curve"]:
        wall = float(np.interp(p["steps"], prog["steps"], prog["wall_s"]))
        cells = []
        for col, _ in CURVE_LINES:
            x = p["figures"].get(col)
            cells.append(
                "-" if not x or x["value"] is None else f"{_pct(x['value'])} ({x['k']}/{x['n']})"
            )
        lines.append(
            f"| {p['steps'] / 1e6:.2f} M | {wall / 3600:.2f} h | " + " | ".join(cells) + " |"
        )
    return lines + [""]


SHIPPED_GATE = Path("ppo_grasp") / "gate" / "gate.json"  # the shipped policy's gate, stored


def ship_lines(results: Path, runs: list[tuple[Path, dict]]) -> list[str]:
    """The ship decision from the stored gates: the passing seed that scores best on the
    selection range replaces models/ppo_grasp unless the shipped policy, on the same gate,
    passes more lines (ties: the mean of the gate's percentages)."""
    shipped = read_gate(results / SHIPPED_GATE.parent)
    if shipped is None:
        return []
    lines = [
        "## The shipped policy on the same gate",
        "",
        f"`models/ppo_grasp` on the rate-limited simulator, the same trials "
        f"(`grasp_gate --model models/ppo_grasp --out results/{SHIPPED_GATE.parent}`), "
        f"{RIG_WORDS[shipped['rig']]}:",
        "",
        gate.table(shipped),
        "",
    ]
    passing = [
        s for _f, s in runs if s["gate"] is not None and s["gate"]["all_pass"] and not s["differs"]
    ]
    if passing and (shipped["rig"] != "this" or any(s["gate"]["rig"] != "this" for s in passing)):
        lines.append(
            "**Ship decision pending**: a seed passes the gate, but the gates to compare were not "
            "all cast from this tree's camera rig; gate them again into fresh folders first."
        )
        return lines + [""]
    if not passing:
        gated = [s for _f, s in runs if s["gate"] is not None and not s["differs"]]
        best = max(gated, key=lambda s: s["gate"]["passed"], default=None)
        lines.append(
            "**Ship decision: `models/ppo_grasp` stays**: no seed of the recipe passes the gate"
            + (
                f" (the best, `{best['name']}`, passes {best['gate']['passed']} of "
                f"{len(best['gate']['lines'])} lines; the shipped policy {shipped['passed']}"
                + (
                    ""
                    if shipped["rig"] == best["gate"]["rig"] == "this"
                    else "; the two not both cast from this tree's camera rig"
                )
                + ")."
                if best
                else "."
            )
        )
    else:
        cand = max(passing, key=lambda s: (s.get("selected") or {}).get("lift_success", 0.0))
        g = cand["gate"]
        better = (g["passed"], g["mean_of_percentages"]) > (
            shipped["passed"],
            shipped["mean_of_percentages"],
        )
        lines.append(
            f"**Ship decision: `{cand['name']}`** (best selection lift among the passing seeds) "
            + (
                "replaces `models/ppo_grasp`"
                if better
                else f"does not replace `models/ppo_grasp`, which passes {shipped['passed']} lines"
            )
            + f": {g['passed']} against {shipped['passed']} lines."
        )
    return lines + [""]


def report(results: Path = RESULTS, doc: Path = DOC) -> str:
    folders = sorted(p for p in results.glob("grasp_s*") if (p / "progress.csv").exists())
    lines = [
        "# Training: the recipe, its seeds and its gate",
        "",
        "Generated by `grasp_training_report` from `results/grasp_s*/` (do not edit by hand).",
        "",
        "The recipe is `configs/grasp.json`; each seed is one command from random weights:",
        "",
        "```bash",
        "grasp_train --config configs/grasp.json --run runs/grasp_s<N> --seed <N>",
        "grasp_gate --model runs/grasp_s<N>/best --out runs/grasp_s<N>/gate",
        "grasp_training_report --collect runs/grasp_s<N> --as grasp_s<N> && grasp_training_report",
        "```",
        "",
    ]
    if not folders:
        lines += ["No run of the recipe is stored yet.", ""]
    runs = []
    for f in folders:
        try:
            runs.append((f, summarize_run(f)))
        except (LogError, OSError, KeyError, ValueError) as e:
            lines += [f"- `{f.name}`: unreadable ({e})"]
    if runs:
        lines += [
            "| run | seed | budget | steps reached | wall time | median env steps/s | "
            "evaluations | best selection lift (at) | gated (best/): lift, close fingers (at) | "
            "last lift | close fingers (best / last) | first 90 % lift | gate |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for _f, s in runs:
            first = s.get("first_90")
            g = s["gate"]
            lines.append(
                f"| `{s['name']}` | {s['seed']} | {s['budget'] / 1e6:.1f} M | "
                f"{s['steps'] / 1e6:.2f} M | {s['wall_s'] / 3600:.2f} h | {s['fps_median']:.0f} | "
                f"{s['evals']} | {_pct(s.get('best_lift'))} "
                f"({s.get('best_lift_steps', 0) / 1e6:.2f} M) | {_selected(s.get('selected'))} | "
                f"{_pct(s.get('last_lift'))} | {_pct(s.get('best_close_fingers'))} / "
                f"{_pct(s.get('last_close_fingers'))} | "
                + ("-" if not first else f"{first[0] / 1e6:.2f} M, {first[1] / 3600:.2f} h")
                + " | "
                + ("not gated" if g is None else f"{g['passed']}/{len(g['lines'])} lines")
                + " |"
            )
        lines.append("")
        png = doc.parent / "training" / "selection_curves.png"
        figure([f for f, _ in runs], png)
        lines += [f"![selection curves]({png.relative_to(doc.parent).as_posix()})", ""]
        for _f, s in runs:
            lines += [f"## `{s['name']}`", ""]
            info = s["info"]
            if info:
                starts = info.get("starts") or [info]
                first = starts[0]
                lines += [
                    f"- command: `{shown_command(first.get('argv', []))}`"
                    + (
                        f", resumed {len(starts) - 1} time(s) (`--resume`)"
                        if len(starts) > 1
                        else ""
                    ),
                    f"- commit {first.get('git_commit', '?')}, machine: {first.get('cpu', '?')}, "
                    f"{first.get('cpus', '?')} CPUs; started {first.get('started', '?')}",
                ]
                lines += [
                    f"- start {k} ({st.get('started', '?')}, load {st.get('load', '?')}): "
                    f"{st['probe'].get('text') or st['probe'].get('error')}"
                    for k, st in enumerate(starts, 1)
                    if st.get("probe")
                ]
                if info.get("note"):
                    lines.append(f"- {info['note']}")
            if s["differs"]:
                lines.append(
                    "- **not today's recipe**: its config differs from `configs/grasp.json` in "
                    + ", ".join(f"`{k}`" for k in s["differs"])
                )
            if s["steps"] < s["budget"]:
                lines.append(
                    f"- **stopped at {s['steps']:,} of its {s['budget']:,} steps**: "
                    "not a finished run of the recipe."
                )
            if s["gate"] is None:
                lines.append("- not gated yet (`grasp_gate`).")
            else:
                lines += [f"- the gate: {RIG_WORDS[s['gate']['rig']]}", "", gate.table(s["gate"])]
            lines.append("")
            if s["curve"]:
                lines += curve_lines(s, _f)
    lines += ship_lines(results, runs)
    tp = results / "train_throughput.json"
    if tp.exists():
        t = json.loads(tp.read_text())
        lines += [
            "## Training speed",
            "",
            "`python benchmarks/train_throughput.py --json results/train_throughput.json`: "
            f"training {np.median(t['training']):.0f} env steps/s against the env's best "
            f"two-worker rate {np.median(t['env_best_two_workers']):.0f} (ratio "
            f"{t['ratio']:.2f}, goal >= 0.80)"
            + (
                f"; evaluation {100 * t['eval_share']:.1f} % of the wall time (goal <= 10 %)"
                if "eval_share" in t
                else ""
            )
            + f". Machine: {t.get('machine', {}).get('cpu', '?')}; probe before: "
            f"{t.get('probe_before_text', '?')}, after: {t.get('probe_after_text', '?')}",
            "",
            *_stage_lines(t),
        ]
    text = "\n".join(lines).rstrip() + "\n"
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(text)
    return text


def _stage_lines(t: dict) -> list[str]:
    """The benchmark's stages of one update cost: their rates and the update's share."""
    if not t.get("stages"):
        return []
    lines = ["| stage | share of the steps | training env steps/s (median) | update's share |"]
    lines.append("|---|---|---|---|")
    for i, st in enumerate(t["stages"]):
        runs = [rep[i] for rep in t["training_stages"]]
        values = ", ".join(f"{k} {v}" for k, v in st.items() if k != "share")
        lines.append(
            f"| {values} | {100 * st['share']:.0f} % | "
            f"{np.median([r['rate'] for r in runs]):.0f} | "
            f"{100 * np.median([r['update_share'] for r in runs]):.0f} % |"
        )
    return lines + [""]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="grasp_training_report", description=__doc__.split("\n")[0])
    ap.add_argument("--collect", type=Path, metavar="RUN", help="copy a run's small logs first")
    ap.add_argument("--as", dest="name", help="with --collect: the name under results/")
    ap.add_argument(
        "--note", help="with --collect: what ran beside the run, how it was stopped (kept)"
    )
    ap.add_argument("--results", type=Path, default=RESULTS)
    ap.add_argument("--doc", type=Path, default=DOC)
    args = ap.parse_args(argv)
    if args.collect is not None:
        print(collect(args.collect, args.name or args.collect.name, args.results, args.note))
    elif args.note or args.name:
        ap.error("--note and --as need --collect")
    report(args.results, args.doc)
    print(f"wrote {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
