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

:class:`GymnasiumVecEnv` is the SB3 face of any Gymnasium vector env with same-step autoreset, in
particular of the batched ``ETSCMarchVectorEnv`` (one compiled call per vector step).

Importing this module imports stable-baselines3 (and torch); ``import etsc_gym`` does not.
"""

from __future__ import annotations

from collections.abc import Callable
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from etsc_gym.envs.thread_pool import EnvThreadPool

__all__ = ["GymnasiumVecEnv", "ThreadedVecEnv"]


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


class GymnasiumVecEnv(VecEnv):
    """SB3 ``VecEnv`` over a Gymnasium vector env with same-step autoreset (e.g. the batched one).

    ``GymnasiumVecEnv(ETSCMarchVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP))`` lets
    SB3 train on :class:`etsc_gym.envs.vector.ETSCMarchVectorEnv`, whose step of all the envs
    is one compiled call. SB3's semantics from Gymnasium's same-step autoreset: a finished
    env is reset in the same step and its new episode's first observation returned, the step's
    info (``info["final_info"]`` of the vector env) carries ``"terminal_observation"`` (its
    ``final_obs``) and ``"TimeLimit.truncated"``. The per-env info dicts are unbatched from the
    vector layout (a key is in env i's dict when its mask is set). Episode returns: wrap this in
    SB3's ``VecMonitor`` (the envs are not SB3 ``Monitor``-wrapped). ``reset()`` uses the seeds
    of ``seed()`` once, as SB3's own vector envs do (env i gets seed + i when seeded by one int).

    Args:
        env: a Gymnasium vector env whose ``metadata["autoreset_mode"]`` is same-step.

    Raises:
        ValueError: another autoreset mode.
    """

    def __init__(self, env: gym.vector.VectorEnv[Any, Any, Any]) -> None:
        mode = env.metadata.get("autoreset_mode")
        if mode != gym.vector.AutoresetMode.SAME_STEP:
            raise ValueError(
                "GymnasiumVecEnv needs a vector env with autoreset_mode=AutoresetMode.SAME_STEP "
                f"('SameStep': SB3 resets a finished env in the same step), got {mode!r}"
            )
        self.env: Any = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        """Reset every env (the seeds of ``seed()`` once, then fresh ones)."""
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, infos = self.env.reset(seed=seeds)
        self.reset_infos = [_unbatched(infos, i) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Remember the actions of the next :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every env (one call of the vector env); SB3's dones and per-env infos."""
        assert self._actions is not None, "step_async() first"
        obs, rewards, terminated, truncated, infos = self.env.step(self._actions)
        dones = np.logical_or(terminated, truncated)
        finals = infos.get("final_info") if dones.any() else None
        out: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            if dones[i] and finals is not None:
                info = _unbatched(finals, i)
                info["terminal_observation"] = infos["final_obs"][i]
                self.reset_infos[i] = _unbatched(infos, i)
            else:
                info = _unbatched(infos, i)
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            out.append(info)
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        """Close the vector env."""
        self.env.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """Each selected env's attribute."""
        values = self.env.get_attr(attr_name)
        return [values[i] for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set the attribute of the selected envs (the others keep theirs)."""
        current = list(self.env.get_attr(attr_name))
        for i in self._get_indices(indices):
            current[i] = value
        self.env.set_attr(attr_name, current)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        """Each selected env's method called with the arguments."""
        values = self.env.call(method_name, *method_args, **method_kwargs)
        return [values[i] for i in self._get_indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]], indices: Any = None
    ) -> list[bool]:
        """Whether the selected envs are wrapped in `wrapper_class` (their TimeLimit only)."""
        envs = getattr(self.env, "envs", None)
        if envs is None:
            return [False for _ in self._get_indices(indices)]
        return [isinstance(envs[i], wrapper_class) for i in self._get_indices(indices)]


def _unbatched(infos: dict[str, Any], i: int) -> dict[str, Any]:
    """Env i's info dict from the vector layout (the keys whose `_key` mask is set for it)."""
    out: dict[str, Any] = {}
    for key, value in infos.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        mask = infos.get(f"_{key}")
        if mask is not None and not mask[i]:
            continue
        out[key] = _unbatched(value, i) if isinstance(value, dict) else value[i]
    return out
