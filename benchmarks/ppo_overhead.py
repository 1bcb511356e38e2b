"""Training throughput of stable-baselines3's PPO against a lean PPO on the same env, one run.

The training issue keeps SB3 unless it costs more than 15 % of training throughput against a
lean implementation. Both learners here get the same `GraspVecEnv` (one process, same config,
same seed), the same actor and critic (two hidden layers, `TrainConfig.hidden`, tanh), the same
rollout length, minibatch size, epochs, learning rate, observation and reward normalisation;
the lean one is a plain loop in this file (rollout -> GAE -> clipped-surrogate epochs). Each
runs one untimed iteration, then `--iterations` timed ones (rollout + update); the print gives
env steps per second of both, their ratio, and the load average.

    python benchmarks/ppo_overhead.py [--n-envs 16] [--n-steps 64] [--iterations 3]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from grasp_learning.env import GraspVecEnv
from grasp_learning.train import TrainConfig, make_model, make_venv


def sb3_rate(cfg: TrainConfig, iterations: int) -> float:
    venv = make_venv(cfg)
    model = make_model(cfg, venv)
    per_iter = cfg.n_envs * cfg.n_steps
    model.learn(per_iter)  # untimed: first rollout, buffers, threads
    t = time.perf_counter()
    model.learn(per_iter * iterations, reset_num_timesteps=False)
    rate = per_iter * iterations / (time.perf_counter() - t)
    venv.close()
    return rate


class RunningNorm:
    """Running mean / variance (parallel Welford), as VecNormalize keeps."""

    def __init__(self, shape: tuple[int, ...]):
        self.mean, self.var, self.count = np.zeros(shape), np.ones(shape), 1e-4

    def update(self, x: np.ndarray) -> None:
        m, v, n = x.mean(0), x.var(0), len(x)
        delta, total = m - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + v * n + delta**2 * self.count * n / total) / total
        self.count = total


def mlp(n_in: int, hidden: list[int], n_out: int) -> torch.nn.Sequential:
    layers, width = [], n_in
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.Tanh()]
        width = h
    return torch.nn.Sequential(*layers, torch.nn.Linear(width, n_out))


def lean_rate(cfg: TrainConfig, iterations: int) -> float:
    env = GraspVecEnv(cfg.n_envs, cfg.env, seed=cfg.seed)
    torch.manual_seed(cfg.seed)
    n_obs, n_act = env.observation_space.shape[0], env.action_space.shape[0]
    actor, critic = mlp(n_obs, cfg.hidden, n_act), mlp(n_obs, cfg.hidden, 1)
    log_std = torch.nn.Parameter(torch.full((n_act,), cfg.log_std_init))
    params = [*actor.parameters(), *critic.parameters(), log_std]
    opt = torch.optim.Adam(params, lr=cfg.learning_rate, eps=1e-5)
    obs_norm, ret_norm = RunningNorm((n_obs,)), RunningNorm(())
    ret = np.zeros(cfg.n_envs)
    e, t_n = cfg.n_envs, cfg.n_steps
    obs = env.reset()

    def norm(o: np.ndarray) -> torch.Tensor:
        z = (o - obs_norm.mean) / np.sqrt(obs_norm.var + 1e-8)
        return torch.as_tensor(np.clip(z, -cfg.clip_obs, cfg.clip_obs), dtype=torch.float32)

    def iteration() -> None:
        nonlocal obs, ret
        b_obs = torch.zeros((t_n, e, n_obs))
        b_act, b_logp = torch.zeros((t_n, e, n_act)), torch.zeros((t_n, e))
        b_rew, b_done, b_val = np.zeros((t_n, e)), np.zeros((t_n, e)), torch.zeros((t_n + 1, e))
        for t in range(t_n):
            obs_norm.update(obs)
            x = norm(obs)
            with torch.no_grad():
                dist = torch.distributions.Normal(actor(x), log_std.exp())
                a = dist.sample()
                b_logp[t], b_val[t] = dist.log_prob(a).sum(-1), critic(x)[:, 0]
            b_obs[t], b_act[t] = x, a
            obs, rew, term, trunc, _ = env.step(np.clip(a.numpy(), -1.0, 1.0))
            ret = ret * cfg.gamma + rew
            ret_norm.update(ret)
            b_rew[t] = np.clip(rew / np.sqrt(ret_norm.var + 1e-8), -10.0, 10.0)
            b_done[t] = term | trunc
            ret[b_done[t] > 0] = 0.0
        with torch.no_grad():
            b_val[t_n] = critic(norm(obs))[:, 0]
        adv, last = torch.zeros((t_n, e)), torch.zeros(e)
        for t in reversed(range(t_n)):
            keep = torch.as_tensor(1.0 - b_done[t], dtype=torch.float32)
            delta = torch.as_tensor(b_rew[t], dtype=torch.float32) + cfg.gamma * b_val[t + 1] * keep
            last = delta - b_val[t] + cfg.gamma * cfg.gae_lambda * keep * last
            adv[t] = last
        target = (adv + b_val[:t_n]).reshape(-1)
        f_obs, f_act = b_obs.reshape(-1, n_obs), b_act.reshape(-1, n_act)
        f_logp, f_adv = b_logp.reshape(-1), adv.reshape(-1)
        for _ in range(cfg.n_epochs):
            for idx in torch.randperm(t_n * e).split(cfg.batch_size):
                dist = torch.distributions.Normal(actor(f_obs[idx]), log_std.exp())
                ratio = (dist.log_prob(f_act[idx]).sum(-1) - f_logp[idx]).exp()
                a_n = f_adv[idx]
                a_n = (a_n - a_n.mean()) / (a_n.std() + 1e-8)
                clipped = ratio.clamp(1 - cfg.clip_range, 1 + cfg.clip_range)
                pg = -torch.min(ratio * a_n, clipped * a_n).mean()
                v_loss = ((critic(f_obs[idx])[:, 0] - target[idx]) ** 2).mean()
                loss = pg + cfg.vf_coef * v_loss - cfg.ent_coef * dist.entropy().sum(-1).mean()
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
                opt.step()

    iteration()  # untimed, as for SB3
    t = time.perf_counter()
    for _ in range(iterations):
        iteration()
    return e * t_n * iterations / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-envs", type=int, default=16)
    ap.add_argument("--n-steps", type=int, default=64, help="rollout steps per env")
    ap.add_argument("--iterations", type=int, default=3, help="timed PPO iterations each")
    ap.add_argument("--repeats", type=int, default=2, help="alternating runs of each learner")
    args = ap.parse_args()
    if min(args.n_envs, args.n_steps, args.iterations, args.repeats) < 1:
        ap.error("--n-envs, --n-steps, --iterations and --repeats must be >= 1")
    cfg = TrainConfig(
        n_envs=args.n_envs,
        n_steps=args.n_steps,
        n_workers=1,
        batch_size=min(512, args.n_envs * args.n_steps),
    )
    torch.set_num_threads(cfg.torch_threads)
    print(
        f"load average {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs) before; {args.n_envs} "
        f"envs x {args.n_steps} steps, {cfg.n_epochs} epochs of {cfg.batch_size}",
        flush=True,
    )
    sb3, lean = [], []
    for _ in range(args.repeats):
        sb3.append(sb3_rate(cfg, args.iterations))
        lean.append(lean_rate(cfg, args.iterations))
        print(f"  SB3 {sb3[-1]:.0f} env steps/s, lean {lean[-1]:.0f}", flush=True)
    s, le = float(np.mean(sb3)), float(np.mean(lean))
    print(f"SB3 PPO  {s:7.0f} env steps/s (rollout + update)")
    print(f"lean PPO {le:7.0f} env steps/s")
    print(f"SB3 / lean {s / le:.3f}: SB3 costs {max(0.0, 1 - s / le) * 100:.1f} % of throughput")
    print(f"load average {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
