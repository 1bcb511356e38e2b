"""`grasp_eval`: success rates of a policy over objects, tasks and conditions (paper Table I).

Every trial goes through `grasp_learning.trial.run_trials` (fixed seeds per object, task and
trial index), so the numbers are those of training's evaluation and the node tests.

    grasp_eval --policy learned --model models/ppo_grasp --objects test --tasks static,slide \\
        --both --test both --trials 10 --out results.json
    grasp_eval --policy scripted --objects cube my_meshes/ --tasks close_fingers

--objects takes `train`, `test`, `all`, known names (cube, YCB ids) and paths to an STL/OBJ
file or a folder of them. The table (stdout) gives per task and noise condition, over all the
objects: lift and shake success, mean recovery time with the fraction of failure events
recovered (reactive and key-state tasks), and the clean-reopen fraction (success without any
outer-surface contact) for the key states. Progress goes to stderr; --out gets every trial
(`TrialResult.as_dict`) and the summaries (`trial.summarize`) per object and over objects.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from grasp_learning import trial
from grasp_learning.config import EnvConfig, default_config
from grasp_msgs_py.services import KEY_STARTS


def resolve_objects(items: list[str]) -> list:
    """ObjectSpecs for `train`/`test`/`all`, names and mesh files or folders (in order, once)."""
    from grasp_sim_node import objects as objmod

    specs, seen = [], set()
    for item in items:
        if item in ("train", "test", "all"):
            names = {
                "train": objmod.TRAIN_OBJECTS,
                "test": objmod.TEST_OBJECTS,
                "all": objmod.KNOWN_OBJECTS,
            }[item]
            new = [objmod.load_object(n) for n in names]
        elif Path(item).expanduser().is_dir():
            new = objmod.load_folder(item)
        else:
            new = [objmod.load_object(item)]
        for s in new:
            if s.name in seen:
                continue
            seen.add(s.name)
            specs.append(s)
    return specs


def parse_tasks(text: str) -> list[str]:
    tasks = [t.strip() for t in text.split(",") if t.strip()]
    if tasks == ["all"]:
        return list(trial.TASKS)
    bad = [t for t in tasks if t not in trial.TASKS]
    if bad or not tasks:
        raise ValueError(f"unknown task(s) {bad or [text]}; known: {','.join(trial.TASKS)} or all")
    return list(dict.fromkeys(tasks))


def load_env_config(path: str | None, card: dict | None) -> EnvConfig:
    """--config (an experiment file's "env" section, or a bare env dict), else the model
    card's training env (a learned policy runs in the env it was trained in), else default;
    without the privileged block either way (a policy reads S alone)."""
    if path is not None:
        d = json.loads(Path(path).read_text())
        d = d.get("env", {} if any(k in d for k in ("total_timesteps", "seed")) else d)
        d.pop("comment", None)
    else:
        d = ((card or {}).get("config") or {}).get("env") or default_config().to_dict()
    return EnvConfig.from_dict({**d, "privileged_state": False})


def make_policy(kind: str, model: str, cfg: EnvConfig):
    """A factory n -> policy for a batch of n trials (the scripted one keeps per-env state)."""
    if kind == "scripted":
        from grasp_policy_node.scripted import ScriptedPolicy

        return lambda n: ScriptedPolicy(n, scale=cfg.action)
    from grasp_policy_node.policy import LearnedPolicy

    policy = LearnedPolicy(model)
    return lambda n: policy


def _clean(x):
    """JSON-safe: NaN/inf -> None, recursively."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.0f}"


def table(rows: list[dict], tests: list[str]) -> str:
    """Table I: per task and noise condition, over objects."""
    by = {(r["task"], r["noise"], r["test"]): r for r in rows}
    keys = list(dict.fromkeys((r["task"], r["noise"]) for r in rows))
    head = f"{'task':14s} {'noise':5s} {'n':>4s}"
    head += "".join(f" {t + ' %':>7s}" for t in tests)
    head += f" {'recovery s (recovered)':>23s} {'clean reopen':>12s} {'no outer at all':>15s}"
    lines = [head, "-" * len(head)]
    for task, noise in keys:
        first = by[(task, noise, tests[0])]
        line = f"{task:14s} {'on' if noise else 'off':5s} {first['n']:4d}"
        line += "".join(f" {_pct(by[(task, noise, t)]['success_rate']):>7s}" for t in tests)
        rec = "-"
        if task in trial.RECOVERY_TASKS:
            frac = first.get("recovered_fraction")
            mean = first.get("recovery_time_mean")
            rec = f"{'-' if mean is None else f'{mean:.2f}'} ({_pct(frac)} %)"
        clean = strict = "-"
        if task in KEY_STARTS:
            clean = _pct(first["clean_reopen_success"]) + " %"
            strict = _pct(first.get("recovered_without_any_outer_contact")) + " %"
        line += f" {rec:>23s} {clean:>12s} {strict:>15s}"
        lines.append(line)
    return "\n".join(lines)


def per_object_table(rows: list[dict], tests: list[str]) -> str:
    """Success % per object (rows) and task/noise/test (columns)."""
    cols = list(dict.fromkeys((r["task"], r["noise"], r["test"]) for r in rows))
    objs = list(dict.fromkeys(r["obj"] for r in rows))
    by = {(r["obj"], r["task"], r["noise"], r["test"]): r for r in rows}
    names = [f"{t[:8]}{'/n' if n else ''}/{x[0]}" for t, n, x in cols]
    width = max(len(o) for o in objs + ["object"])
    lines = [f"{'object':{width}s}" + "".join(f" {c:>12s}" for c in names)]
    for o in objs:
        lines.append(
            f"{o:{width}s}" + "".join(f" {_pct(by[(o, *c)]['success_rate']):>12s}" for c in cols)
        )
    lines.append("(columns: task[/n = with noise]/l = lift, s = shake; success %)")
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="grasp_eval",
        description=__doc__.split("\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.split("\n")[2:]),
    )
    ap.add_argument("--policy", choices=("learned", "scripted"), default="learned")
    ap.add_argument("--model", default="models/ppo_grasp", help="learned policy directory")
    ap.add_argument(
        "--objects",
        nargs="+",
        default=["train"],
        metavar="SET|NAME|PATH",
        help="train, test, all, object names, mesh files or folders",
    )
    ap.add_argument(
        "--tasks", default="static", help=f"comma-separated: {','.join(trial.TASKS)} or all"
    )
    noise = ap.add_mutually_exclusive_group()
    noise.add_argument(
        "--noise",
        dest="noise",
        action="store_const",
        const="on",
        help="Eq. 7 point noise (sigma 1 cm) on the cameras' clouds",
    )
    noise.add_argument(
        "--no-noise", dest="noise", action="store_const", const="off", help="noise-free (default)"
    )
    noise.add_argument(
        "--both", dest="noise", action="store_const", const="both", help="with and without noise"
    )
    ap.add_argument("--test", choices=("lift", "shake", "both"), default="lift")
    ap.add_argument("--trials", type=int, default=10, help="trials per object and condition")
    ap.add_argument(
        "--first-trial",
        type=int,
        default=0,
        metavar="I",
        help="trial indices I .. I+trials-1 (seeds follow the index; 0-9 are the ones "
        "training's evaluation selects on)",
    )
    ap.add_argument(
        "--range",
        choices=tuple(trial.RANGES),
        help="the trials of one named index range of grasp_learning.trial (sets --first-trial "
        "and --trials): "
        + ", ".join(f"{k} {v.start}-{v.stop - 1}" for k, v in trial.RANGES.items()),
    )
    ap.add_argument("--config", help="env config JSON (an experiment file's env section)")
    ap.add_argument("--out", help="results JSON")
    ap.add_argument(
        "--record",
        action="store_true",
        help="also record the summary in the learned model's card (policy.json: "
        "'evaluations', keyed by this command line)",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if args.range is not None:
        if "--first-trial" in (argv if argv is not None else sys.argv[1:]):
            ap.error("--range sets the trial indices: drop --first-trial")
        r = trial.RANGES[args.range]
        args.first_trial, args.trials = r.start, len(r)
    if args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")
    if args.first_trial < 0:
        ap.error(f"--first-trial must be >= 0, got {args.first_trial}")
    indices = range(args.first_trial, args.first_trial + args.trials)
    try:
        tasks = parse_tasks(args.tasks)
    except ValueError as e:
        ap.error(f"--tasks: {e}")
    noises = {"on": [True], "off": [False], "both": [False, True]}[args.noise or "off"]
    tests = ["lift", "shake"] if args.test == "both" else [args.test]
    if args.out:
        parent = Path(args.out).expanduser().resolve().parent
        if not parent.is_dir() or not os.access(parent, os.W_OK):
            ap.error(f"--out: cannot write {args.out} (no writable folder {parent})")
    if args.record and args.policy != "learned":
        ap.error("--record writes into a learned model's card: use it with --policy learned")
    if args.config is not None and not Path(args.config).is_file():
        ap.error(f"--config: no such file {args.config}")

    from grasp_sim_node.objects import MeshError

    card = None
    if args.policy == "learned":
        from grasp_policy_node.policy import PolicyLoadError, read_card

        try:
            card = read_card(args.model)
        except PolicyLoadError as e:
            ap.error(f"--model: {e}")
    try:
        cfg = load_env_config(args.config, card)
    except (OSError, ValueError, TypeError, AttributeError) as e:
        ap.error(f"--config: {args.config or args.model}: bad env config ({e})")
    try:
        specs = resolve_objects(args.objects)
    except MeshError as e:
        ap.error(f"--objects: {e}")
    try:
        policy_for = make_policy(args.policy, args.model, cfg)
    except Exception as e:  # PolicyLoadError and friends: name the model
        ap.error(f"--model: {e}")

    results: list[trial.TrialResult] = []
    summaries: list[dict] = []
    runs = [(s, t, n, x) for s in specs for t in tasks for n in noises for x in tests]
    t_start = time.time()
    for k, (spec, task, noise, test) in enumerate(runs, 1):
        t0 = time.time()
        res = trial.run_trials(
            policy_for(args.trials), spec, task, indices, noise=noise, test=test, config=cfg
        )
        results += res
        summaries.append(
            {"obj": spec.name, "task": task, "noise": noise, "test": test, **trial.summarize(res)}
        )
        ok = sum(r.success for r in res)
        cond = f"{spec.name} {task} noise={'on' if noise else 'off'} {test}"
        print(
            f"[{k}/{len(runs)}] {cond}: {ok}/{len(res)} ({time.time() - t0:.1f} s)",
            file=sys.stderr,
            flush=True,
        )
    overall = []
    for task in tasks:
        for noise in noises:
            for test in tests:
                sel = [r for r in results if r.task == task and r.noise == noise and r.test == test]
                names = [s.name for s in specs]
                overall.append(
                    {
                        "task": task,
                        "noise": noise,
                        "test": test,
                        "objects": names,
                        **trial.summarize(sel),
                    }
                )
    label = args.policy + (f" ({args.model})" if args.policy == "learned" else "")
    print(
        f"policy: {label}; {len(specs)} object(s): {', '.join(s.name for s in specs)}; "
        f"{args.trials} trial(s) each (indices {indices.start}-{indices.stop - 1}); "
        f"{time.time() - t_start:.0f} s"
    )
    print(table(overall, tests))
    if len(specs) > 1:
        print()
        print(per_object_table(summaries, tests))
    if args.out:
        out = {
            "policy": args.policy,
            "model": args.model if args.policy == "learned" else None,
            "objects": [{"name": s.name, "source": s.source} for s in specs],
            "tasks": tasks,
            "noise": noises,
            "tests": tests,
            "trials": args.trials,
            "first_trial": args.first_trial,
            "env_config": cfg.to_dict(),
            "overall": overall,
            "summaries": summaries,
            "results": [r.as_dict() for r in results],
        }
        Path(args.out).expanduser().write_text(
            json.dumps(_clean(out), indent=2, allow_nan=False) + "\n"
        )
        print(f"wrote {args.out}", file=sys.stderr)
    if args.record:
        record_in_card(args.model, argv if argv is not None else sys.argv[1:], overall, summaries)
    return 0


def record_in_card(
    model_dir: str, argv: list[str], overall: list[dict], summaries: list[dict]
) -> Path:
    """Add one evaluation (its command, overall and per-object figures) to the model card.

    Keyed by the command's conditions, so re-running the same evaluation replaces its entry;
    the weights file is untouched.
    """
    from grasp_learning.export import git_commit
    from grasp_policy_node.policy import CARD, read_card

    card = read_card(model_dir)
    key = " ".join(a for a in argv if a not in ("--record",))
    entry = {
        "command": f"grasp_eval {key}",
        "git_commit": git_commit(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "overall": overall,
        "per_object": summaries,
    }
    card.setdefault("evaluations", {})[key] = _clean(entry)
    path = Path(model_dir) / CARD
    path.write_text(json.dumps(card, indent=2, allow_nan=False) + "\n")
    print(f"recorded in {path}", file=sys.stderr)
    return path


if __name__ == "__main__":
    sys.exit(main())
