"""`grasp_table`: the paper's Table I measured on our stack, stored trial by trial, resumable.

Rows (`ROWS`): the scripted baseline on static objects, the learned policy on static, sliding
("moving"), carried and pushed ("reactive") objects and from the two key initial states, and
the scripted baseline with restart on pushed objects. Each row runs on every object of
--objects (default: the 14 unseen ones) with the noise-free and the Eq. 7 noisy cloud, the
lift and the shake test as separate trials, at trial indices `trial.TABLE` (30-39).

A job is one cell of one object: (row, noise, test, object), its trials batched in one
simulation batch (`trial.run_trials`; a learned policy's batched inference depends on the
batch, so a job's trials always run together). Jobs are independent and picklable (`Job`,
`Context`, `run_job`): they run as Ray tasks (`grasp_learning.ray_jobs`, the layer the ablation
study uses: --workers at a time on this machine, or on the cluster of --address / RAY_ADDRESS),
and Ctrl-C or SIGTERM cancels the running ones. Each finished job appends its trials' records to
<out>/trials.jsonl; a rerun of the same command skips the jobs already stored. <out>/run.json
holds the command, the model, objects, indices, seeds' rule, git commit, machine and machine
probe of every session, and the wall time. `grasp_report` writes docs/results.md from them.

    grasp_table --model models/ppo_grasp --objects test --out results/table
    grasp_table --quick --out /tmp/table_quick   # 1 trial per cell on 2 objects (CI)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shlex
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from grasp_learning import trial
from grasp_sim_node.cameras import rig_record

REPO = Path(__file__).resolve().parents[3]
TRIALS_FILE = "trials.jsonl"
RUN_FILE = "run.json"
NOISES = (False, True)
TESTS = ("lift", "shake")


@dataclass(frozen=True)
class Row:
    """One row of Table I: which policy on which trial-runner task, and how it relates to
    training (the report prints `setting`)."""

    name: str
    label: str
    task: str
    policy: str  # "learned", "baseline" or "baseline_restart"
    setting: str
    paper: str | None = None  # the row of the paper's Table I it is compared with

    @property
    def recovery(self) -> bool:
        return self.task in trial.RECOVERY_TASKS


ROWS: tuple[Row, ...] = (
    Row(
        "baseline_static",
        "Baseline, static",
        "static",
        "baseline",
        "scripted reach-then-close baseline (no learning), threshold and torque grid-searched "
        "on the training objects (`baseline_search`)",
        "Baseline on Static Object",
    ),
    Row(
        "static",
        "Static",
        "static",
        "learned",
        "as trained (static objects, normal starts); objects unseen",
        "Static Object",
    ),
    Row(
        "moving",
        "Moving (slide)",
        "slide",
        "learned",
        "the paper's sliding object; zero-shot unless the policy's training config has p_slide > 0",
        "Moving Object",
    ),
    Row(
        "carried",
        "Carried",
        "carried",
        "learned",
        "a continuously driven object (beyond the paper); zero-shot unless p_carried > 0",
    ),
    Row(
        "reactive",
        "Reactive (push)",
        "reactive",
        "learned",
        "the object is pushed at 1.25 m/s when the hand comes within 2 cm; pushes are not in "
        "training (recovery is trained from the key states)",
        "Reactive Grasp",
    ),
    Row(
        "close_fingers",
        "Close-fingers recovery",
        "close_fingers",
        "learned",
        "Fig. 4's close-fingers key state, a training start (p_close_fingers)",
        "Close Fingers Recovery",
    ),
    Row(
        "shallow_grasp",
        "Shallow-grasp recovery",
        "shallow_grasp",
        "learned",
        "Fig. 4's shallow-grasp key state, a training start (p_shallow_grasp)",
        "Shallow Grasp Recovery",
    ),
    Row(
        "baseline_restart_reactive",
        "Baseline with restart, reactive",
        "reactive",
        "baseline_restart",
        "the scripted baseline that, when the object leaves its closing hand, reopens, backs "
        "off and runs its whole approach again",
    ),
)
ROW_BY_NAME = {r.name: r for r in ROWS}
# The stack rows: the first trials of the Static and Reactive rows again, through sim_node,
# perception_node and policy_node in lockstep (grasp_learning.stack_trials), noise-free, lift.
STACK_ROWS: tuple[Row, ...] = (
    Row(
        "stack_static",
        "Static, node stack",
        "static",
        "learned",
        "the Static row's first trials (same starts and seeds) through the three nodes",
    ),
    Row(
        "stack_reactive",
        "Reactive (push), node stack",
        "reactive",
        "learned",
        "the Reactive row's first trials (same starts, pushes and seeds) through the three nodes",
    ),
)
STACK_ROW_BY_NAME = {r.name: r for r in STACK_ROWS}
STACK_OF = {"stack_static": "static", "stack_reactive": "reactive"}  # the offline row beside it


@dataclass(frozen=True)
class Job:
    """One table cell on one object: its trials run batched in one process."""

    row: str
    noise: bool
    test: str
    obj: str

    @property
    def key(self) -> str:
        return job_key(self.row, self.noise, self.test, self.obj)


def job_key(row: str, noise: bool, test: str, obj: str) -> str:
    return f"{row}|{'noisy' if noise else 'clean'}|{test}|{obj}"


@dataclass
class Context:
    """Everything a job needs, picklable (ships to Ray tasks as it is)."""

    model: str  # exported learned policy directory
    env_config: dict  # EnvConfig.to_dict(): the model's training env
    baseline: dict  # BaselineParams as a dict (grid-searched threshold and torque)
    objects: dict  # name -> ObjectSpec
    indices: list[int]


def jobs_for(rows: list[str], noises, tests, objects: list[str]) -> list[Job]:
    """Every job of the table, row by row (a row's cells finish together)."""
    return [Job(r, n, t, o) for r in rows for n in noises for t in tests for o in objects]


_POLICIES: dict = {}  # per process: model directory -> LearnedPolicy (loaded once)


def make_policy(row: Row, ctx: Context, n: int):
    """The row's policy for a batch of n trials."""
    from grasp_learning.config import EnvConfig

    cfg = EnvConfig.from_dict(ctx.env_config)
    if row.policy == "learned":
        import torch

        from grasp_policy_node.policy import LearnedPolicy

        # one thread: a tiny MLP per control step gains nothing from more, and under load
        # (two workers, training beside them) torch's thread pool is several times slower
        torch.set_num_threads(1)

        if ctx.model not in _POLICIES:
            _POLICIES[ctx.model] = LearnedPolicy(ctx.model)
        return _POLICIES[ctx.model]
    from grasp_policy_node.baseline import BaselineParams
    from grasp_policy_node.scripted import ScriptedPolicy

    params = BaselineParams(**{**ctx.baseline, "restart": row.policy == "baseline_restart"})
    return ScriptedPolicy(n, params, scale=cfg.action)


def run_job(job: Job, ctx: Context, nthread: int = 1) -> list[dict]:
    """Run one job; returns one record per trial (`TrialResult.as_dict` + row and timing)."""
    from grasp_learning.config import EnvConfig

    row = ROW_BY_NAME[job.row]
    cfg = EnvConfig.from_dict({**ctx.env_config, "nthread": nthread})
    t0 = time.time()
    res = trial.run_trials(
        make_policy(row, ctx, len(ctx.indices)),
        ctx.objects[job.obj],
        row.task,
        ctx.indices,
        noise=job.noise,
        test=job.test,
        config=cfg,
    )
    wall = time.time() - t0
    return [{"row": job.row, **r.as_dict(), "job_s": round(wall, 3)} for r in res]


# ----------------------------------------------------------------------------- storage
def read_records(out: Path) -> list[dict]:
    """The stored trial records (a truncated last line, from a killed run, is skipped)."""
    path = out / TRIALS_FILE
    if not path.exists():
        return []
    recs = []
    for line in path.read_text().splitlines():
        try:
            recs.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return recs


def done_jobs(records: list[dict], n_trials: int) -> set[str]:
    """Keys of the jobs whose trials are all stored."""
    count: dict[str, set[int]] = {}
    for r in records:
        count.setdefault(job_key(r["row"], r["noise"], r["test"], r["obj"]), set()).add(r["index"])
    return {k for k, v in count.items() if len(v) >= n_trials}


def append_records(out: Path, records: list[dict]) -> None:
    """Append records and sync (one JSON line each), after a truncated last line if any."""
    path = out / TRIALS_FILE
    torn = path.exists() and path.stat().st_size > 0 and not path.read_bytes().endswith(b"\n")
    with open(path, "a") as f:
        if torn:
            f.write("\n")
        for r in records:
            f.write(json.dumps(_clean(r), allow_nan=False) + "\n")
        f.flush()
        os.fsync(f.fileno())


def write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(_clean(data), indent=2, allow_nan=False) + "\n")
    tmp.replace(path)


def _clean(x):
    from grasp_learning.evaluate import _clean as clean

    return clean(x)


# ----------------------------------------------------------------------------- provenance
def git_state() -> dict:
    """The commit and whether the working tree differs from it (tracked files)."""

    def git(*a: str) -> str:
        r = subprocess.run(["git", *a], cwd=REPO, capture_output=True, text=True, timeout=30)
        return r.stdout.strip() if r.returncode == 0 else ""

    return {
        "commit": git("rev-parse", "HEAD") or None,
        "dirty": bool(git("status", "--short", "-uno")),
    }


def machine() -> dict:
    """`grasp_learning.machine.describe` (CPU model, count, load now) and the platform."""
    from grasp_learning import machine as mach

    return {**mach.describe(), "platform": platform.platform(), "python": platform.python_version()}


def machine_probe(repeats: int) -> dict:
    """`grasp_learning.machine.probe`: how fast this machine is now."""
    from grasp_learning import machine as mach

    return mach.probe(repeats)


def baseline_search_record() -> dict | None:
    """The committed grid search behind `BaselineParams` (its best pair, command, objects)."""
    from grasp_policy_node import baseline

    path = Path(baseline.__file__).parent / "data" / "baseline_search.json"
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return {k: d.get(k) for k in ("best", "command", "objects", "trials_per_object", "wall_s")}


# ----------------------------------------------------------------------------- running
class Progress:
    """A one-line progress bar with ETA on stderr (a line per job when not a terminal)."""

    def __init__(self, total_jobs: int, trials_per_job: int, already: int):
        self.total, self.per, self.done = total_jobs, trials_per_job, already
        self.start_done, self.t0 = already, time.time()
        self.tty = sys.stderr.isatty()

    def update(self, label: str) -> None:
        self.done += 1
        el = time.time() - self.t0
        ran = self.done - self.start_done
        eta = el / ran * (self.total - self.done) if ran else float("nan")
        frac = self.done / max(self.total, 1)
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        line = (
            f"[{bar}] {self.done}/{self.total} jobs ({self.done * self.per} trials) "
            f"{el / 60:.1f} min, ETA {eta / 60:.1f} min  {label}"
        )
        print(
            ("\r" + line[:160].ljust(160)) if self.tty else line,
            file=sys.stderr,
            end="" if self.tty else "\n",
            flush=True,
        )

    def close(self) -> None:
        if self.tty:
            print(file=sys.stderr)


def run_jobs(
    jobs: list[Job], ctx: Context, workers: int, on_done, address: str | None = None
) -> None:
    """Run jobs as Ray tasks of one CPU each (`grasp_learning.ray_jobs`: `workers` at a time on
    a local instance, or the cluster at `address` / RAY_ADDRESS); with one worker and no
    cluster, in this process. on_done(job, records) as each finishes, in this process, so
    storage has a single writer."""
    if workers <= 1 and not (address or os.environ.get("RAY_ADDRESS")):
        for j in jobs:
            on_done(j, run_job(j, ctx, nthread=ctx.env_config.get("nthread", 1)))
        return
    from grasp_learning import ray_jobs
    from grasp_learning.table import run_job as job_fn  # by module name, also under -m

    # each job ships with its own object only (a mesh spec is a few hundred kB)
    ray_jobs.run_tasks(
        job_fn,
        [(j, (j, _only(ctx, j.obj), 1)) for j in jobs],
        on_done,
        address=address,
        num_cpus=workers,
    )


def stack_trials_to_run(
    records: list[dict], specs, indices: list[int], rows: list[str]
) -> list[tuple[str, str, int]]:
    """(stack row, object, index) of the stack trials not stored yet, for the offline rows
    asked for."""
    have = {(r["row"], r["obj"], r["index"]) for r in records if r["row"] in STACK_ROW_BY_NAME}
    return [
        (sr, s.name, i)
        for sr, row in STACK_OF.items()
        if row in rows
        for s in specs
        for i in indices
        if (sr, s.name, i) not in have
    ]


def run_stack_rows(todo, ctx: Context, cfg, domain: int, on_done) -> None:
    """Start the three nodes (the learned policy of ctx.model, lockstep, uncapped) on `domain`
    (localhost only), run the stack trials through them, stop them."""
    from grasp_bringup.processes import PARAMS_IN_TREE, start_node, stop_children
    from grasp_bringup.stack_client import StackClient
    from grasp_learning import stack_trials
    from grasp_msgs_py import contract

    overrides = {
        "sim_node": ["real_time_factor:=0.0"],
        "perception_node": ["noise_sigma:=0.0"],
        "policy_node": ["policy:=learned", f"model_dir:={os.path.abspath(ctx.model)}"],
    }
    contract.apply_ros_env(domain)
    params = REPO / PARAMS_IN_TREE
    children = [start_node(exe, domain, params, ov) for exe, ov in overrides.items()]

    def alive() -> None:
        for c in children:
            if c.returncode is not None:
                raise RuntimeError(
                    f"{c.label} exited with {c.returncode}:\n" + "\n".join(list(c.tail)[-8:])
                )

    client = StackClient(domain_id=domain, name="grasp_table")
    try:
        client.wait_ready(120.0, alive)
        for row, obj, index in todo:
            spec = ctx.objects[obj]
            rec = stack_trials.run_stack_trial(
                client,
                spec.source if _is_path(spec.source) else obj,
                spec,
                STACK_ROW_BY_NAME[row].task,
                index,
                cfg,
                alive=alive,
            )
            on_done({"row": row, **rec, "ground_travel": None})
    finally:
        client.close()
        stop_children(children, 5.0, lambda line: print(f"grasp_table: {line}", file=sys.stderr))


def _is_path(source: str | None) -> bool:
    from grasp_msgs_py.services import looks_like_path

    return bool(source) and looks_like_path(source) and os.path.isfile(source)


def _only(ctx: Context, obj: str) -> Context:
    return dataclasses.replace(ctx, objects={obj: ctx.objects[obj]})


def _identity(args: argparse.Namespace, specs, indices: list[int], rows: list[str]) -> dict:
    """What must not change between the sessions of one stored table: the policy (its path and
    its weights' hash: a policy retrained into the same folder is another table), the trials,
    the rig."""
    from grasp_policy_node.policy import weights_sha256

    return {
        "model": os.path.normpath(str(args.model)),
        "weights_sha256": weights_sha256(args.model),
        "objects": [{"name": s.name, "source": s.source} for s in specs],
        "indices": indices,
        "rows": rows,
        "noise": [bool(n) for n in args.noises],
        "tests": list(args.tests),
        "stack_trials": args.stack_trials,
        "cameras": rig_record(),
    }


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="grasp_table",
        description=__doc__.split("\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.split("\n")[2:]),
    )
    ap.add_argument("--model", default="models/ppo_grasp", help="exported learned policy")
    ap.add_argument(
        "--objects",
        nargs="+",
        default=["test"],
        metavar="SET|NAME|PATH",
        help="train, test, all, object names, mesh files or folders (default: the 14 unseen)",
    )
    ap.add_argument("--out", default="results/table", help="results folder (resumed if present)")
    ap.add_argument(
        "--rows", default="all", help=f"comma-separated rows: {','.join(ROW_BY_NAME)} or all"
    )
    ap.add_argument("--noise", choices=("off", "on", "both"), default="both")
    ap.add_argument("--tests", choices=("lift", "shake", "both"), default="both")
    ap.add_argument(
        "--trials", type=int, help=f"trials per object and cell (default {len(trial.TABLE)})"
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="CI size: 1 trial per cell on the first 2 objects (unless --trials is given)",
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="jobs at once on this machine's local Ray instance (default: 2; 1: in this process)",
    )
    ap.add_argument(
        "--address",
        default=None,
        help="a Ray cluster to run the jobs on (default: $RAY_ADDRESS, else this machine)",
    )
    ap.add_argument(
        "--probe-repeats", type=int, help="machine probe blocks (default 15, --quick 3)"
    )
    ap.add_argument("--config", help="env config JSON (default: the model card's training env)")
    ap.add_argument(
        "--stack-trials",
        type=int,
        default=2,
        help="trials per object of the stack rows (the Static and Reactive rows' first ones "
        "through the three nodes; 0: none; default 2, --quick 1)",
    )
    ap.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS domain of the stack rows' nodes (default: $ROS_DOMAIN_ID, else 0)",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    argv = list(sys.argv[1:] if argv is None else argv)
    rows = list(ROW_BY_NAME) if args.rows == "all" else [r.strip() for r in args.rows.split(",")]
    bad = [r for r in rows if r not in ROW_BY_NAME]
    if bad or not rows:
        ap.error(f"--rows: unknown {bad}; known: {','.join(ROW_BY_NAME)}")
    n_trials = args.trials if args.trials is not None else (1 if args.quick else len(trial.TABLE))
    if not 1 <= n_trials <= len(trial.TABLE):
        ap.error(f"--trials must be in 1..{len(trial.TABLE)} (the table's range {trial.TABLE})")
    indices = list(trial.TABLE)[:n_trials]
    if args.quick and args.stack_trials == ap.get_default("stack_trials"):
        args.stack_trials = 1
    if not 0 <= args.stack_trials <= n_trials:
        ap.error(f"--stack-trials must be in 0..{n_trials} (the offline trials they repeat)")
    args.noises = {"off": [False], "on": [True], "both": list(NOISES)}[args.noise]
    args.tests = list(TESTS) if args.tests == "both" else [args.tests]
    if args.workers < 1:
        ap.error("--workers must be >= 1")

    from grasp_learning.evaluate import load_env_config, resolve_objects
    from grasp_policy_node.baseline import BaselineParams
    from grasp_policy_node.policy import PolicyLoadError, read_card
    from grasp_sim_node.objects import MeshError

    try:
        card = read_card(args.model)
    except PolicyLoadError as e:
        ap.error(f"--model: {e}")
    cfg = load_env_config(args.config, card)
    try:
        specs = resolve_objects(args.objects)
    except MeshError as e:
        ap.error(f"--objects: {e}")
    if args.quick:
        specs = specs[:2]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ident = _identity(args, specs, indices, rows)
    run_path = out / RUN_FILE
    meta = json.loads(run_path.read_text()) if run_path.exists() else None
    if meta is not None and meta["identity"] != ident:
        diff = [k for k in ident if meta["identity"].get(k) != ident[k]]
        ap.error(f"--out {out} holds another table (differs in {', '.join(diff)}): use a new --out")
    baseline = dataclasses.asdict(BaselineParams())
    if meta is None:
        meta = {
            "identity": ident,
            "command": "grasp_table " + shlex.join(argv),
            "quick": bool(args.quick),
            "model_card": {
                k: card.get(k) for k in ("git_commit", "total_steps", "wall_s", "algorithm")
            },
            "env_config": cfg.to_dict(),
            "baseline_params": baseline,
            "baseline_search": baseline_search_record(),
            "seed_rule": "trial.trial_seed(object, task, index) = crc32('object|task|index')",
            "index_ranges": {k: [v.start, v.stop - 1] for k, v in trial.RANGES.items()},
            "sessions": [],
        }
    records = read_records(out)
    done = done_jobs(records, len(indices))
    all_jobs = jobs_for(rows, args.noises, args.tests, [s.name for s in specs])
    todo = [j for j in all_jobs if j.key not in done]
    stack_todo = stack_trials_to_run(records, specs, indices[: args.stack_trials], rows)
    print(
        f"grasp_table: {len(all_jobs)} jobs x {len(indices)} trials; {len(all_jobs) - len(todo)} "
        f"stored in {out}, {len(todo)} to run, {args.workers} at a time; "
        f"{len(stack_todo)} stack trials to run",
        file=sys.stderr,
    )
    if not todo and not stack_todo:
        return 0
    session = {
        "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "argv": argv,
        "git": git_state(),
        "machine": machine(),
        "workers": args.workers,
        "probe": machine_probe(args.probe_repeats or (3 if args.quick else 15)),
        "jobs": 0,
        "trials": 0,
        "wall_s": 0.0,
    }
    meta["sessions"].append(session)
    write_json(run_path, meta)
    ctx = Context(args.model, cfg.to_dict(), baseline, {s.name: s for s in specs}, indices)
    bar = Progress(len(all_jobs), len(indices), len(all_jobs) - len(todo))
    t0 = time.time()

    def on_done(job: Job, recs: list[dict]) -> None:
        append_records(out, recs)
        session["jobs"] += 1
        session["trials"] += len(recs)
        session["wall_s"] = round(time.time() - t0, 1)
        session["ended"] = time.strftime("%Y-%m-%d %H:%M:%S %Z")
        write_json(run_path, meta)
        ok = sum(r["success"] for r in recs)
        bar.update(
            f"{job.row} {'noisy' if job.noise else 'clean'} {job.test} {job.obj}: {ok}/{len(recs)}"
        )

    def stop(signum, frame):  # SIGTERM stops like Ctrl-C: the stored jobs stay, the rest resume
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    try:
        run_jobs(todo, ctx, args.workers, on_done, args.address)
        if stack_todo:

            def on_stack(rec: dict) -> None:
                append_records(out, [rec])
                session["trials"] += 1
                session["wall_s"] = round(time.time() - t0, 1)
                write_json(run_path, meta)
                print(
                    f"grasp_table: {rec['row']} {rec['obj']} trial {rec['index']}: "
                    f"{'lifted' if rec['success'] else rec['reason']} ({rec['wall_s']:.1f} s)",
                    file=sys.stderr,
                )

            domain = args.domain_id
            if domain is None:
                domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
            run_stack_rows(stack_todo, ctx, cfg, domain, on_stack)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the jobs still running are cancelled
        bar.close()
        print(f"grasp_table: stopped; rerun the same command to resume ({out})", file=sys.stderr)
        return 130
    bar.close()
    print(
        f"grasp_table: done in {time.time() - t0:.0f} s; grasp_report --results {out}",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
