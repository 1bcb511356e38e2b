"""GraspVecEnv split over worker processes, so that perception and reward use every core.

Inside one process MuJoCo already steps and ray-casts on both cores, but the numpy stages
(segmentation, downsampling, d/V, reward) run on one. With `n_workers` processes each holding
n_envs / n_workers environments (seeded by their global env index, so the episodes are the
same as in one `GraspVecEnv(n_envs)`), the whole step runs in parallel.
"""

from __future__ import annotations

import multiprocessing as mp
from multiprocessing.connection import Connection

import gymnasium as gym
import numpy as np

from grasp_learning.config import EnvConfig
from grasp_learning.env import GraspVecEnv
from grasp_msgs_py import actions, obs_layout


def _worker(conn: Connection, n: int, cfg: EnvConfig, seed: int, offset: int) -> None:
    env = GraspVecEnv(n, cfg, seed=seed, env_index_offset=offset)
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "step":
                conn.send(env.step(arg))
            elif cmd == "reset":
                conn.send(env.reset())
            elif cmd == "close":
                break
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        conn.close()


class ParallelVecEnv:
    """Same interface as GraspVecEnv's reset/step (batched arrays, auto-reset)."""

    render_mode: str | None = None  # headless

    def __init__(self, n_envs: int, config: EnvConfig, seed: int = 0, n_workers: int = 2):
        if n_envs % n_workers:
            raise ValueError(f"n_envs {n_envs} must be a multiple of n_workers {n_workers}")
        self.n_envs = n_envs
        self.cfg = config
        self._seed = seed
        per = n_envs // n_workers
        threads = max(1, config.nthread // n_workers)
        worker_cfg = EnvConfig.from_dict({**config.to_dict(), "nthread": threads})
        ctx = mp.get_context("spawn")  # a clean interpreter: no inherited threads or MuJoCo state
        self.conns, self.procs = [], []
        for w in range(n_workers):
            parent, child = ctx.Pipe()
            p = ctx.Process(
                target=_worker, args=(child, per, worker_cfg, seed, w * per), daemon=True
            )
            p.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(p)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_layout.SIZE,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (actions.ACTION_SIZE,), np.float32)
        self._split = np.cumsum([per] * n_workers)[:-1]

    def seed(self, seed: int) -> None:
        """The workers are seeded at construction; re-seeding to another seed is refused."""
        if seed != self._seed:
            raise ValueError(f"ParallelVecEnv was built with seed {self._seed}, not {seed}")

    def reset(self) -> np.ndarray:
        for c in self.conns:
            c.send(("reset", None))
        return np.concatenate([c.recv() for c in self.conns])

    def step(self, action: np.ndarray):
        for c, a in zip(self.conns, np.split(np.asarray(action), self._split), strict=True):
            c.send(("step", a))
        parts = [c.recv() for c in self.conns]
        obs = np.concatenate([p[0] for p in parts])
        rew = np.concatenate([p[1] for p in parts])
        term = np.concatenate([p[2] for p in parts])
        trunc = np.concatenate([p[3] for p in parts])
        infos = [i for p in parts for i in p[4]]
        return obs, rew, term, trunc, infos

    def close(self) -> None:
        for c in self.conns:
            try:
                c.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for p in self.procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
