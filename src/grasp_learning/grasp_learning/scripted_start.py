"""The scripted start: before PPO's first rollout, the actor is cloned from the paper's scripted
baseline, so that every seed begins from a policy that already reaches and closes.

Why: from random weights the recipe's first grasps come at very different steps from seed to
seed (its selection lift first reached 90 % at 0.5M, 2.5M and 3.5M steps for seeds 1-3,
docs/training.md), and the seeds that start late end with fewer gate lines. The scripted
baseline (`grasp_policy_node.scripted.ScriptedPolicy`: approach the object's centroid, stop and
close by torque once the hand is within the searched threshold, with `restart` back off and
approach again after a failure, with `reopen_first` also at a key-state start, whose fingers
are curled: opening them while driving at the object swings their backs into it) is built from
the code alone, the kind of expert issue 21 allows.

DAgger (Ross et al., 2011): round 0 executes the expert, later rounds the learner (its mean,
clipped, as deployed); every interaction step is labelled by the expert, which follows the
executed trajectory (its phase state is reset at each episode start). Before each fit the
observation statistics are set from all states collected so far, and the actor is fitted by
least squares on its unclipped mean under those statistics: the training run's VecNormalize
starts from them, so the fitted actor sees the inputs PPO gives it. The log std, the critic and
the optimiser stay as they are.
"""

from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from grasp_learning.reopen_demo import _check, fit

EPSILON = 1e-8  # VecNormalize's


@dataclass
class ScriptedStartConfig:
    n_envs: int = 64
    """environments per collection round"""
    steps_per_round: int = 300
    """control steps per environment per round (an episode is 275 with the lift phase)"""
    rounds: int = 4
    """collection rounds: 0 runs the expert, later ones the learner (DAgger)"""
    epochs: int = 20
    """passes over the aggregated data after each round"""
    batch_size: int = 512
    """minibatch of the least-squares fit"""
    learning_rate: float = 1e-3
    """Adam learning rate of the fit"""
    restart: bool = True
    """the expert is the baseline with restart (back off and approach again after a failure)"""
    reopen_first: bool = True
    """with restart: at a start with curled fingers the expert reopens and backs off first"""
    seed: int = 1
    """seed of the collection environments and of the minibatch order"""

    def validate(self) -> None:
        for name in ("restart", "reopen_first"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, not {getattr(self, name)!r}")
        for name in ("n_envs", "steps_per_round", "rounds", "epochs", "batch_size"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be a positive integer, not {v!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be positive, not {self.learning_rate!r}")


def actor_mean(model) -> torch.nn.Sequential:
    """The SB3 policy's mean network on S as one module sharing the model's layers (fitting it
    changes the model): the actor's hidden layers, then its action layer."""
    pol = model.policy
    return torch.nn.Sequential(*pol.mlp_extractor.policy_net, pol.action_net)


def expert_policy(sc: ScriptedStartConfig, n_envs: int, scale):
    """The stage's expert: the scripted baseline as a policy of S, as `sc` sets it up."""
    from grasp_policy_node.baseline import BaselineParams
    from grasp_policy_node.scripted import ScriptedPolicy

    params = BaselineParams(restart=sc.restart, reopen_first=sc.reopen_first)
    return ScriptedPolicy(n_envs, params, scale=scale)


def normalise(x: np.ndarray, mean: np.ndarray, var: np.ndarray, clip_obs: float) -> np.ndarray:
    """VecNormalize's observation transform."""
    return np.clip((x - mean) / np.sqrt(var + EPSILON), -clip_obs, clip_obs)


def collect(
    env, expert, learner, stats, clip_obs: float, sc: ScriptedStartConfig, use_expert, stop=None
):
    """One round: (observations, expert labels, reopening?) of every interaction step of
    `env`'s rollouts, executing the expert (`use_expert`) or the learner under the statistics
    `stats` (mean, var); reopening: the hand reopens after a failure (`env.reopening`, the
    reopen anchor's states); `stop()` is checked at every step."""
    xs, ys, rs = [], [], []
    obs = env.reset()
    for _ in range(sc.steps_per_round):
        _check(stop)
        fresh = np.flatnonzero(env.steps == 0)
        if len(fresh):
            expert.reset(fresh)
        acting = env.steps < env.cfg.max_steps  # the frozen lift phase ignores actions
        label = np.asarray(expert(obs), dtype=np.float64)
        xs.append(obs[acting])
        ys.append(label[acting])
        rs.append(env.reopening[acting])
        if use_expert:
            act = label
        else:
            with torch.no_grad():
                z = torch.as_tensor(normalise(obs, *stats, clip_obs), dtype=torch.float32)
                act = learner(z).numpy().astype(np.float64)
        obs, *_ = env.step(np.clip(act, -1.0, 1.0))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(rs)


def run(model, obs_rms, env_cfg, sc: ScriptedStartConfig, clip_obs: float, log=print, stop=None):
    """The scripted start on an SB3 model, in place: its actor fitted and the first
    `obs_layout.SIZE` entries of `obs_rms` (a RunningMeanStd: mean, var, count) set from the
    collected states. Returns the stage's summary, with the collected reopening states and
    their labels under "anchor" (a `reopen_anchor.ReopenAnchor`, None if there is none: not for
    the run's JSON state); a `stop()` at a check raises `reopen_demo.Stopped` with the model
    unchanged."""
    from grasp_learning.env import GraspVecEnv
    from grasp_learning.reopen_anchor import ReopenAnchor
    from grasp_msgs_py import obs_layout

    sc.validate()
    t0 = time.time()
    cfg = copy.deepcopy(env_cfg)
    cfg.privileged_state = False  # the actor's state S alone
    env = GraspVecEnv(sc.n_envs, cfg, seed=sc.seed)
    expert = expert_policy(sc, sc.n_envs, cfg.action)
    actor = actor_mean(model)
    learner = copy.deepcopy(actor)  # fitted apart, copied in at the end (a stop leaves the model)
    rng = np.random.default_rng(sc.seed)
    xs, ys, rs, history = [], [], [], []
    stats = (np.zeros(obs_layout.SIZE), np.ones(obs_layout.SIZE))
    for r in range(sc.rounds):
        x, y, reo = collect(env, expert, learner, stats, clip_obs, sc, r == 0, stop=stop)
        xs.append(x)
        ys.append(y)
        rs.append(reo)
        xa, ya = np.concatenate(xs), np.concatenate(ys)
        stats = (xa.mean(0), xa.var(0))
        za = normalise(xa, *stats, clip_obs)
        loss = fit(
            learner,
            za,
            ya,
            np.ones(len(xa)),
            epochs=sc.epochs,
            batch_size=sc.batch_size,
            learning_rate=sc.learning_rate,
            rng=rng,
            stop=stop,
        )
        with torch.no_grad():
            pred = learner(torch.as_tensor(za, dtype=torch.float32)).numpy()
        gap = float(np.abs(pred.clip(-1, 1) - ya).mean())
        history.append({"round": r, "samples": int(len(xa)), "loss": loss, "abs_error": gap})
        log(f"scripted start, round {r}: {len(xa)} samples, loss {loss:.4f}, |error| {gap:.3f}")
    with torch.no_grad():
        for dst, src in zip(actor.parameters(), learner.parameters(), strict=True):
            dst.copy_(src)
    n = obs_layout.SIZE
    obs_rms.mean[:n], obs_rms.var[:n] = stats
    obs_rms.count = float(len(xa))
    reo = np.concatenate(rs)
    return {
        "anchor": ReopenAnchor(xa[reo], ya[reo]) if reo.any() else None,
        "config": asdict(sc),
        "rounds": history,
        "wall_s": time.time() - t0,
        "method": "DAgger onto the scripted baseline"
        + (" with restart" if sc.restart else "")
        + (", reopening first at curled-finger starts" if sc.restart and sc.reopen_first else "")
        + " (grasp_learning.scripted_start)",
    }
