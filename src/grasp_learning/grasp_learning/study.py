"""`grasp_study`: the ablation study (paper section IV-E, Table II, Fig. 8) measured on the recipe.

Every row is the recipe (configs/grasp.json) with one part switched off (`ROWS`), trained to the
same budget (3M env steps, or the recipe's own if smaller) and then evaluated on the training
objects through the trial runner (trials `trial.ABLATION`, each start kind separately) against
thresholds fixed beforehand (`CRITERIA`). The runs are independent Ray tasks: on this machine
the command starts a local Ray instance with two CPUs, so with two CPUs per job the jobs run one
after another; with `--address` (or RAY_ADDRESS) the same command spreads them over a cluster
(every node needs this checkout installed at the same path and the run root on a shared
filesystem). Each run has its own directory `<root>/<row>_s<seed>` with `grasp_train`'s
resumable checkpoint; a run is finished when its `done.json` is there, so a study that was
interrupted resumes the unfinished runs only (a run trained to the budget is only evaluated).

    grasp_study                                 # the whole study: seed 1 per row, seed 2 complete
    grasp_study --second-seed                   # ... and seed 2 where a row's marks differ
    grasp_study --rows no_r3                    # one configuration (seed 1)
    grasp_study --rows no_r3 --seeds 2          # one run (any row, any seed)
    grasp_study --list                          # the plan: runs, switches, states
    grasp_study --collect --report              # small logs -> results/ablation/, docs/ablation.md

Which recipe parts stay on in every row (beside the switched one): the shaping terms (approach,
carried, outer_contact) and r5's weight 1, the training lift phase, the size augmentation, the
finger-3 cap, the scripted start (the actor cloned from the scripted baseline before PPO: with
it a reward term's row measures what PPO's fine-tuning needs it for, not whether PPO finds the
grasp without it) and, but in `no_key_states` (no reopening to anchor), the reopen anchor, the
trainer (128 envs, PPO settings, the learning-rate schedule, the periodic selection of best/)
and the simulator (rate-limited fingers). The row `paper_only` switches off everything of the
recipe that the paper does not have: the paper's reward and weights (r5 0.3, every extra term
0), no lift phase, the four training objects only, finger 3's full range, no demonstration, no
scripted start (from random weights) and no reopen anchor; the trainer and the simulator stay
(the paper states neither its PPO settings nor its hand's speed), and so do the key initial
states at the recipe's probabilities (the paper gives none).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import csv
import dataclasses
import importlib
import json
import os
import shutil
import socket
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grasp_learning.config import EXTRA_REWARD_SCALES, PAPER_REWARD_SCALES
from grasp_learning.stats import wilson
from grasp_learning.trial import ABLATION
from grasp_msgs_py.services import KEY_STARTS, STATIC

REPO = Path(__file__).resolve().parents[3]
RECIPE = REPO / "configs" / "grasp.json"
DEFAULT_ROOT = Path("runs/study")
DEFAULT_RESULTS = REPO / "results" / "ablation"
DEFAULT_REPORT = REPO / "docs" / "ablation.md"
PAPER = "../shared/paper/reactive-reaching-and-grasping.md"
STUDY_BUDGET = 3_000_000  # env steps per run, or the recipe's own budget if smaller
CPUS_PER_JOB = 2  # a job takes both cores of this machine: one job at a time
DONE = "done.json"  # a finished run: trained to the budget and evaluated
EVAL = "ablation_eval.json"  # the run's evaluation (every trial and the counts)
JOB_LOG = "job.log"  # the job's printed output (training progress, evaluation)
STUDY = "study.json"  # the study's invocations (start, end, runs launched / skipped)
SMALL_FILES = (  # what --collect copies to results/ablation/<run>/
    "progress.csv",
    "eval.csv",
    "eval_close_fingers.csv",
    "config.json",
    "run.json",
    EVAL,
    DONE,
)

# ----------------------------------------------------------------------------- the rows
R_TERMS = {  # the paper's r1..r5 by the names of config.PAPER_REWARD_SCALES
    "r1": "reach",
    "r2": "align",
    "r3": "enclose",
    "r4": "contact",
    "r5": "object_speed",
}
KEY_STATE_KEYS = ("p_close_fingers", "p_shallow_grasp")


def _drop_schedule(d: dict, keys: list[str]) -> None:
    """Remove schedule entries `keys` (full schedule names, e.g. env.p_close_fingers)."""
    d["schedule"] = {k: v for k, v in (d.get("schedule") or {}).items() if k not in keys}


def _no_key_states(d: dict) -> None:
    for k in KEY_STATE_KEYS:
        d["env"][k] = 0.0
    _drop_schedule(d, [f"env.{k}" for k in KEY_STATE_KEYS])
    d["demo_at"] = 0  # the demonstration stage starts its expert from close-fingers states
    _no_anchor(d)  # no key state, no reopening state to anchor on


def _no_anchor(d: dict) -> None:
    d["reopen_anchor"] = 0.0
    _drop_schedule(d, ["reopen_anchor"])


def _no_term(term: str) -> Callable[[dict], None]:
    def switch(d: dict) -> None:
        d["env"]["reward_scales"][term] = 0.0
        _drop_schedule(d, [f"env.reward_scales.{term}"])

    return switch


def _paper_only(d: dict) -> None:
    from grasp_msgs_py import hand
    from grasp_sim_node.objects import base_name

    scales = {**PAPER_REWARD_SCALES, **{t: 0.0 for t in EXTRA_REWARD_SCALES}}
    d["env"]["reward_scales"] = scales
    _drop_schedule(d, [k for k in d.get("schedule") or {} if k.startswith("env.reward_scales.")])
    d["env"]["lift_seconds"] = 0.0
    d["env"]["lift_frozen"] = False
    d["env"]["objects"] = list(dict.fromkeys(base_name(n) for n in d["env"]["objects"]))
    d["env"]["action"]["f3_max"] = hand.PROX_RANGE[1]
    d["env"]["p_push"] = d["env"]["p_lying"] = 0.0  # the paper trains on static upright objects
    _drop_schedule(d, ["env.p_push", "env.p_lying"])
    d["demo_at"] = 0  # and learns recovery from the reward alone
    d["scripted_start"] = None  # from random weights, as the paper's PPO
    _no_anchor(d)  # (it anchors on the scripted start's states)


def _unchanged(d: dict) -> None:
    pass


@dataclass(frozen=True)
class Row:
    name: str
    """run-name prefix and --rows key"""
    label: str
    """the row's name in Table II"""
    switch: str
    """what the row changes in the recipe, in words"""
    derive: Callable[[dict], None]
    """edits a copy of the recipe's config dict in place"""
    paper: str | None
    """the paper's Table II row it is compared with"""


ROWS: tuple[Row, ...] = (
    Row(
        "no_key_states",
        "No key initial states",
        "p_close_fingers = p_shallow_grasp = 0 (and their schedule entries removed), no "
        "demonstration stage (its expert starts from close-fingers states)",
        _no_key_states,
        "no_key_states",
    ),
    *(
        Row(
            f"no_{r}",
            f"No r{r[1]}",
            f"reward scale {term} ({r}) = 0 (and its schedule entries removed)",
            _no_term(term),
            f"no_{r}",
        )
        for r, term in R_TERMS.items()
    ),
    Row("complete", "Complete reward set", "none: the recipe itself", _unchanged, "complete"),
    Row(
        "paper_only",
        "Paper reward and setup only",
        "the paper's reward weights (r5 0.3, every extra term 0), no lift phase, the four "
        "training objects only, finger 3's full range, no training pushes, no demonstration "
        "stage, no scripted start",
        _paper_only,
        "complete",
    ),
)
ROW_BY_NAME = {r.name: r for r in ROWS}

# The paper's Table II ("Capabilities over various reward combinations", section IV-E of
# ../shared/paper/reactive-reaching-and-grasping.md), transcribed: (Reach, Grasp, Failure
# Recovery, Lift), True for a tick. It has no row for our `paper_only`: the paper's complete row
# is its own reward and setup, so that row is compared with it.
PAPER_TABLE_II: dict[str, tuple[bool, bool, bool, bool]] = {
    "no_key_states": (True, True, False, True),
    "no_r1": (False, False, False, False),
    "no_r2": (True, False, False, False),
    "no_r3": (True, False, False, False),
    "no_r4": (True, False, False, False),
    "no_r5": (True, True, True, True),
    "complete": (True, True, True, True),
}


# ----------------------------------------------------------------------------- the criteria
START_KINDS = (STATIC, *KEY_STARTS)  # the trial runner's start tasks
KEY_KINDS = KEY_STARTS
REACH_DISTANCE = 0.02  # m: key points this close to the object's surface count as reached


def _reached(t: dict) -> bool:
    return t.get("min_distance") is not None and t["min_distance"] <= REACH_DISTANCE


def _secured(t: dict) -> bool:
    return t.get("secured_at") is not None


def _recovered_clean(t: dict) -> bool:
    return t.get("secured_at") is not None and t.get("reopen_outer_contact") is False


def _lifted(t: dict) -> bool:
    return bool(t.get("success"))


@dataclass(frozen=True)
class Criterion:
    key: str
    """column key"""
    label: str
    """column name in Table II"""
    threshold: float
    """the fraction of trials that must pass for a tick"""
    kinds: tuple[str, ...]
    """start kinds measured for the mark (each must hold)"""
    passed: Callable[[dict], bool]
    """whether one trial (a stored TrialResult dict with min_distance) passes"""
    text: str
    """the definition, in words"""
    measured_on: tuple[str, ...] = START_KINDS
    """start kinds whose values are reported (the mark's and others, for reference)"""


CRITERIA: tuple[Criterion, ...] = (
    Criterion(
        "reach",
        "Reach",
        0.8,
        ("static",),
        _reached,
        "the hand's key points come within 2 cm of the object's surface at some control step "
        "of the interaction (`grasp_sim_node.reactive.hand_object_distance`)",
    ),
    Criterion(
        "grasp",
        "Grasp",
        0.5,
        ("static",),
        _secured,
        "a secured grasp (the trial runner's definition: inner contacts on >= 2 parts incl. "
        "finger 3 or the palm, the object still in the hand, held 0.3 s)",
    ),
    Criterion(
        "failure_recovery",
        "Failure recovery",
        0.5,
        KEY_KINDS,
        _recovered_clean,
        "from each key initial state separately: a secured re-grasp, with no outer-surface "
        "contact while the hand reopens",
        KEY_KINDS,
    ),
    Criterion(
        "lift",
        "Lift",
        0.5,
        ("static",),
        _lifted,
        "the lift test succeeds",
    ),
)
MARK = {True: "✓", False: "✗", None: "?"}


def decide(k: int, n: int, threshold: float) -> bool | None:
    """True (tick) if the interval lies at or above the threshold, False (cross) if below it,
    None ("?") if it straddles it."""
    lo, hi = wilson(k, n)
    if lo >= threshold:
        return True
    if hi < threshold:
        return False
    return None


def combine(marks: list[bool | None]) -> bool | None:
    """A mark over several start kinds: each must hold; any cross is a cross."""
    if any(m is False for m in marks):
        return False
    if all(m is True for m in marks):
        return True
    return None


def measure(trials: list[dict]) -> dict:
    """Per criterion and start kind: k, n, value, Wilson interval and mark; and the combined
    mark of each criterion over its kinds (None where a kind has no trials)."""
    by_kind: dict[str, list[dict]] = {}
    for t in trials:
        by_kind.setdefault(t["task"], []).append(t)
    out = {}
    for c in CRITERIA:
        per = {}
        for kind in c.measured_on:
            ts = by_kind.get(kind, [])
            if not ts:
                continue
            k, n = sum(c.passed(t) for t in ts), len(ts)
            lo, hi = wilson(k, n)
            per[kind] = {
                "k": k,
                "n": n,
                "value": k / n,
                "ci95": [lo, hi],
                "mark": decide(k, n, c.threshold),
            }
        have = [per[kind]["mark"] for kind in c.kinds if kind in per]
        measured = len(have) == len(c.kinds)
        out[c.key] = {
            "threshold": c.threshold,
            "kinds": list(c.kinds),
            "per_kind": per,
            "mark": combine(have) if measured else None,
            "measured": measured,
        }
    return out


def marks_of(measured: dict) -> tuple[bool | None, ...]:
    return tuple(measured[c.key]["mark"] for c in CRITERIA)


# ----------------------------------------------------------------------------- configs, plan
def load_recipe(path: str | Path) -> dict:
    """The recipe as a TrainConfig dict (validated)."""
    from grasp_learning.train import TrainConfig

    return TrainConfig.from_file(path).to_dict()


def config_from_dict(d: dict):
    """A TrainConfig from `TrainConfig.to_dict()` output (validated)."""
    from grasp_learning.config import EnvConfig
    from grasp_learning.train import TrainConfig

    d = copy.deepcopy(d)
    env = EnvConfig.from_dict(d.pop("env"))
    cfg = TrainConfig(**d, env=env)
    cfg.validate()
    return cfg


def derive(recipe: dict, row: str, seed: int, budget: int) -> dict:
    """The config of one run: the recipe, the row's switch, the budget and the seed."""
    d = copy.deepcopy(recipe)
    ROW_BY_NAME[row].derive(d)
    d["seed"] = seed
    d["total_timesteps"] = budget
    return config_from_dict(d).to_dict()


def study_budget(recipe: dict, override: int | None = None) -> int:
    return override if override is not None else min(STUDY_BUDGET, recipe["total_timesteps"])


@dataclass
class Job:
    row: str
    """a key of ROW_BY_NAME"""
    seed: int
    """the run's seed"""
    run_dir: str
    """absolute run directory"""
    config: dict
    """the run's TrainConfig as a dict"""
    trials: int
    """ablation trials per training object and start kind (the first of trial.ABLATION)"""
    policy: str = "best"
    """which policy is evaluated: best (the recipe's selection) or final (at the budget)"""
    probe: bool = True
    """record the machine probe at the job's start"""

    @property
    def name(self) -> str:
        return run_name(self.row, self.seed)


def run_name(row: str, seed: int) -> str:
    return f"{row}_s{seed}"


def plan(
    recipe: dict,
    root: Path,
    rows: list[str],
    seeds: list[int] | None,
    budget: int,
    trials: int,
    policy: str = "best",
    probe: bool = True,
) -> list[Job]:
    """The study's runs: seed 1 of every row and seed 2 of the complete recipe; with `seeds`,
    exactly those seeds of every row instead."""
    if seeds is None:
        pairs = [(r, 1) for r in rows] + [("complete", 2)] * ("complete" in rows)
    else:
        pairs = [(r, s) for r in rows for s in seeds]
    return [make_job(recipe, root, r, s, budget, trials, policy, probe) for r, s in pairs]


def make_job(
    recipe: dict,
    root: Path,
    row: str,
    seed: int,
    budget: int,
    trials: int,
    policy: str,
    probe: bool,
) -> Job:
    run = str((root / run_name(row, seed)).resolve())
    return Job(row, seed, run, derive(recipe, row, seed, budget), trials, policy, probe)


def checkpoint_steps(run: Path) -> int | None:
    """Env steps of the run's checkpoint (None: none, or unreadable)."""
    import torch

    try:
        ckpt = torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=True)
        return int(ckpt["num_timesteps"])
    except (OSError, RuntimeError, EOFError, KeyError, ValueError):
        return None


def checkpoint_state(run: Path) -> dict:
    import torch

    try:
        ckpt = torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=True)
        return json.loads(ckpt["state"])
    except (OSError, RuntimeError, EOFError, KeyError, ValueError):
        return {}


def job_state(job: Job) -> str:
    """finished (done.json), evaluate (trained to the budget), resume (a checkpoint) or new."""
    run = Path(job.run_dir)
    if (run / DONE).exists():
        with contextlib.suppress(OSError, ValueError, KeyError):
            budget = json.loads((run / DONE).read_text())["budget"]
            if budget != job.config["total_timesteps"]:
                return f"finished (at a budget of {budget}, not {job.config['total_timesteps']})"
        return "finished"
    steps = checkpoint_steps(run)
    if steps is None:
        return "new"
    return "evaluate" if steps >= job.config["total_timesteps"] else f"resume at {steps}"


# ----------------------------------------------------------------------------- one job
def _machine(probe: bool) -> dict:
    """Where the job ran and how fast that machine was then (benchmarks/machine_probe.py)."""
    from grasp_learning.machine import describe

    out = {"host": socket.gethostname(), **describe()}
    bench = REPO / "benchmarks"
    if probe and (bench / "machine_probe.py").exists():
        sys.path.insert(0, str(bench))  # by name: its worker processes import it (spawn)
        try:
            mod = importlib.import_module("machine_probe")
            out["probe"] = mod.probe(5)
            out["probe_text"] = mod.describe(out["probe"])
        except Exception as e:  # a probe that fails leaves the job alone
            out["probe_error"] = f"{type(e).__name__}: {e}"
        finally:
            sys.path.remove(str(bench))
    return out


class _Spaces:
    """A one-env VecEnv stand-in with the policy's spaces, to rebuild a model from weights."""

    def __new__(cls):
        import gymnasium as gym
        from stable_baselines3.common.vec_env import DummyVecEnv

        from grasp_msgs_py import actions, obs_layout

        class Env(gym.Env):
            observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_layout.SIZE,), np.float32)
            action_space = gym.spaces.Box(-1.0, 1.0, (actions.ACTION_SIZE,), np.float32)

        return DummyVecEnv([Env])


def export_final(cfg, run: Path) -> Path:
    """<run>/final: the policy of the run's checkpoint (the budget's end), in the shipped format."""
    import torch

    from grasp_learning.export import export_policy, git_commit
    from grasp_learning.train import make_model

    ckpt = torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=True)
    small = dataclasses.replace(cfg, n_envs=1, n_workers=1, batch_size=cfg.n_steps)
    model = make_model(small, _Spaces())
    model.policy.load_state_dict(ckpt["policy"])
    state = json.loads(ckpt["state"])
    card = {
        "config": cfg.to_dict(),
        "algorithm": "PPO (stable-baselines3)",
        "actor": {"hidden": list(cfg.hidden), "activation": cfg.activation},
        "normalize": {"clip_obs": cfg.clip_obs, "epsilon": 1e-8},
        "total_steps": int(ckpt["num_timesteps"]),
        "wall_s": state.get("wall_s"),
        "git_commit": git_commit(),
    }
    mean, var = ckpt["obs_rms"]["mean"].numpy(), ckpt["obs_rms"]["var"].numpy()
    return export_policy(model, mean, var, run / "final", card)


def evaluate_run(cfg, policy_dir: Path, trials: int) -> list[dict]:
    """The ablation trials of a policy: each training object (the recipe's objects without the
    scaled variants), each start kind, trials trial.ABLATION[:trials]; every TrialResult as a
    dict with `min_distance`, the smallest hand-object distance (m) over the interaction."""
    from grasp_learning import trial
    from grasp_policy_node.policy import LearnedPolicy
    from grasp_sim_node import objects as objmod
    from grasp_sim_node.reactive import hand_object_distance

    policy = LearnedPolicy(policy_dir)
    indices = list(ABLATION)[:trials]
    out = []
    for name in dict.fromkeys(objmod.base_name(n) for n in cfg.env.objects):
        spec = objmod.load_object(name)
        for kind in START_KINDS:
            closest = np.full(len(indices), np.inf)

            def on_step(k, env, action, closest=closest):
                np.minimum(closest, hand_object_distance(env.sim), out=closest)

            res = trial.run_trials(policy, spec, kind, indices, config=cfg.env, on_step=on_step)
            for r, d in zip(res, closest, strict=True):
                out.append({**r.as_dict(), "min_distance": float(d)})
    return out


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=float) + "\n")
    os.replace(tmp, path)


def run_job(job: dict) -> dict:
    """One run from wherever it stopped: train (or resume) to the budget, export the final
    policy, evaluate, write done.json. Returns its summary (status: finished / stopped)."""
    job = Job(**job)
    run = Path(job.run_dir)
    run.mkdir(parents=True, exist_ok=True)
    if (run / DONE).exists():
        return {**json.loads((run / DONE).read_text()), "status": "finished", "ran": False}
    os.environ.setdefault("MUJOCO_GL", "egl")
    cfg = config_from_dict(job.config)
    t_start = time.time()
    attempt = {"start": t_start, "host": socket.gethostname(), "pid": os.getpid()}
    with open(run / JOB_LOG, "a") as log, contextlib.redirect_stdout(log):
        with contextlib.redirect_stderr(log):
            print(f"=== {job.name} on {attempt['host']} pid {attempt['pid']} at {time.ctime()}")
            attempt["machine"] = _machine(job.probe)
            print(attempt["machine"].get("probe_text", ""), flush=True)
            steps = checkpoint_steps(run)
            attempt["from_steps"] = steps or 0
            _record_attempt(run, attempt)
            if steps is None or steps < cfg.total_timesteps:
                from grasp_learning.train import train

                resume = steps is not None
                out = train(cfg, run, resume=resume, argv=_train_args(run, job, resume))
                n = int(out["model"].num_timesteps)
                if n < cfg.total_timesteps:  # a signal stopped it: the checkpoint is saved
                    attempt.update(end=time.time(), stopped_at=n)
                    _record_attempt(run, attempt)
                    return {"run": job.name, "status": "stopped", "steps": n}
            final = export_final(cfg, run)
            policy_dir = run / "best" if job.policy == "best" and (run / "best").exists() else final
            t_eval = time.time()
            trials = evaluate_run(cfg, policy_dir, job.trials)
            eval_wall = time.time() - t_eval
            from grasp_policy_node.policy import read_card

            evaluation = {
                "run": job.name,
                "row": job.row,
                "seed": job.seed,
                "policy": policy_dir.name,
                "policy_steps": read_card(policy_dir).get("total_steps"),
                "trial_indices": list(ABLATION)[: job.trials],
                "objects": list(dict.fromkeys(t["obj"] for t in trials)),
                "reach_distance": REACH_DISTANCE,
                "measured": measure(trials),
                "wall_s": eval_wall,
                "trials": trials,
            }
            _write_json(run / EVAL, evaluation)
            state = checkpoint_state(run)
            attempt["end"] = time.time()
            attempts = _record_attempt(run, attempt)
            done = {
                "run": job.name,
                "row": job.row,
                "seed": job.seed,
                "budget": cfg.total_timesteps,
                "steps": checkpoint_steps(run),
                "train_wall_s": state.get("wall_s"),
                "train_eval_s": state.get("eval_s"),
                "eval_wall_s": eval_wall,
                "policy": policy_dir.name,
                "marks": [MARK[m] for m in marks_of(evaluation["measured"])],
                "attempts": attempts,
            }
            _write_json(run / DONE, done)
            print(f"=== {job.name} done: {' '.join(done['marks'])}", flush=True)
    return {**done, "status": "finished", "ran": True, "job_wall_s": time.time() - t_start}


def _train_args(run: Path, job: Job, resume: bool) -> list[str]:
    """The equivalent `grasp_train` arguments (train.py records them in run.json), on the job's
    config written to <run>/study_config.json."""
    path = run / "study_config.json"
    _write_json(path, job.config)
    return ["--config", str(path), "--run", str(run), "--seed", str(job.seed)] + [
        "--resume"
    ] * resume


def _record_attempt(run: Path, attempt: dict) -> list[dict]:
    """Write an attempt (one execution of the job, from its start on; one that was killed
    keeps no end) into <run>/attempts.json, replacing its earlier entry; returns them all."""
    path = run / "attempts.json"
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        old = []
    key = (attempt["start"], attempt["pid"])
    old = [a for a in old if (a.get("start"), a.get("pid")) != key] + [attempt]
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(old, indent=1) + "\n")
    os.replace(tmp, path)
    return old


# ----------------------------------------------------------------------------- the driver
def run_jobs(jobs: list[Job], address: str | None, cpus_per_job: int, record: dict) -> list[dict]:
    """Run `jobs` as Ray tasks (`cpus_per_job` CPUs each, `grasp_learning.ray_jobs`: a local
    instance with this machine's CPUs, two here, so one job runs at a time); returns their
    summaries in order of completion. `record` (the study invocation's entry in study.json) is
    updated as they end."""
    from grasp_learning import ray_jobs
    from grasp_learning.study import run_job as job_fn  # by module name, also under -m

    out: list[dict] = []

    def done(job: Job, res: dict) -> None:
        out.append(res)
        if res["status"] == "finished":
            record["finished"].append(res["run"])
        record["last_progress"] = time.time()
        _save_record(Path(job.run_dir).parent, record)
        print(_describe_result(res), flush=True)

    def failed(job: Job, e: Exception) -> None:  # the job's traceback is in its job.log
        done(job, {"run": job.name, "status": "failed", "error": f"{type(e).__name__}: {e}"})

    # a worker that dies (killed, out of memory) is retried: the job resumes from its checkpoint
    ray_jobs.run_tasks(
        job_fn,
        [(j, (dataclasses.asdict(j),)) for j in jobs],
        done,
        address=address,
        num_cpus=max(cpus_per_job, os.cpu_count() or 1),
        cpus_per_task=cpus_per_job,
        max_retries=2,
        on_error=failed,
    )
    return out


def _describe_result(res: dict) -> str:
    if res["status"] == "finished":
        marks = " ".join(res.get("marks", []))
        wall = res.get("job_wall_s")
        return f"{res['run']}: finished, marks {marks}" + (
            f" ({wall / 60:.1f} min)" if wall else ""
        )
    if res["status"] == "stopped":
        return f"{res['run']}: stopped at {res['steps']} steps (checkpoint saved)"
    return f"{res['run']}: FAILED ({res.get('error', '')[:300]}); see its {JOB_LOG}"


def _save_record(root: Path, record: dict) -> None:
    path = root / STUDY
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        data = {"invocations": []}
    inv = data["invocations"]
    if inv and inv[-1].get("id") == record["id"]:
        inv[-1] = record
    else:
        inv.append(record)
    root.mkdir(parents=True, exist_ok=True)
    _write_json(path, data)


def differing_rows(root: Path, rows: list[str]) -> list[str]:
    """Rows whose seed-1 marks (evaluated) differ from the paper's in any column ("?" too)."""
    out = []
    for r in rows:
        ev = root / run_name(r, 1) / EVAL
        paper = PAPER_TABLE_II.get(ROW_BY_NAME[r].paper or "")
        if not ev.exists() or paper is None:
            continue
        ours = marks_of(measure(json.loads(ev.read_text())["trials"]))
        if ours != paper:
            out.append(r)
    return out


def run_study(args, recipe: dict) -> int:
    root = Path(args.root)
    budget = study_budget(recipe, args.budget)
    jobs = plan(recipe, root, args.rows, args.seeds, budget, args.trials, args.policy, args.probe)
    passes = [jobs]
    record = {
        "id": f"{time.time():.3f}",
        "start": time.time(),
        "end": None,
        "last_progress": time.time(),
        "host": socket.gethostname(),
        "address": args.address or os.environ.get("RAY_ADDRESS") or "local",
        "budget": budget,
        "launched": [],
        "skipped": [],
        "finished": [],
    }
    results = []
    while passes:
        todo = []
        for j in passes.pop(0):
            st = job_state(j)
            print(f"{j.name}: {st}")
            done = st.startswith("finished")
            (record["skipped"] if done else record["launched"]).append(j.name)
            if not done:
                todo.append(j)
        _save_record(root, record)
        if todo:
            results += run_jobs(todo, args.address, args.cpus_per_job, record)
        if args.second_seed and not passes and not record.get("second_pass"):
            record["second_pass"] = True
            again = [r for r in differing_rows(root, args.rows) if r != "complete"]
            print(f"second seed for rows whose marks differ from the paper's: {again or 'none'}")
            passes.append(
                [
                    make_job(recipe, root, r, 2, budget, args.trials, args.policy, args.probe)
                    for r in again
                ]
            )
    record["end"] = time.time()
    _save_record(root, record)
    bad = [r for r in results if r["status"] != "finished"]
    print(f"study: {len(results) - len(bad)} runs finished now, {len(record['skipped'])} before")
    return 1 if bad else 0


# ----------------------------------------------------------------------------- collect, report
def collect(root: Path, results: Path) -> list[Path]:
    """Copy every run's small files (SMALL_FILES) and study.json to `results`."""
    copied = []
    results.mkdir(parents=True, exist_ok=True)
    if (root / STUDY).exists():
        shutil.copy2(root / STUDY, results / STUDY)
        copied.append(results / STUDY)
    for run in sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else []:
        files = [run / f for f in SMALL_FILES if (run / f).exists()]
        if not files or not (run / "progress.csv").exists():
            continue
        dst = results / run.name
        dst.mkdir(exist_ok=True)
        for f in files:
            shutil.copy2(f, dst / f.name)
            copied.append(dst / f.name)
    return copied


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def _cell(c: Criterion, m: dict) -> str:
    """A mark with its measured value(s) beside it."""
    vals = " / ".join(_pct(m["per_kind"][k]["value"]) for k in c.kinds if k in m["per_kind"])
    return f"{MARK[m['mark']]} {vals}" if m["measured"] else "not measured"


def load_results(results: Path) -> dict[str, dict]:
    """Stored runs by name: their files (progress, eval, done, evaluation) where present."""
    runs = {}
    if not results.is_dir():
        return runs
    for d in sorted(p for p in results.iterdir() if p.is_dir()):
        row, _, seed = d.name.rpartition("_s")
        if row not in ROW_BY_NAME or not seed.isdigit():
            continue
        r = {"dir": d, "row": row, "seed": int(seed)}
        for key, name in (("done", DONE), ("evaluation", EVAL)):
            if (d / name).exists():
                r[key] = json.loads((d / name).read_text())
        if "evaluation" in r:
            r["measured"] = measure(r["evaluation"]["trials"])
        runs[d.name] = r
    return runs


def _progress_tail(path: Path) -> dict:
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        return rows[-1] if rows else {}
    except OSError:
        return {}


def _hours(s: float | None) -> str:
    if s is None:
        return "—"
    return f"{s / 3600:.2f} h" if s >= 3600 else f"{s / 60:.1f} min" if s >= 60 else f"{s:.0f} s"


def _observed(run: dict) -> list[str]:
    """Facts from a run's trials that bear on its marks (no interpretation)."""
    ts = run["evaluation"]["trials"]
    out = []
    for kind in START_KINDS:
        k = [t for t in ts if t["task"] == kind]
        if not k:
            continue
        d = np.array([t["min_distance"] for t in k], float)
        reasons: dict[str, int] = {}
        for t in k:
            if not t["success"]:
                reasons[t["reason"]] = reasons.get(t["reason"], 0) + 1
        early = sum(t["ended_early"] is not None for t in k)
        outer = sum(bool(t["reopen_outer_contact"]) for t in k)
        contact = sum(t.get("first_contact_at") is not None for t in k)
        line = (
            f"{kind}: closest approach median {100 * np.median(d):.1f} cm "
            f"(min {100 * d.min():.1f}, max {100 * d.max():.1f}); touched the object in "
            f"{contact}/{len(k)}; ended early {early}/{len(k)}"
        )
        if kind in KEY_KINDS:
            line += f"; outer contact while reopening {outer}/{len(k)}"
        if reasons:
            line += "; failed lifts by reason: " + ", ".join(
                f"{r} {n}" for r, n in sorted(reasons.items(), key=lambda x: -x[1])
            )
        out.append(line)
    return out


def _weighted_terms(runs: dict[str, dict]) -> set[str]:
    """Reward terms with a non-zero scale in some stored run's config.json."""
    out = set()
    for v in runs.values():
        with contextlib.suppress(OSError, ValueError, KeyError):
            scales = json.loads((v["dir"] / "config.json").read_text())["env"]["reward_scales"]
            out |= {t for t, w in scales.items() if w}
    return out


def kept_parts(recipe: dict) -> str:
    """The recipe's parts beyond the paper that every row but `paper_only` keeps, in words."""
    env = recipe["env"]
    sched = recipe.get("schedule") or {}
    demo = recipe.get("demo") or {}
    shaping = [t for t in EXTRA_REWARD_SCALES if env["reward_scales"].get(t, 0.0)]
    parts = [
        "the shaping terms " + _and([f"`{t}`" for t in shaping]) if shaping else "",
        f"r5 at weight {env['reward_scales']['object_speed']:g}"
        if env["reward_scales"]["object_speed"] != PAPER_REWARD_SCALES["object_speed"]
        else "",
        "the training lift phase" if env.get("lift_seconds") else "",
        "the size augmentation ({} stretched copies)".format(sum("@" in n for n in env["objects"]))
        if any("@" in n for n in env["objects"])
        else "",
        f"the finger-3 cap ({env['action']['f3_max']:g} rad)",
        "the training pushes (`env.p_push`)" if env.get("p_push") or "env.p_push" in sched else "",
        "the lying starts (`env.p_lying`)" if env.get("p_lying") or "env.p_lying" in sched else "",
        "(but `no_key_states`) the back-off demonstration stage (`demo_at`"
        + (", its expert's wrist still while it holds" if demo.get("still_while_held") else "")
        + ")"
        if recipe.get("demo_at")
        else "",
        "the scripted start (`scripted_start`: the actor cloned from the scripted baseline "
        "before PPO)"
        if recipe.get("scripted_start") is not None
        else "",
        "(but `no_key_states`) the reopen anchor (`reopen_anchor`)"
        if recipe.get("reopen_anchor") or "reopen_anchor" in sched
        else "",
    ]
    return _and([p for p in parts if p])


def _and(words: list[str]) -> str:
    return ", ".join(words[:-1]) + " and " + words[-1] if len(words) > 1 else "".join(words)


def report(results: Path, out: Path, figures: Path | None = None, smooth: int = 5) -> Path:
    """docs/ablation.md (and its figures) from the stored runs under `results` only."""
    from grasp_learning import plot, trial

    figures = figures or out.parent / "ablation"
    runs = load_results(results)
    study = {}
    if (results / STUDY).exists():
        study = json.loads((results / STUDY).read_text())
    # what the study ran: its complete row's config, else the recipe now
    stored = results / "complete_s1" / "config.json"
    recipe = json.loads(stored.read_text()) if stored.exists() else load_recipe(RECIPE)
    rel = os.path.relpath
    L: list[str] = []
    L += [
        "# Ablation study: the paper's Table II and Fig. 8 on our recipe",
        "",
        "Generated by `grasp_study --report` from the stored runs under "
        f"`{rel(results, out.parent)}/` (their small logs, copied there by `grasp_study "
        "--collect`); do not edit by hand. The paper: section IV-E, Table II and Fig. 8 of "
        f"`{PAPER}`.",
        "",
        "    grasp_study                      # the whole study (seed 1 per row, seed 2 complete)",
        "    grasp_study --second-seed        # ... and seed 2 where a row's marks differ",
        "    grasp_study --rows no_r3         # one configuration",
        "    grasp_study --collect --report   # this page",
        "",
        "## The rows",
        "",
        "Each row is the recipe (`configs/grasp.json`) with one switch, trained from random "
        f"weights to the same budget ({STUDY_BUDGET / 1e6:g} M env steps, or the recipe's own "
        "if smaller), seed 1; seed 2 for the complete recipe and, with `--second-seed`, for "
        "every row whose marks differ from the paper's.",
        "",
        "| row | switch |",
        "| --- | --- |",
        *(f"| {r.label} (`{r.name}`) | {r.switch} |" for r in ROWS),
        "",
        f"Stay on in every row (but `paper_only`): {kept_parts(recipe)}. In every row, "
        "`paper_only` included: "
        f"the trainer ({recipe['n_envs']} envs, PPO settings, the learning-rate schedule, "
        "best/ selected on trials 0-9 and 100-104) and the simulator (rate-limited "
        "fingers); the key initial states at the recipe's probabilities (but "
        "`no_key_states`).",
        "",
    ]
    L += ["## Table II: ours beside the paper's", ""]
    head = [c.label for c in CRITERIA]
    L += [
        "| row | run | " + " | ".join(f"{h} (ours)" for h in head) + " | paper |",
        "| --- | --- | " + " | ".join("---" for _ in head) + " | --- |",
    ]
    missing = []
    for r in ROWS:
        paper = PAPER_TABLE_II.get(r.paper or "")
        ptext = " ".join(MARK[m] for m in paper) if paper else "—"
        if r.name == "paper_only":
            ptext += " (its complete row)"
        mine = sorted(
            (v for v in runs.values() if v["row"] == r.name and "measured" in v),
            key=lambda v: v["seed"],
        )
        if not mine:
            missing.append(r.label)
            L.append(
                f"| {r.label} | — | "
                + " | ".join("not measured yet" for _ in head)
                + f" | {ptext} |"
            )
        for v in mine:
            cells = [_cell(c, v["measured"][c.key]) for c in CRITERIA]
            L.append(f"| {r.label} | seed {v['seed']} | " + " | ".join(cells) + f" | {ptext} |")
    L += [
        "",
        "A tick: the threshold held (the 95 % Wilson interval lies at or above it); a cross: it "
        "failed (the interval lies below it); `?`: the interval straddles it. The measured value "
        "stands beside each mark (Failure recovery: close fingers / shallow grasp). The paper's "
        "column is transcribed from its Table II (`study.PAPER_TABLE_II`); it has no row of its "
        "own for `paper_only`, whose setup is the paper's complete row.",
        "",
    ]
    if missing:
        L += [f"Not measured yet: {', '.join(missing)}.", ""]
    L += ["## Criteria", ""]
    L += [
        f"Each run is evaluated after training on the training objects, through the trial "
        f"runner (`grasp_learning.trial`), trials {trial.ABLATION.start}-"
        f"{trial.ABLATION.stop - 1} (`trial.ABLATION`; 10 per object and start kind unless the "
        "run says otherwise), each start kind (static, close fingers, shallow grasp) "
        "separately, noise-free, the policy the recipe selects (`best/`; `final/` if none).",
        "",
        "| column | threshold | start kinds | a trial passes when |",
        "| --- | --- | --- | --- |",
        *(
            f"| {c.label} | {_pct(c.threshold)} | {', '.join(c.kinds)} | {c.text} |"
            for c in CRITERIA
        ),
        "",
    ]
    L += ["## Measured values", ""]
    measured = [v for v in runs.values() if "measured" in v]
    if not measured:
        L += ["No run evaluated yet.", ""]
    else:
        L += [
            "Passed trials / trials, the fraction, its 95 % Wilson interval and the mark, per "
            "run and start kind; values of start kinds outside a column's mark are given for "
            "reference, unmarked.",
            "",
            "| run | policy | start kind | " + " | ".join(c.label for c in CRITERIA) + " |",
            "| --- | --- | --- | " + " | ".join("---" for _ in CRITERIA) + " |",
        ]
    for name, v in runs.items():
        if "measured" not in v:
            continue
        ev = v["evaluation"]
        pol = f"`{ev['policy']}/` @ {ev.get('policy_steps')}"
        for kind in START_KINDS:
            cells = []
            for c in CRITERIA:
                m = v["measured"][c.key]["per_kind"].get(kind)
                if m is None:
                    cells.append("")
                    continue
                lo, hi = m["ci95"]
                mark = f" {MARK[m['mark']]}" if kind in c.kinds else ""
                cells.append(
                    f"{m['k']}/{m['n']} = {_pct(m['value'])} ({_pct(lo)}-{_pct(hi)}){mark}"
                )
            L.append(f"| {name} | {pol} | {kind} | " + " | ".join(cells) + " |")
    if measured:
        objs = sorted({o for v in measured for o in v["evaluation"]["objects"]})
        idx = sorted({i for v in measured for i in v["evaluation"]["trial_indices"]})
        L += ["", f"Objects: {', '.join(objs)}; trial indices {idx[0]}-{idx[-1]}.", ""]
    L += ["## Where we disagree with the paper", ""]
    disagree = []
    for name, v in runs.items():
        paper = PAPER_TABLE_II.get(ROW_BY_NAME[v["row"]].paper or "")
        if "measured" not in v or paper is None:
            continue
        ours = marks_of(v["measured"])
        cols = [c for c, o, p in zip(CRITERIA, ours, paper, strict=True) if o != p]
        if not cols:
            continue
        disagree.append(name)
        L += [
            f"- **{name}**: {', '.join(c.label for c in cols)} (ours "
            f"{' '.join(MARK[m] for m in ours)}, paper {' '.join(MARK[m] for m in paper)}). "
            "Observed:"
        ]
        L += [f"  - {line}" for line in _observed(v)]
        ev = v["evaluation"]
        for c in cols:
            # an episode to look at: the first trial whose outcome is the paper's opposite
            want = not PAPER_TABLE_II[ROW_BY_NAME[v["row"]].paper][CRITERIA.index(c)]
            t = next(
                (t for t in ev["trials"] if t["task"] in c.kinds and c.passed(t) == want), None
            )
            if t is None:
                continue
            first, n = min(ev["trial_indices"]), len(ev["trial_indices"])
            L += [
                f"  - {c.label}, a trial that {'passed' if want else 'failed'}: `python "
                f"scripts/trace_trial.py {t['obj']} {t['task']} {t['index']} --model "
                f"runs/study/{name}/{ev['policy']} --trials {n} --first-trial {first}`"
            ]
    if not disagree:
        L += ["None among the measured runs." if measured else "Nothing measured yet."]
    notes = results / "observations.md"
    if notes.exists():
        L += ["", f"Notes from watching the episodes (`{notes.name}` beside the runs):", ""]
        L += [notes.read_text().strip()]
    L += ["", "## Learning curves (Fig. 8)", ""]
    for p in figures.glob("*.png") if figures.is_dir() else []:
        p.unlink()  # figures of runs no longer stored must not linger
    progress = {}
    for name, v in runs.items():
        with contextlib.suppress(plot.LogError):
            progress[name] = plot.read_progress(v["dir"] / "progress.csv")
    if progress:
        evals = {n: plot.read_eval(runs[n]["dir"] / "eval.csv") for n in progress}
        paths = plot.plot_runs(progress, evals, figures, window=smooth, per_term=True)
        used = _weighted_terms(runs)
        for p in paths:  # terms no run weighs stay in the overview, without a figure of their own
            if p.stem.startswith("reward_") and p.stem[len("reward_") :] not in used:
                p.unlink()
        paths = [p for p in paths if p.exists()]
        L += [
            "Every run's reward terms (unweighted, mean per step) and episode return against "
            f"env steps (moving average of {smooth} rollouts), and the periodic lift success "
            "on the training objects:",
            "",
        ]
        L += [f"![{p.stem}]({rel(p, out.parent)})" for p in paths]
    else:
        L += ["No learning curves yet: no run's `progress.csv` is stored."]
    L += ["", "## Wall time", ""]
    if runs:
        L += [
            "| run | env steps | training | of it, selection evaluations | ablation "
            "evaluation | env steps/s | attempts | machine (the last attempt's) |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        total = 0.0
        for name, v in runs.items():
            done = v.get("done") or {}
            tail = _progress_tail(v["dir"] / "progress.csv")
            steps = done.get("steps") or tail.get("steps")
            tw = done.get("train_wall_s") or (float(tail["wall_s"]) if tail.get("wall_s") else None)
            ew = done.get("eval_wall_s")
            total += (tw or 0.0) + (ew or 0.0)
            attempts = done.get("attempts") or []
            att = (attempts or [{}])[-1].get("machine", {})
            mach = att.get("cpu", "—") + (f"; {att['probe_text']}" if "probe_text" in att else "")
            rate = f"{float(steps) / tw:.0f}" if steps and tw else "—"
            status = "" if done else " (unfinished)"
            L.append(
                f"| {name}{status} | {steps or '—'} | {_hours(tw)} | "
                f"{_hours(done.get('train_eval_s'))} | {_hours(ew)} | {rate} | "
                f"{len(attempts) or '—'} | {mach} |"
            )
        span = sum(
            (i.get("end") or i.get("last_progress") or i["start"]) - i["start"]
            for i in study.get("invocations", [])
            if i.get("launched")
        )
        L += [
            "",
            f"The study: {_hours(total)} of runs (training and evaluation, summed), "
            f"{_hours(span) if span else '—'} elapsed over the invocations that ran jobs "
            f"({len([i for i in study.get('invocations', []) if i.get('launched')])}).",
        ]
    else:
        L += ["No run stored yet."]
    L += ["", *_ray_overhead(results / RAY_OVERHEAD)]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(L) + "\n")
    return out


RAY_OVERHEAD = "ray_overhead.json"  # benchmarks/ray_overhead.py --json, beside the runs


def _ray_overhead(path: Path) -> list[str]:
    """What the Ray layer costs against the same jobs run plainly (the issue allows 5 %)."""
    if not path.exists():
        return [
            "Ray's overhead: no measurement stored "
            f"(`python benchmarks/ray_overhead.py --json results/ablation/{RAY_OVERHEAD}`)."
        ]
    b = json.loads(path.read_text())
    mach = b.get("machine", {})
    return [
        f"Ray's overhead (`{b['command']}`, {b['jobs']} smoke jobs of {b['steps']} env steps "
        f"each side): plain {statistics.median(b['plain_s']):.1f} s, through Ray "
        f"{statistics.median(b['ray_s']):.1f} s, ratio {b['ratio']:.3f} on these tiny jobs; "
        f"Ray's cost {b['ray_cost_s']:+.1f} s per study (its start, shutdown and the task "
        f"workers' imports), on runs of {b['study_run_s'] / 3600:.0f} h a ratio of "
        f"{b['projected_ratio']:.4f} (limit 1.05). Machine: {mach.get('cpu', '?')} "
        f"({mach.get('cpus', '?')} CPUs), load {b['load_before']:.2f} before and "
        f"{b['load_after']:.2f} after; {b['probe_before_text']}."
    ]


# ----------------------------------------------------------------------------- CLI
def _rows(text: str) -> list[str]:
    if text == "all":
        return [r.name for r in ROWS]
    rows = [t.strip() for t in text.split(",") if t.strip()]
    bad = [r for r in rows if r not in ROW_BY_NAME]
    if bad or not rows:
        raise argparse.ArgumentTypeError(
            f"unknown rows {bad or [text]}; known: {', '.join(ROW_BY_NAME)} or all"
        )
    return rows


def _seeds(text: str) -> list[int]:
    try:
        return [int(s) for s in text.split(",") if s.strip()]
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"--seeds takes integers like 1,2 ({e})") from e


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="grasp_study", description=__doc__.split("\n")[0])
    ap.add_argument("--recipe", default=str(RECIPE), help="the recipe the rows derive from")
    ap.add_argument("--root", default=str(DEFAULT_ROOT), help="run directories' parent")
    ap.add_argument("--rows", type=_rows, default=_rows("all"), help="comma list, or all")
    ap.add_argument(
        "--seeds", type=_seeds, help="these seeds of every row (default: 1, and 2 for complete)"
    )
    ap.add_argument(
        "--second-seed",
        action="store_true",
        help="then seed 2 for every row whose seed-1 marks differ from the paper's",
    )
    ap.add_argument("--budget", type=int, help=f"env steps per run (default {STUDY_BUDGET})")
    ap.add_argument(
        "--trials", type=int, default=10, help="ablation trials per object and start kind"
    )
    ap.add_argument("--policy", choices=("best", "final"), default="best")
    ap.add_argument("--no-probe", dest="probe", action="store_false", help="skip the probe")
    ap.add_argument("--address", help="a Ray cluster (default: RAY_ADDRESS, else local)")
    ap.add_argument("--cpus-per-job", type=int, default=CPUS_PER_JOB)
    ap.add_argument("--list", action="store_true", help="print the plan and the runs' states")
    ap.add_argument("--collect", action="store_true", help="copy small logs to --results")
    ap.add_argument("--report", action="store_true", help="write --out from --results")
    ap.add_argument("--results", default=str(DEFAULT_RESULTS))
    ap.add_argument("--out", default=str(DEFAULT_REPORT), help="the report (markdown)")
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if args.budget is not None and args.budget < 1:
        ap.error("--budget must be positive")
    if not 1 <= args.trials <= len(ABLATION):
        ap.error("--trials must be in 1..10 (the ablation range)")
    if args.cpus_per_job < 1:
        ap.error("--cpus-per-job must be positive")
    if args.collect or args.report:
        if args.collect:
            files = collect(Path(args.root), Path(args.results))
            print(f"collected {len(files)} files into {args.results}")
        if args.report:
            print(f"wrote {report(Path(args.results), Path(args.out))}")
        return 0
    recipe = load_recipe(args.recipe)
    if args.list:
        budget = study_budget(recipe, args.budget)
        jobs = plan(recipe, Path(args.root), args.rows, args.seeds, budget, args.trials)
        for j in jobs:
            print(f"{j.name:20s} {job_state(j):22s} {ROW_BY_NAME[j.row].switch}")
        print(f"{len(jobs)} runs of {budget} env steps; run directories under {args.root}")
        return 0
    return run_study(args, recipe)


if __name__ == "__main__":
    sys.exit(main())
