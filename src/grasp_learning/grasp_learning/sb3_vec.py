"""The project's vector environment seen through stable-baselines3's VecEnv interface.

`GraspVecEnv` steps all environments in this process (MuJoCo on both cores);
`ParallelVecEnv` splits them over worker processes so the numpy stages use both cores too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from grasp_learning.env import GraspVecEnv
from grasp_learning.parallel_env import ParallelVecEnv


class SB3VecEnv(VecEnv):
    def __init__(self, env: GraspVecEnv | ParallelVecEnv):
        self.env = env
        super().__init__(env.n_envs, env.observation_space, env.action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        return self.env.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rew, terminated, truncated, infos = self.env.step(self._actions)
        return obs, rew.astype(np.float32), terminated | truncated, infos

    def close(self) -> None:
        close = getattr(self.env, "close", None)
        if close is not None:
            close()

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        if seed is not None:
            self.env.seed(seed)
        return [seed] * self.num_envs

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        return [getattr(self.env, method_name)(*args, **kwargs)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)
