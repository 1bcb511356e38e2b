"""PPO training of the unified reach-grasp-recover policy (paper section III-A), on 2 cores.

Readable top to bottom in the spirit of CleanRL's ppo_continuous_action.py: every
hyperparameter is a field of `TrainConfig` with a one-line docstring; the recipe
(configs/grasp.json, the default) overrides them by name, and whatever changes during a run is
its `schedule` (`grasp_learning.schedule`), so one command goes from random weights to a policy.
stable-baselines3's PPO runs the algorithm on the project's vector environment, split over two
worker processes.

    grasp_train --config configs/grasp.json --run runs/grasp --seed 1          # start
    grasp_train --config configs/grasp.json --run runs/grasp --seed 1 --resume # go on
    grasp_train ... --export models/ppo_grasp                                  # ship the best

Logs: runs/<name>/progress.csv and TensorBoard (every reward term separately, Fig. 8), the
periodic evaluation (lift success on the training objects only, never the unseen set) in
eval.csv (with `eval_key_trials`, close-fingers recovery in eval_close_fingers.csv), a checkpoint
every few minutes (checkpoint.pt, loaded with weights_only=True) and the best policy so far (by
training-object lift success; `selection.replaces_best`) in best/, every evaluated policy in
policies/<steps>/. Ctrl-C (to the whole process group, workers included) saves and exits 0.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from grasp_learning.config import EnvConfig, default_config
from grasp_learning.reopen_demo import Stopped
from grasp_learning.schedule import Schedule
from grasp_learning.schedule import apply_env_values as schedule_env
from grasp_learning.selection import replaces_best

ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}


@dataclass
class TrainConfig:
    seed: int = 1
    """seed of the environments' random streams and of torch"""
    total_timesteps: int = 3_000_000
    """environment steps (policy steps of one env) to train for"""
    n_envs: int = 16
    """environments stepped together (mujoco.batch on both cores)"""
    n_workers: int = 2
    """processes the environments are split over (2: perception and reward on both cores)"""
    n_steps: int = 128
    """steps per env per rollout (rollout = n_envs * n_steps transitions)"""
    batch_size: int = 512
    """minibatch size of the PPO update"""
    n_epochs: int = 5
    """passes over each rollout"""
    learning_rate: float = 3e-4
    """Adam learning rate"""
    gamma: float = 0.99
    """discount factor (horizon ~100 steps = 4 s)"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_range: float = 0.2
    """PPO surrogate clipping"""
    ent_coef: float = 0.0
    """entropy bonus"""
    vf_coef: float = 0.5
    """value loss weight"""
    max_grad_norm: float = 0.5
    """gradient clipping"""
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    """two hidden layers for the actor and for the critic, as in the paper"""
    activation: str = "tanh"
    """hidden activation"""
    log_std_init: float = -0.5
    """initial log standard deviation of the Gaussian policy"""
    clip_obs: float = 10.0
    """observation normalisation clip"""
    normalize_reward: bool = True
    """VecNormalize reward scaling (statistics saved with checkpoints)"""
    checkpoint_minutes: float = 4.0
    """wall minutes between checkpoints"""
    probe_repeats: int = 3
    """machine probe blocks timed at each start, in run.json beside the wall time (0: none)"""
    eval_every: int = 100_000
    """env steps between evaluations through the trial runner"""
    eval_trials: int = 5
    """static trials per training object at each evaluation"""
    final_eval: bool = True
    """evaluate the policy at the end of the budget too (the last policy is a candidate)"""
    eval_key_trials: int = 0
    """close-fingers trials per training object at each evaluation (0: none), at indices
    from EVAL_KEY_FIRST_TRIAL (not the gate's 0-4); their recovered fraction breaks ties"""
    select_tolerance: float = 0.0
    """evaluations whose lift is within this of the best lift so far count as tied; among
    tied ones the highest close-fingers recovery (then the latest) is best/"""
    scripted_start: dict | None = None
    """settings of the scripted start by `scripted_start.ScriptedStartConfig` field (seed: the
    run's unless set), run once before the first rollout: the actor cloned from the scripted
    baseline by DAgger; None: PPO from random weights"""
    reopen_anchor: float = 0.0
    """weight of the reopen anchor (`grasp_learning.reopen_anchor`; schedulable) in PPO's loss:
    least squares of the actor's mean on the scripted start's expert labels at the states where
    the hand reopens after a failure (0: off; needs scripted_start)"""
    anchor_batch_size: int = 256
    """anchor states drawn for each PPO minibatch step"""
    demo_at: int = 0
    """env step at which the back-off demonstration stage runs, once (0: never): DAgger
    (`grasp_learning.reopen_demo`) whose expert backs the wrist off at close-fingers starts, a
    scripted move, and is this run's own policy of that moment everywhere else"""
    demo: dict = field(default_factory=dict)
    """that stage's settings by `reopen_demo.DemoConfig` field (its defaults; seed: the run's)"""
    torch_threads: int = 2
    """threads of the PPO update"""
    schedule: dict = field(default_factory=dict)
    """values as functions of the env step (`grasp_learning.schedule`): learning_rate,
    ent_coef, clip_range, batch_size, n_epochs, reopen_anchor, env.p_*, env.noise_sigma,
    env.reward_scales.<term>"""
    env: EnvConfig = field(default_factory=default_config)
    """the environment (reward scales, key initial states, ...)"""

    def validate(self) -> None:
        """Refuse values that would fail later (a division by zero, an empty batch)."""
        positive = (
            "total_timesteps",
            "n_envs",
            "n_workers",
            "n_steps",
            "batch_size",
            "n_epochs",
            "anchor_batch_size",
        )
        for name in positive:
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be a positive integer, not {v!r}")
        if self.n_envs % self.n_workers:
            raise ValueError(f"n_envs {self.n_envs} must be a multiple of n_workers")
        sched = Schedule(self.schedule)  # (its own errors first: the batch sizes read it)
        sizes = [self.batch_size, *sched.levels("batch_size")]
        for size in sizes:
            if (self.n_envs * self.n_steps) % int(size):
                raise ValueError(
                    f"batch_size {int(size)} must divide a rollout of n_envs * n_steps = "
                    f"{self.n_envs * self.n_steps} transitions"
                )
        for name in ("learning_rate", "clip_range", "clip_obs"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, not {getattr(self, name)!r}")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in (0, 1], not {getattr(self, name)!r}")
        for name in ("ent_coef", "vf_coef", "max_grad_norm", "checkpoint_minutes", "reopen_anchor"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, not {getattr(self, name)!r}")
        for name in ("eval_every", "eval_trials"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive integer")
        if not isinstance(self.probe_repeats, int) or self.probe_repeats < 0:
            raise ValueError(f"probe_repeats must be an integer >= 0, not {self.probe_repeats!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}")
        if not self.hidden or any(not isinstance(h, int) or h < 1 for h in self.hidden):
            raise ValueError(f"hidden must be a list of positive layer sizes, not {self.hidden!r}")
        if not isinstance(self.demo_at, int) or isinstance(self.demo_at, bool) or self.demo_at < 0:
            raise ValueError(f"demo_at must be an env step >= 0, not {self.demo_at!r}")
        demo_config(self)
        if scripted_start_config(self) is None and self.anchored():
            raise ValueError(
                "reopen_anchor needs the scripted start (its data): set scripted_start"
            )
        self.env.validate()

    def anchored(self) -> bool:
        """The reopen anchor is on at some step (its weight or a scheduled level above 0)."""
        levels = Schedule(self.schedule).levels("reopen_anchor")
        return self.reopen_anchor > 0 or any(v > 0 for v in levels)

    @classmethod
    def from_file(cls, path: str | Path | None) -> TrainConfig:
        if path is None:
            return cls()
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except FileNotFoundError as e:
            raise SystemExit(f"config file not found: {p}") from e
        except json.JSONDecodeError as e:
            raise SystemExit(f"{p}: not valid JSON ({e})") from e
        known = {f.name for f in dataclasses.fields(cls)}
        bad = set(d) - known - {"comment"}
        if bad:
            raise SystemExit(f"{p}: unknown keys {sorted(bad)}")
        d.pop("comment", None)
        try:
            env = EnvConfig.from_dict(d.pop("env", {}))
        except (TypeError, ValueError) as e:
            raise SystemExit(f"{p}: bad env section ({e})") from e
        cfg = cls(**d, env=env)
        try:
            cfg.validate()
        except (TypeError, ValueError) as e:
            raise SystemExit(f"{p}: {e}") from e
        return cfg

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["env"] = self.env.to_dict()
        return d


def make_model(cfg: TrainConfig, venv):
    from stable_baselines3 import PPO

    from grasp_learning.asymmetric import AsymmetricPolicy

    return PPO(
        # with the env's privileged block the critic reads it and the actor S alone
        AsymmetricPolicy if cfg.env.privileged_state else "MlpPolicy",
        venv,
        learning_rate=cfg.learning_rate,
        n_steps=cfg.n_steps,
        batch_size=cfg.batch_size,
        n_epochs=cfg.n_epochs,
        gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda,
        clip_range=cfg.clip_range,
        ent_coef=cfg.ent_coef,
        vf_coef=cfg.vf_coef,
        max_grad_norm=cfg.max_grad_norm,
        seed=cfg.seed,
        device="cpu",
        policy_kwargs={
            "net_arch": {"pi": list(cfg.hidden), "vf": list(cfg.hidden)},
            "activation_fn": ACTIVATIONS[cfg.activation],
            "log_std_init": cfg.log_std_init,
        },
        verbose=0,
    )


def make_venv(cfg: TrainConfig):
    from stable_baselines3.common.vec_env import VecNormalize

    from grasp_learning.env import GraspVecEnv
    from grasp_learning.parallel_env import ParallelVecEnv
    from grasp_learning.sb3_vec import SB3VecEnv

    if cfg.n_workers > 1:
        env = ParallelVecEnv(cfg.n_envs, cfg.env, seed=cfg.seed, n_workers=cfg.n_workers)
    else:
        env = GraspVecEnv(cfg.n_envs, cfg.env, seed=cfg.seed)
    return VecNormalize(
        SB3VecEnv(env),
        norm_obs=True,
        norm_reward=cfg.normalize_reward,
        clip_obs=cfg.clip_obs,
        gamma=cfg.gamma,
    )


# ----------------------------------------------------------------------------- checkpoints
def save_checkpoint(
    path: Path, model, venv, state: dict, tensors: dict[str, torch.Tensor] | None = None
) -> None:
    """Tensors and plain numbers only, so that loading needs no pickle (weights_only=True);
    `tensors`: a stage's data that a resumed run needs (the reopen anchor's)."""
    ckpt = {
        "policy": model.policy.state_dict(),
        "optimizer": model.policy.optimizer.state_dict(),
        "obs_rms": {
            k: torch.as_tensor(np.asarray(getattr(venv.obs_rms, k), dtype=np.float64))
            for k in ("mean", "var", "count")
        },
        "ret_rms": {
            k: torch.as_tensor(np.asarray(getattr(venv.ret_rms, k), dtype=np.float64))
            for k in ("mean", "var", "count")
        },
        "num_timesteps": int(model.num_timesteps),
        "state": json.dumps(state),
        **({"tensors": tensors} if tensors else {}),
    }
    tmp = path.with_suffix(".tmp")
    torch.save(ckpt, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path, model, venv, tensors: dict | None = None) -> dict:
    """The run's state; the model and the normalisation statistics loaded in place, and the
    checkpoint's stage data into `tensors` (if given)."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, EOFError) as e:
        raise SystemExit(f"{path}: cannot read checkpoint ({e})") from e
    model.policy.load_state_dict(ckpt["policy"])
    model.policy.optimizer.load_state_dict(ckpt["optimizer"])
    for name in ("obs_rms", "ret_rms"):
        rms = getattr(venv, name)
        for k, v in ckpt[name].items():
            val = v.numpy()
            setattr(rms, k, float(val) if k == "count" else val)
    model.num_timesteps = int(ckpt["num_timesteps"])
    if tensors is not None:
        tensors.update(ckpt.get("tensors", {}))
    return json.loads(ckpt["state"])


def _previous_env_config(path: Path) -> dict | None:
    """The environment section of a run directory's config.json, if one is there."""
    try:
        return EnvConfig.from_dict(json.loads(path.read_text())["env"]).to_dict()
    except (OSError, KeyError, ValueError, TypeError):
        return None


def _extend_columns(path: Path, columns: list[str]) -> None:
    """Rewrite a run's progress.csv under `columns` if a newer version added some (a resumed run
    logs a new reward term): old rows get empty cells there; nothing is dropped."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0] == columns:
        return
    missing = [c for c in rows[0] if c not in columns]
    if missing:
        raise SystemExit(f"{path}: columns {missing} are not logged by this version")
    old = [dict(zip(rows[0], r, strict=False)) for r in rows[1:]]
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(columns)
        out.writerows([[r.get(c, "") for c in columns] for r in old])
    os.replace(tmp, path)


def _record_run(
    run_dir: Path, commit: str, resume: bool, argv: list[str] | None, probe_repeats: int = 3
) -> None:
    """run.json: the command, commit and machine of each start of the run (a resume appends).
    argv: the equivalent `grasp_train` arguments (default: this process's own)."""
    from grasp_learning.machine import describe, probe

    path = run_dir / "run.json"
    info = json.loads(path.read_text()) if resume and path.exists() else {}
    start = {
        "argv": ["grasp_train", *(sys.argv[1:] if argv is None else argv)],
        "git_commit": commit,
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        **describe(),
    }
    if probe_repeats > 0:  # how fast the machine was at the start (wall times compare by it)
        start["probe"] = probe(probe_repeats)
    info = {**start, "starts": [*info.get("starts", []), start]}
    path.write_text(json.dumps(info, indent=2) + "\n")


# ----------------------------------------------------------------------------- evaluation
EVAL_KEY_FIRST_TRIAL = 100  # selection's close-fingers trials: indices apart from the gate's


def evaluate(model, venv, cfg: TrainConfig, out_dir: Path, card: dict) -> dict:
    """Lift success of the current policy on the training objects (static, noise-free), and
    with `eval_key_trials` the fraction of close-fingers starts it recovers from.

    Scaled variants (`name@s`, size augmentation) train but are not evaluated: selection
    uses the training objects themselves.
    """
    from grasp_learning import trial
    from grasp_learning.export import export_policy
    from grasp_policy_node.policy import LearnedPolicy
    from grasp_sim_node import objects as objmod

    export_policy(model, venv.obs_rms.mean, venv.obs_rms.var, out_dir, card)
    policy = LearnedPolicy(out_dir)
    per_obj = {}
    for name in dict.fromkeys(objmod.base_name(n) for n in cfg.env.objects):
        res = trial.run_trials(
            policy, objmod.load_object(name), "static", range(cfg.eval_trials), config=cfg.env
        )
        per_obj[name] = float(np.mean([r.success for r in res]))
    out = {"lift_success": float(np.mean(list(per_obj.values()))), "per_object": per_obj}
    if cfg.eval_key_trials > 0:
        key = []
        for name in per_obj:
            key += trial.run_trials(
                policy,
                objmod.load_object(name),
                "close_fingers",
                range(EVAL_KEY_FIRST_TRIAL, EVAL_KEY_FIRST_TRIAL + cfg.eval_key_trials),
                config=cfg.env,
            )
        out["close_fingers_recovered"] = trial.summarize(key)["recovered_fraction"]
    return out


# ---------------------------------------------------------------- the demonstration stage
def demo_config(cfg: TrainConfig):
    """The demonstration stage's `reopen_demo.DemoConfig` (its seed the run's unless set);
    a field it lacks or a value it refuses names itself."""
    from grasp_learning.reopen_demo import DemoConfig

    return _stage_settings(DemoConfig, cfg.demo, cfg.seed, "demo")


def _stage_settings(cls, given: dict, seed: int, name: str):
    """A stage's settings (`cls`, a dataclass with `validate`) from its config section `name`,
    the seed the run's unless set; an unknown field or a refused value names both."""
    known = {f.name for f in dataclasses.fields(cls)}
    bad = sorted(set(given) - known)
    if bad:
        raise ValueError(f"{name}: unknown fields {bad}; known: {sorted(known)}")
    settings = cls(**{"seed": seed, **given})
    try:
        settings.validate()
    except ValueError as e:
        raise ValueError(f"{name}: {e}") from e
    return settings


def scripted_start_config(cfg: TrainConfig):
    """The scripted start's `ScriptedStartConfig` (None: none); a field it lacks or a value it
    refuses names itself."""
    from grasp_learning.scripted_start import ScriptedStartConfig

    if cfg.scripted_start is None:
        return None
    if not isinstance(cfg.scripted_start, dict):
        raise ValueError(f"scripted_start must be an object or null, not {cfg.scripted_start!r}")
    return _stage_settings(ScriptedStartConfig, cfg.scripted_start, cfg.seed, "scripted_start")


def run_demo_stage(
    model, venv, cfg: TrainConfig, env_cfg: EnvConfig, card: dict, log, stop=None
) -> dict:
    """The back-off demonstration stage on the model's actor, in place: its policy exported as
    it is now, DAgger-fitted (`reopen_demo.run`, environments of `env_cfg`), loaded back (the
    critic, log std and observation statistics stay). Returns the stage's summary; a `stop()`
    during it raises `reopen_demo.Stopped` with the actor unchanged."""
    import tempfile

    from grasp_learning import reopen_demo
    from grasp_learning.export import export_policy, load_actor

    with tempfile.TemporaryDirectory() as tmp:
        before, after = Path(tmp) / "before", Path(tmp) / "after"
        export_policy(model, venv.obs_rms.mean, venv.obs_rms.var, before, card)
        out = reopen_demo.run(before, env_cfg, after, demo_config(cfg), log=log, stop=stop)
        load_actor(model, venv, after)
    out.pop("from", None)  # a temporary directory
    return out


# ----------------------------------------------------------------------------- the loop
def train(
    cfg: TrainConfig,
    run_dir: Path,
    resume: bool = False,
    init_actor: Path | None = None,
    argv: list[str] | None = None,
) -> dict:
    """Train (or, with `resume`, go on training) in run_dir; argv: the `grasp_train` arguments
    recorded in run.json for a caller that is not the CLI (the ablation study's jobs)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    from grasp_learning.export import git_commit
    from grasp_learning.reward import TERMS

    torch.set_num_threads(cfg.torch_threads)
    commit = git_commit()  # the code this process loaded, not whatever HEAD is at an evaluation
    run_dir.mkdir(parents=True, exist_ok=True)
    old_env = _previous_env_config(run_dir / "config.json")
    _record_run(run_dir, commit, resume, argv, cfg.probe_repeats)
    (run_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    venv = make_venv(cfg)
    model = make_model(cfg, venv)
    sched = Schedule(cfg.schedule)
    raw_env = venv.venv.env  # GraspVecEnv or ParallelVecEnv under VecNormalize and SB3VecEnv
    env_keys = list(sched.env_values(0))
    # SB3 asks its schedules for "progress remaining"; ours are functions of the env step, read
    # from the model itself, so that a resumed run gets the values of an uninterrupted one
    model.lr_schedule = lambda _: sched.value(
        "learning_rate", model.num_timesteps, cfg.learning_rate
    )
    model.clip_range = lambda _: sched.value("clip_range", model.num_timesteps, cfg.clip_range)

    def env_at(n: int) -> EnvConfig:
        """A copy of the env config with its scheduled values at env step n (for a stage's own
        environments)."""
        env_cfg = dataclasses.replace(cfg.env, reward_scales=dict(cfg.env.reward_scales))
        schedule_env(env_cfg, sched.env_values(n))
        return env_cfg

    def apply_schedule() -> dict[str, float]:
        """Set the scheduled values for the coming rollout; returns what the envs now use."""
        n = model.num_timesteps
        model.ent_coef = sched.value("ent_coef", n, cfg.ent_coef)
        # SB3's update reads both afresh each time: the minibatch size and the passes over a rollout
        model.batch_size = int(sched.value("batch_size", n, cfg.batch_size))
        model.n_epochs = int(sched.value("n_epochs", n, cfg.n_epochs))
        if not env_keys:
            return {}
        raw_env.set_env_values(sched.env_values(n))
        used = raw_env.get_env_values(env_keys)
        return {k: used[0][k] for k in env_keys} if all(u == used[0] for u in used) else {}

    state = {
        "wall_s": 0.0,
        "best_lift": -1.0,
        "last_eval": 0,
        "first_90_s": None,
        "first_90_steps": None,
        "evals": [],
    }
    ckpt_path = run_dir / "checkpoint.pt"
    tensors: dict = {}  # stage data that travels in the checkpoint (the reopen anchor's)
    if resume:
        if not ckpt_path.exists():
            raise SystemExit(f"--resume: no checkpoint at {ckpt_path}")
        state = load_checkpoint(ckpt_path, model, venv, tensors)
        print(f"resumed at {model.num_timesteps} steps ({state['wall_s'] / 60:.1f} min)")
        if old_env is not None and old_env != cfg.env.to_dict():
            # another task: its best lift is not comparable, selection starts afresh
            print(
                f"the environment config changed since the checkpoint; best lift so far "
                f"({state['best_lift']:.2f}) is not carried over"
            )
            state["best_lift"] = -1.0
            state["best_eval"] = None
    if init_actor is not None:
        if not resume:
            raise SystemExit("--init-actor needs --resume (the checkpoint gives the critic)")
        done = state.get("init_actor")
        if done and done.get("run") == str(run_dir):  # applied when this run began
            print(
                f"--init-actor ignored: {done['from']} was loaded into {run_dir} at "
                f"{done['steps']} steps already"
            )
        else:
            from grasp_learning.export import load_actor
            from grasp_policy_node.policy import PolicyLoadError

            try:
                load_actor(model, venv, init_actor)
            except (PolicyLoadError, ValueError, KeyError) as e:
                raise SystemExit(f"--init-actor {init_actor}: {e}") from e
            state["init_actor"] = {
                "from": str(init_actor),
                "steps": int(model.num_timesteps),
                "run": str(run_dir),
            }
            print(f"actor and observation statistics from {init_actor}")
    writer = SummaryWriter(str(run_dir / "tb"))
    csv_path = run_dir / "progress.csv"
    sched_columns = [f"sched/{k}" for k in sched.values(0)]
    columns = (
        ["steps", "wall_s", "fps", "ep_return", "ep_length", "ep_self_collision"]
        + [f"r/{t}" for t in TERMS]
        + ["policy_loss", "value_loss", "approx_kl", "std"]
        + (["anchor_loss"] if cfg.anchored() else [])  # the reopen anchor's mean loss
        + sched_columns
    )
    new_csv = not (resume and csv_path.exists())
    if not new_csv:
        _extend_columns(csv_path, columns)
    csv_file = open(csv_path, "a" if not new_csv else "w", newline="")
    csv_out = csv.writer(csv_file)
    if new_csv:
        csv_out.writerow(columns)
    card_base = {
        "config": cfg.to_dict(),
        "algorithm": "PPO (stable-baselines3)",
        "actor": {"hidden": list(cfg.hidden), "activation": cfg.activation},
        "normalize": {"clip_obs": cfg.clip_obs, "epsilon": 1e-8},
    }

    def run_evaluation(n: int) -> None:
        """Evaluate the current policy (training objects only), log it and keep the best."""
        t_eval = time.time()
        state["last_eval"] = n
        card = {
            **card_base,
            "total_steps": n,
            "wall_s": state["wall_s"],
            "git_commit": commit,
        }
        ev = evaluate(model, venv, cfg, run_dir / "last", card)
        ev.update(steps=n, wall_s=state["wall_s"])
        # every evaluated policy is kept (small), for learning-curve points measured afterwards
        shutil.copytree(run_dir / "last", run_dir / "policies" / f"{n:09d}", dirs_exist_ok=True)
        state["evals"].append(ev)
        writer.add_scalar("eval/lift_success", ev["lift_success"], n)
        with open(run_dir / "eval.csv", "a") as f:
            f.write(
                f"{n},{state['wall_s']:.1f},{ev['lift_success']:.3f},"
                f"{json.dumps(ev['per_object'])}\n"
            )
        rec = ev.get("close_fingers_recovered")
        if rec is not None:
            writer.add_scalar("eval/close_fingers_recovered", rec, n)
            with open(run_dir / "eval_close_fingers.csv", "a") as f:
                f.write(f"{n},{state['wall_s']:.1f},{rec:.3f}\n")
        if ev["lift_success"] >= 0.9 and state["first_90_s"] is None:
            state["first_90_s"], state["first_90_steps"] = state["wall_s"], n
        state["best_lift"] = max(state["best_lift"], ev["lift_success"])
        if replaces_best(ev, state.get("best_eval"), state["best_lift"], cfg.select_tolerance):
            state["best_eval"] = ev
            if (run_dir / "best").exists():
                shutil.rmtree(run_dir / "best")
            shutil.copytree(run_dir / "last", run_dir / "best")
            card_path = run_dir / "best" / "policy.json"
            best = json.loads(card_path.read_text())
            best["training_eval"] = ev
            card_path.write_text(json.dumps(best, indent=2) + "\n")
        tqdm.write(
            f"eval @ {n}: lift {ev['lift_success']:.2f} {ev['per_object']}"
            + ("" if rec is None else f"; close fingers recovered {rec:.2f}")
        )
        state["eval_s"] = state.get("eval_s", 0.0) + time.time() - t_eval

    class Monitor(BaseCallback):
        def _on_training_start(self) -> None:
            self.t0 = time.time() - state["wall_s"]
            self.t_ckpt = time.time()
            self.terms = {t: [] for t in TERMS}
            self.eps: list[dict] = []
            self.bar = tqdm(
                total=cfg.total_timesteps,
                initial=self.model.num_timesteps,
                unit="step",
                dynamic_ncols=True,
                smoothing=0.05,
                mininterval=0.1 if sys.stderr.isatty() else 30.0,  # a log file gets a line in 30 s
            )
            self.steps0, self.tfps = self.model.num_timesteps, time.time()
            self.used: dict[str, float] = {}

        def _on_rollout_start(self) -> None:
            n = self.model.num_timesteps
            self.used = {k: v for k, v in sched.values(n).items() if not k.startswith("env.")}
            self.used.update({f"env.{k}": v for k, v in apply_schedule().items()})
            if anchor is not None:  # for the update after this rollout
                self.model.policy.optimizer.set_update(
                    sched.value("reopen_anchor", n, cfg.reopen_anchor),
                    np.random.default_rng([cfg.seed, n]),
                )
            if cfg.demo_at and n >= cfg.demo_at and state.get("demo") is None:
                # between an update and the next rollout, so the rollout is the new actor's
                t = time.time()
                card = {**card_base, "total_steps": n, "git_commit": commit}
                try:
                    out = run_demo_stage(
                        self.model,
                        self.training_env,
                        cfg,
                        env_at(n),
                        card,
                        tqdm.write,
                        stop=lambda: stop["now"],
                    )
                except Stopped:  # Ctrl-C: the run stops at its next step, the stage reruns
                    tqdm.write(f"demonstration stage at {n} steps: stopped, not applied")
                    return
                state["demo"] = {**out, "steps": int(n), "wall_s": time.time() - t}
                tqdm.write(f"demonstration stage at {n} steps: {time.time() - t:.0f} s")
                save_checkpoint(ckpt_path, self.model, self.training_env, state, tensors)

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                for t in TERMS:
                    self.terms[t].append(info[f"r/{t}"])
                if "episode" in info:
                    self.eps.append(info["episode"])
            self.bar.update(cfg.n_envs)
            return not stop["now"]

        def _on_rollout_end(self) -> None:
            n = self.model.num_timesteps
            state["wall_s"] = time.time() - self.t0
            fps = (n - self.steps0) / max(time.time() - self.tfps, 1e-9)
            self.steps0, self.tfps = n, time.time()
            eps = self.eps[-200:]
            logs = self.model.logger.name_to_value
            row = {
                "steps": n,
                "wall_s": round(state["wall_s"], 1),
                "fps": round(fps, 1),
                "ep_return": np.mean([e["r"] for e in eps]) if eps else float("nan"),
                "ep_length": np.mean([e["l"] for e in eps]) if eps else float("nan"),
                "ep_self_collision": np.mean([e["self_collision"] for e in eps])
                if eps
                else float("nan"),
                **{f"r/{t}": float(np.mean(v)) if v else 0.0 for t, v in self.terms.items()},
                "policy_loss": logs.get("train/policy_gradient_loss", float("nan")),
                "value_loss": logs.get("train/value_loss", float("nan")),
                "approx_kl": logs.get("train/approx_kl", float("nan")),
                "std": float(torch.exp(self.model.policy.log_std.detach()).mean()),
                # the reopen anchor's loss over the last update
                **(
                    {"anchor_loss": self.model.policy.optimizer.mean_loss()}
                    if anchor is not None
                    else {}
                ),
                # the scheduled values this rollout ran with, read back from the envs
                **{f"sched/{k}": self.used.get(k, float("nan")) for k in sched.values(0)},
            }
            csv_out.writerow([row[c] for c in columns])
            csv_file.flush()
            for k, v in row.items():
                if k != "steps":
                    writer.add_scalar(k, v, n)
            self.terms = {t: [] for t in TERMS}
            self.eps = self.eps[-200:]
            best = state["best_lift"]
            last = state["evals"][-1]["lift_success"] if state["evals"] else -1.0
            self.bar.set_postfix(
                fps=f"{fps:.0f}",
                ret=f"{row['ep_return']:.1f}",
                lift="n/a" if last < 0 else f"{last:.2f}",
                best="n/a" if best < 0 else f"{best:.2f}",
            )
            if n - state["last_eval"] >= cfg.eval_every:
                run_evaluation(n)
            if time.time() - self.t_ckpt > 60 * cfg.checkpoint_minutes:
                save_checkpoint(ckpt_path, self.model, self.training_env, state, tensors)
                self.t_ckpt = time.time()

        def _on_training_end(self) -> None:
            self.bar.close()

    stop = {"now": False}

    def on_signal(signum, frame):  # Ctrl-C / SIGTERM: finish the step, save, exit cleanly
        stop["now"] = True

    old = signal.signal(signal.SIGINT, on_signal), signal.signal(signal.SIGTERM, on_signal)
    try:
        sc = scripted_start_config(cfg)
        if sc is not None and model.num_timesteps == 0 and state.get("scripted_start") is None:
            from grasp_learning import scripted_start

            try:
                out = scripted_start.run(
                    model,
                    venv.obs_rms,
                    env_at(0),
                    sc,
                    cfg.clip_obs,
                    log=print,
                    stop=lambda: stop["now"],
                )
            except Stopped:
                print("scripted start: stopped, not applied (it reruns on --resume)")
            else:
                data = out.pop("anchor")
                if data is not None and cfg.anchored():
                    tensors["anchor"] = data.to_tensors()
                state["scripted_start"] = out
                state["wall_s"] += out["wall_s"]  # the run's wall time includes the stage
                print(f"scripted start: {out['wall_s']:.0f} s")
        anchor = None  # the reopen anchor's data: this run's scripted start's (or checkpoint's)
        if cfg.anchored() and not stop["now"]:
            from grasp_learning.reopen_anchor import AnchoredOptimizer, ReopenAnchor

            if "anchor" not in tensors:
                raise SystemExit(
                    f"reopen_anchor: {run_dir} has no scripted-start data to anchor on (its "
                    "scripted start ran with the anchor off, or met no reopening state)"
                )
            anchor = ReopenAnchor.from_tensors(tensors["anchor"])
            model.policy.optimizer = AnchoredOptimizer(
                model.policy.optimizer,
                anchor,
                model,
                venv.obs_rms,
                cfg.clip_obs,
                cfg.anchor_batch_size,
                cfg.max_grad_norm,
            )
            print(f"reopen anchor: {len(anchor)} reopening states")
        apply_schedule()  # before SB3's first reset draws the first episodes
        remaining = cfg.total_timesteps - model.num_timesteps
        if remaining > 0 and not stop["now"]:
            monitor = Monitor()
            model.learn(
                remaining, callback=monitor, reset_num_timesteps=not resume, progress_bar=False
            )
            if cfg.final_eval and not stop["now"] and state["last_eval"] < model.num_timesteps:
                run_evaluation(model.num_timesteps)  # the final policy is a candidate too
                state["wall_s"] = time.time() - monitor.t0
    finally:
        signal.signal(signal.SIGINT, old[0])
        signal.signal(signal.SIGTERM, old[1])
        save_checkpoint(ckpt_path, model, venv, state, tensors)
        csv_file.close()
        writer.close()
        venv.close()
    print(
        f"{'stopped' if stop['now'] else 'done'} at {model.num_timesteps} steps, "
        f"{state['wall_s'] / 60:.1f} min (evaluations "
        f"{100 * state.get('eval_s', 0.0) / max(state['wall_s'], 1e-9):.0f} %); "
        f"checkpoint {ckpt_path}"
    )
    return {"model": model, "venv": venv, "state": state}


RECIPE = Path(__file__).resolve().parents[3] / "configs" / "grasp.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="grasp_train", description=__doc__.split("\n")[0])
    ap.add_argument(
        "--config",
        default=str(RECIPE) if RECIPE.exists() else None,
        help="training config (default: the recipe, configs/grasp.json)",
    )
    ap.add_argument("--run", default="runs/grasp", help="run directory (logs, checkpoints)")
    ap.add_argument("--seed", type=int, help="override the config's seed")
    ap.add_argument("--resume", action="store_true", help="continue from <run>/checkpoint.pt")
    ap.add_argument(
        "--init-actor",
        type=Path,
        metavar="MODEL_DIR",
        help="with --resume, once per run directory: replace the checkpoint's "
        "actor and observation statistics by a shipped policy's (a warm start; "
        "not part of the recipe)",
    )
    ap.add_argument("--total-timesteps", type=int, help="override total_timesteps")
    ap.add_argument("--export", help="after training, copy <run>/best to this model directory")
    args = ap.parse_args(argv)
    cfg = TrainConfig.from_file(args.config)
    if args.seed is not None:
        cfg.seed = args.seed
    if args.total_timesteps is not None:
        if args.total_timesteps <= 0:
            ap.error("--total-timesteps must be positive")
        cfg.total_timesteps = args.total_timesteps
    out = train(cfg, Path(args.run), resume=args.resume, init_actor=args.init_actor)
    if args.export:
        src = Path(args.run) / "best"
        if not src.exists():
            print(f"no evaluated policy in {src} to export", file=sys.stderr)
            return 1
        dst = Path(args.export)
        if dst.exists():
            shutil.rmtree(dst)
        shutil.copytree(src, dst)
        print(f"exported {src} -> {dst}")
    return 0 if out else 1


if __name__ == "__main__":
    sys.exit(main())
