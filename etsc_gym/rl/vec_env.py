"""``ThreadedVecEnv``: stable-baselines3's ``VecEnv`` with the envs stepped by threads.

The SB3 face of the threaded vector env (:mod:`etsc_gym.envs.vector`): the same persistent
thread pool (:class:`etsc_gym.envs.thread_pool.EnvThreadPool`) steps the envs, each env's step
and, when its episode ends, its reset run in that env's thread. The semantics are SB3's own,
those of ``DummyVecEnv`` (whose bookkeeping it reuses): SB3 resets a finished env in the same
step, the returned observation is the new episode's first, ``info["terminal_observation"]``
holds the last one and ``info["TimeLimit.truncated"]`` says whether the end was a truncation;
``reset()`` returns the observations only and uses the seeds of ``seed()`` once. So the
results are bitwise those of ``DummyVecEnv`` over the same envs. It takes env factories like
``DummyVecEnv`` and ``SubprocVecEnv``: wrap each env in SB3's ``Monitor`` there to log episode
returns (``info["episode"]``), as :func:`etsc_gym.rl.train.make_vec_env` does.

(Gymnasium's next-step autoreset is not involved: the adapter drives the envs itself rather
than converting a Gymnasium vector env's batched infos back into SB3's per-env dicts.)

Importing this module imports stable-baselines3 (and torch); ``import etsc_gym`` does not.
"""

from __future__ import annotations

from collections.abc import Callable
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from etsc_gym.envs.thread_pool import EnvThreadPool

__all__ = ["ThreadedVecEnv"]


class ThreadedVecEnv(DummyVecEnv):
    """SB3 ``VecEnv`` over `env_fns`' envs, stepped concurrently by `num_threads` threads.

    Args:
        env_fns: functions that each make a new env (as for ``DummyVecEnv``).
        num_threads: threads, an int >= 1 (at most len(env_fns) are used); None:
            min(len(env_fns), os.cpu_count()).

    Raises:
        ValueError: no env_fns, or a bad num_threads (naming it).
    """

    def __init__(
        self, env_fns: list[Callable[[], gym.Env[Any, Any]]], num_threads: int | None = None
    ) -> None:
        if len(env_fns) < 1:
            raise ValueError("ThreadedVecEnv: env_fns must hold at least one env factory")
        self._pool = EnvThreadPool(len(env_fns), num_threads, type(self).__name__)
        super().__init__(env_fns)
        self.num_threads: int = self._pool.num_threads

    def step_wait(self) -> VecEnvStepReturn:
        """Step every env concurrently (resetting the finished ones), as ``DummyVecEnv``."""
        for i, obs in enumerate(self._pool.map(self._step_env)):
            self._save_obs(i, obs)
        return (
            self._obs_from_buf(),
            np.copy(self.buf_rews),
            np.copy(self.buf_dones),
            deepcopy(self.buf_infos),
        )

    def _step_env(self, i: int) -> Any:
        """DummyVecEnv's step of env i (its own slots of the buffers only)."""
        obs, reward, terminated, truncated, info = self.envs[i].step(self.actions[i])
        self.buf_rews[i] = reward
        self.buf_infos[i] = info
        self.buf_dones[i] = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        if self.buf_dones[i]:
            info["terminal_observation"] = obs
            obs, self.reset_infos[i] = self.envs[i].reset()
        return obs

    def reset(self) -> VecEnvObs:
        """Reset every env concurrently with the seeds and options set before (used once)."""

        def reset_env(i: int) -> Any:
            options = {"options": self._options[i]} if self._options[i] else {}
            obs, self.reset_infos[i] = self.envs[i].reset(seed=self._seeds[i], **options)
            return obs

        for i, obs in enumerate(self._pool.map(reset_env)):
            self._save_obs(i, obs)
        self._reset_seeds()
        self._reset_options()
        return self._obs_from_buf()

    def close(self) -> None:
        """Close the envs and stop the threads."""
        super().close()
        self._pool.shutdown()
