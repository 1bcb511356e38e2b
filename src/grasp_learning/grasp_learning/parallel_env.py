"""GraspVecEnv split over worker processes, so that perception and reward use every core.

Inside one process MuJoCo already steps and ray-casts on both cores, but the numpy stages
(segmentation, downsampling, d/V, reward) run on one. With `n_workers` processes each holding
n_envs / n_workers environments (seeded by their global env index, so the episodes are the
same as in one `GraspVecEnv(n_envs)`), the whole step runs in parallel.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
from multiprocessing.connection import Connection

import gymnasium as gym
import numpy as np

from grasp_learning import privileged
from grasp_learning.config import EnvConfig
from grasp_learning.env import GraspVecEnv
from grasp_msgs_py import actions


def _worker(conn: Connection, n: int, cfg: EnvConfig, seed: int, offset: int) -> None:
    # A terminal's Ctrl-C (or a group-wide SIGTERM) reaches every process of the group: the
    # trainer handles it and closes the workers itself, so that a checkpoint can still be saved.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    env = GraspVecEnv(n, cfg, seed=seed, env_index_offset=offset)
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "step":
                conn.send(env.step(arg))
            elif cmd == "reset":
                conn.send(env.reset())
            elif cmd == "set_env_values":
                env.set_env_values(arg)
                conn.send(None)
            elif cmd == "get_env_values":
                conn.send(env.get_env_values(arg)[0])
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
        size = privileged.observation_size(config.privileged_state)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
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

    def set_env_values(self, values: dict[str, float]) -> None:
        """Scheduled config values (`grasp_learning.schedule`) in every worker."""
        for c in self.conns:
            c.send(("set_env_values", values))
        for c in self.conns:
            c.recv()

    def get_env_values(self, keys: list[str]) -> list[dict[str, float]]:
        """Each worker's current values of `keys` (one dict per worker)."""
        for c in self.conns:
            c.send(("get_env_values", keys))
        return [c.recv() for c in self.conns]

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
