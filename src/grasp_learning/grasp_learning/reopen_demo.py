"""Demonstration-augmented fine-tuning of the actor: back off before reopening.

Why: from a close-fingers start (paper Fig. 4) the PPO policies open their fingers at once while
driving forward, so the finger backs fling the object away, and only 45 % of those trials end in a
secured grasp that lifts. Three PPO fine-tunes aimed at it did not raise that (more close-fingers
starts, a heavier r5, the `held_still` term; README runs table). Backing the wrist away from the
object for a few steps first, then letting the very same policy act, recovers far more
(`python scripts/backoff_probe.py`). PPO does not find that by its Gaussian exploration, so this
module teaches it to the network by DAgger (Ross et al., 2011) with a composite expert:

- expert = `BackoffExpert`: in a close-fingers episode's first `backoff_steps` control steps the
  wrist moves straight back along the palm normal at full speed, fingers 1 and 2 stay curled and
  finger 3 goes to the top of its action range; after that, and in every other episode, the
  expert is the original policy itself (its deterministic mean);
- with `open_still`, after the back-off the expert keeps the wrist still and opens every finger
  until the hand has reopened (the trial runner's reopening phase): the rate-limited fingers
  take about 0.7 s to open from a close-fingers start, and a wrist that drives forward
  meanwhile touches the object with the finger backs, which the gate's clean reopen counts;
- with `still_while_held`, the expert also keeps the wrist still while it holds: wherever the
  secured-grasp contacts (`grasp_state.secured_contacts`) have held `still_after` control steps,
  its wrist command is zero (fingers as the policy's). The gate counts a lift as a recovery only
  after a secured grasp, under 1 cm/s relative to the hand for 0.3 s, and the policies keep
  moving the wrist while they hold: zeroing it there turned 90 of the shipped policy's 140
  unseen close-fingers recoveries into 122 (`python scripts/hold_probe.py`);
- states come from the learner's own rollouts in the training environment (round 0 executes the
  expert, later rounds the current learner), labelled by the expert; the actor is fitted by
  weighted least squares on its unclipped mean, the demonstrated steps weighted to a fixed share
  of the loss, the rest anchoring the network to the original policy's behaviour.

The result is one network, as before: no scripted layer runs at deployment. In a training run
the stage is part of the recipe (`TrainConfig.demo_at`: at that env step `grasp_train` runs it
on the run's own actor and goes on with PPO); on an exported policy it runs by hand:

    python -m grasp_learning.reopen_demo --model models/ppo_grasp \\
        --config configs/grasp.json --out runs/reopen_demo/model
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from grasp_msgs_py import actions, obs_layout
from grasp_msgs_py.services import CLOSE_FINGERS, NORMAL
from grasp_sim_node.grasp_state import secured_contacts


@dataclass
class DemoConfig:
    backoff_steps: int = 4
    """control steps (0.16 s) the expert backs the wrist off at a close-fingers start"""
    n_envs: int = 16
    """environments per collection round"""
    steps_per_round: int = 400
    """control steps per environment per round (an episode is 275 with the lift phase)"""
    rounds: int = 3
    """collection rounds: 0 runs the expert, later ones the learner (DAgger)"""
    p_close_fingers: float = 0.5
    """close-fingers starts while collecting (the rest as the experiment file says)"""
    p_carried: float = 0.0
    """carried (moving) objects among the other starts while collecting"""
    p_push: float = 0.0
    """share of the other episodes pushed as the trial runner's reactive task pushes (1.25 m/s,
    random horizontal direction, once the hand is within 2 cm), so that the states after a
    push are labelled by the original policy too"""
    epochs: int = 30
    """passes over the aggregated data after each round"""
    batch_size: int = 256
    """minibatch of the least-squares fit"""
    learning_rate: float = 1e-4
    """Adam learning rate"""
    demo_share: float = 0.3
    """share of the loss carried by the demonstrated (backing-off) steps"""
    seed: int = 1
    """seed of the environments and of the minibatch order"""
    still_while_held: bool = False
    """the expert's wrist command is zero while the secured-grasp contacts hold"""
    still_after: int = 2
    """control steps those contacts must have held before the wrist stops"""
    open_still: bool = False
    """after the back-off, the expert keeps the wrist still and opens every finger until the
    hand has reopened (the env's reopening phase: every proximal joint below 0.5 rad); these
    steps count as demonstrated"""

    def validate(self) -> None:
        for name in ("still_while_held", "open_still"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, not {getattr(self, name)!r}")
        for name in (
            "backoff_steps",
            "n_envs",
            "steps_per_round",
            "rounds",
            "epochs",
            "still_after",
        ):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be a positive integer, not {v!r}")
        if not 0.0 < self.demo_share < 1.0:
            raise ValueError(f"demo_share must lie in (0, 1), not {self.demo_share!r}")
        for name in ("p_close_fingers", "p_carried", "p_push"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], not {getattr(self, name)!r}")
        if not self.learning_rate > 0 or self.batch_size < 1:
            raise ValueError("learning_rate must be positive and batch_size >= 1")


def backoff_action(n: int) -> np.ndarray:
    """The expert's normalised action while backing off (n, 7): straight back along the palm
    normal at full speed, no turn, spread 0, fingers 1 and 2 fully curled, finger 3 at the top
    of its action range (it cannot stay further closed: `ActionScale.f3_max`)."""
    a = np.zeros((n, actions.ACTION_SIZE))
    a[:, 0] = -1.0  # vx (palm frame, along the palm normal): away from the object
    a[:, 4:7] = 1.0
    return a


def open_still_action(n: int) -> np.ndarray:
    """The expert's normalised action while the hand reopens after backing off (n, 7): the
    wrist still, spread 0, every finger's target open."""
    return np.zeros((n, actions.ACTION_SIZE))


class BackoffExpert:
    """A policy (trial-runner interface) that backs off for `steps` control steps from the start
    of every close-fingers trial, then acts as `inner`; with `open_still`, between the two it
    holds the wrist still and opens the fingers until the hand has reopened (every proximal
    joint below `episode.REOPENED_ANGLE`, read from the observation's filtered angles). For
    probes: `scripts/backoff_probe.py`."""

    def __init__(self, inner, steps: int, close_fingers: bool = True, open_still: bool = False):
        self.inner, self.steps = inner, steps
        self.active, self.open_still = close_fingers, open_still
        self.k = 0
        self.opened: np.ndarray | None = None

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        self.inner.reset(env_ids)
        self.k = 0
        self.opened = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        from grasp_sim_node.episode import PROX, reopened

        a = np.asarray(self.inner(obs), dtype=float)
        if self.opened is None:
            self.opened = np.zeros(len(a), bool)
        if self.active and self.k < self.steps:
            a = backoff_action(len(a))
        elif self.active and self.open_still:
            self.opened |= reopened(np.asarray(obs)[:, obs_layout.SLICES["q"]][:, PROX])
            a[~self.opened] = open_still_action(int((~self.opened).sum()))
        self.k += 1
        return a


def _mean(actor: torch.nn.Module, policy, obs: np.ndarray) -> np.ndarray:
    """The actor's unclipped mean for raw observations (normalised as `policy` does)."""
    with torch.no_grad():
        x = torch.as_tensor(policy.normalize(obs.astype(np.float64)), dtype=torch.float32)
        return actor(x).numpy().astype(np.float64)


class Stopped(Exception):
    """A stop was asked for (Ctrl-C in a training run): the stage is abandoned, nothing saved."""


def _check(stop) -> None:
    if stop is not None and stop():
        raise Stopped


def collect(
    env,
    policy,
    learner,
    dc: DemoConfig,
    use_expert: bool,
    rng: np.random.Generator | None = None,
    stop=None,
):
    """One round: (obs, expert label, demonstrated?, held still?) for every interaction step of
    `env`'s rollouts, executing the expert (`use_expert`) or the learner (clipped, as
    deployed). Demonstrated = the back-off; held still = a label whose wrist the expert stops."""
    from grasp_learning import trial

    rng = rng or np.random.default_rng(dc.seed)
    xs, ys, demo, still = [], [], [], []
    obs = env.reset()
    armed = np.zeros(env.n_envs, bool)  # a push is still due in this episode
    held = np.zeros(env.n_envs, int)  # control steps the secured-grasp contacts have held
    for _ in range(dc.steps_per_round):
        _check(stop)
        steps = env.steps.copy()
        kinds = np.array([s.kind for s in env.starts])
        fresh = steps == 0
        held[fresh] = 0
        armed[fresh] = (kinds[fresh] == NORMAL) & (rng.random(int(fresh.sum())) < dc.p_push)
        acting = steps < env.cfg.max_steps  # the frozen lift phase ignores actions
        backing = (kinds == CLOSE_FINGERS) & (steps < dc.backoff_steps)
        opening = dc.open_still & (kinds == CLOSE_FINGERS) & ~backing & env.reopening
        is_demo = backing | opening
        is_still = dc.still_while_held & ~is_demo & (held >= dc.still_after)
        label = _mean(policy.actor, policy, obs)
        label[backing] = backoff_action(int(backing.sum()))
        label[opening] = open_still_action(int(opening.sum()))
        label[is_still, :3] = 0.0  # vx, vy, wyaw
        xs.append(obs[acting])
        ys.append(label[acting])
        demo.append(is_demo[acting])
        still.append(is_still[acting])
        act = label if use_expert else _mean(learner, policy, obs)
        obs, *_ = env.step(np.clip(act, -1.0, 1.0))
        held = np.where(secured_contacts(env.last_contacts.inner_parts), held + 1, 0)
        if armed.any():
            interacting = (env.steps > 0) & (env.steps < env.cfg.max_steps)
            armed[trial.reactive_push(env, armed & interacting, [rng] * env.n_envs)] = False
    return tuple(np.concatenate(z) for z in (xs, ys, demo, still))


def demo_weights(demo: np.ndarray, share: float) -> np.ndarray:
    """Per-sample weights (mean 1) that give the demonstrated steps `share` of the loss."""
    n_demo = max(int(demo.sum()), 1)
    n_rest = max(len(demo) - n_demo, 1)
    return np.where(demo, share / n_demo, (1.0 - share) / n_rest) * len(demo)


def fit(
    learner,
    z: np.ndarray,
    y: np.ndarray,
    w: np.ndarray,
    *,
    epochs: int,
    batch_size: int,
    learning_rate: float,
    rng: np.random.Generator,
    stop=None,
) -> float:
    """Weighted least squares of the learner's mean on the labels y for the normalised
    observations z (per-sample weights w); returns the last epoch's loss."""
    xt = torch.as_tensor(z, dtype=torch.float32)
    yt = torch.as_tensor(y, dtype=torch.float32)
    wt = torch.as_tensor(w, dtype=torch.float32)
    opt = torch.optim.Adam(learner.parameters(), lr=learning_rate)
    learner.train()
    loss_sum = 0.0
    for _ in range(epochs):
        _check(stop)
        order = rng.permutation(len(z))
        loss_sum, count = 0.0, 0
        for i in range(0, len(order), batch_size):
            b = torch.as_tensor(order[i : i + batch_size])
            err = ((learner(xt[b]) - yt[b]) ** 2).sum(1)
            loss = (wt[b] * err).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum += loss.item() * len(b)
            count += len(b)
        loss_sum /= count
    learner.eval()
    return loss_sum


def save(learner, policy, model_dir: Path, out: Path, card_extra: dict) -> Path:
    """The learner in the shipped format: its layers, the original observation statistics and
    the original card with `card_extra` merged in."""
    from safetensors.torch import load_file, save_file

    from grasp_policy_node.policy import CARD, WEIGHTS, LearnedPolicy

    src = load_file(str(model_dir / WEIGHTS))
    tensors = {
        f"actor.{k}": v.detach().float().contiguous() for k, v in learner.state_dict().items()
    }
    tensors["obs_rms.mean"] = src["obs_rms.mean"]
    tensors["obs_rms.var"] = src["obs_rms.var"]
    out.mkdir(parents=True, exist_ok=True)
    save_file(tensors, str(out / WEIGHTS))
    card = json.loads((model_dir / CARD).read_text())
    card.pop("evaluations", None)  # they were the original policy's
    card.pop("training_eval", None)
    card.update(card_extra)
    (out / CARD).write_text(json.dumps(card, indent=2, sort_keys=True, default=float) + "\n")
    LearnedPolicy(out)
    return out


def run(model_dir: Path, env_cfg, out: Path, dc: DemoConfig, log=print, stop=None) -> dict:
    """DAgger from the policy in model_dir, written to out; `stop()` true at a check (each
    collection step and fitting epoch) raises `Stopped`."""
    from grasp_learning.env import GraspVecEnv
    from grasp_learning.export import git_commit
    from grasp_policy_node.policy import LearnedPolicy

    t0 = time.time()
    policy = LearnedPolicy(model_dir)
    learner = copy.deepcopy(policy.actor)
    cfg = copy.deepcopy(env_cfg)
    cfg.p_close_fingers = dc.p_close_fingers
    cfg.p_carried = dc.p_carried
    cfg.privileged_state = False  # the actor's state S alone
    env = GraspVecEnv(dc.n_envs, cfg, seed=dc.seed)
    rng = np.random.default_rng(dc.seed)
    data: list[tuple] = []
    history = []
    for r in range(dc.rounds):
        x, y, demo, still = collect(
            env, policy, learner, dc, use_expert=(r == 0), rng=rng, stop=stop
        )
        data.append((x, y, demo, still))
        xa, ya, da, sa = (np.concatenate(p) for p in zip(*data, strict=True))
        loss = fit(
            learner,
            policy.normalize(xa.astype(np.float64)),
            ya,
            demo_weights(da, dc.demo_share),
            epochs=dc.epochs,
            batch_size=dc.batch_size,
            learning_rate=dc.learning_rate,
            rng=rng,
            stop=stop,
        )
        # how far the learner is from its labels on the demonstrated steps (normalised units)
        gap = (
            float(np.abs(_mean(learner, policy, xa[da]).clip(-1, 1) - ya[da]).mean())
            if da.any()
            else float("nan")
        )
        history.append(
            {
                "round": r,
                "samples": int(len(xa)),
                "demo_samples": int(da.sum()),
                "still_samples": int(sa.sum()),
                "loss": loss,
                "demo_abs_error": gap,
            }
        )
        log(
            f"round {r}: {len(xa)} samples ({int(da.sum())} demonstrated), loss {loss:.4f}, "
            f"mean |error| on demonstrated steps {gap:.3f}, {int(sa.sum())} labels held still"
        )
    extra = {
        "demo_finetune": {
            "from": str(model_dir),
            "config": asdict(dc),
            "rounds": history,
            "wall_s": time.time() - t0,
            "git_commit": git_commit(),
            "method": "DAgger with a back-off-then-original-policy expert"
            + (", the wrist still while the hand reopens" if dc.open_still else "")
            + (", the wrist still while held" if dc.still_while_held else "")
            + " (grasp_learning.reopen_demo)",
        }
    }
    save(learner, policy, model_dir, out, extra)
    return extra["demo_finetune"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m grasp_learning.reopen_demo", description=__doc__.split("\n")[0]
    )
    ap.add_argument(
        "--model",
        type=Path,
        default=Path("models/ppo_grasp"),
        help="the policy to start from (and the expert after the back-off)",
    )
    ap.add_argument(
        "--config",
        help="experiment JSON whose env section to collect in (default: the model card's)",
    )
    ap.add_argument("--out", type=Path, required=True, help="model directory to write")
    for f in DemoConfig.__dataclass_fields__.values():
        flag = "--" + f.name.replace("_", "-")
        if isinstance(f.default, bool):
            ap.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default)
        else:
            ap.add_argument(flag, type=type(f.default), default=f.default)
    args = ap.parse_args(argv)
    from grasp_learning.evaluate import load_env_config
    from grasp_learning.train import TrainConfig
    from grasp_policy_node.policy import PolicyLoadError, read_card

    try:
        card = read_card(args.model)
    except PolicyLoadError as e:
        ap.error(f"--model {args.model}: {e}")
    env_cfg = TrainConfig.from_file(args.config).env if args.config else load_env_config(None, card)
    dc = DemoConfig(**{k: getattr(args, k) for k in DemoConfig.__dataclass_fields__})
    try:
        dc.validate()
    except ValueError as e:
        ap.error(str(e))
    out = run(args.model, env_cfg, args.out, dc)
    print(f"wrote {args.out} ({out['wall_s'] / 60:.1f} min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
