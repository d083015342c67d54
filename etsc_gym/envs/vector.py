"""``ETSCMarchVectorEnv``: N ``ETSCMarchEnv`` stepped concurrently by threads in one process.

The registered ids' ``vector_entry_point``: ``gymnasium.make_vec("ETSCMarch-v0", num_envs=N)``
(or ``vectorization_mode="vector_entry_point"``) returns it. See :class:`ETSCMarchVectorEnv`.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from numbers import Integral
from typing import Any

import gymnasium
import numpy as np
from gymnasium.core import RenderFrame
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array, iterate
from gymnasium.wrappers import TimeLimit

from etsc_gym.envs.batched import BatchedSteps, batch_support
from etsc_gym.envs.march.env import ETSCMarchEnv
from etsc_gym.envs.march.spaces import number_array
from etsc_gym.envs.thread_pool import EnvThreadPool, check_count

__all__ = ["ENV_ARGUMENTS", "ETSCMarchVectorEnv"]

#: The keyword arguments of :class:`ETSCMarchEnv` (what the vector env passes to each env).
ENV_ARGUMENTS: tuple[str, ...] = tuple(
    name for name in inspect.signature(ETSCMarchEnv.__init__).parameters if name != "self"
)
_VECTOR_ARGUMENTS = ("num_envs", "num_threads", "autoreset_mode", "max_episode_steps", "batched")

_Step = tuple[np.ndarray, float, bool, bool, dict[str, Any], dict[str, Any] | None]


class ETSCMarchVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """`num_envs` independent `ETSCMarchEnv`s stepped concurrently by a persistent thread pool.

    Each env has its own MuJoCo model and data, controllers and generator; while one is inside
    the compiled tick (which releases the GIL) the others run, so with the native backend the
    envs step in parallel on the cores without processes. With the Python backend the threads
    only take turns (the pinocchio calls hold the GIL): use it for checks, not for speed.

    The results are bitwise those of `num_envs` separate envs (and of
    `gymnasium.vector.SyncVectorEnv` over them) given the same seeds and actions: the same
    observations, rewards, terminations, truncations and infos, in Gymnasium's vector layout
    (per info key an array of shape (num_envs,), or a dict of them, and the `_key` mask).

    - **Autoreset**: Gymnasium's `autoreset_mode` ("next_step", the default as for
      `SyncVectorEnv`: the step after an episode ends resets that env, with reward 0, no
      termination and the reset's info; "same_step": it resets in the same step, the final
      observation and info in `info["final_obs"]` and `info["final_info"]`; "disabled": the
      caller resets with `reset(options={"reset_mask": mask})`). In `metadata["autoreset_mode"]`.
    - **Seeding**: `reset(seed=s)` seeds env i with s + i; a list gives one seed per env.
    - **Threads**: `num_threads` (default min(num_envs, os.cpu_count())) threads, each
      stepping a contiguous chunk of the envs; the calling thread runs the last chunk.
    - **Rendering**: `render()` returns each env's frame (render_mode="rgb_array"); the
      "human" viewer is not supported (it would be driven from the worker threads).
    - **One compiled call per step** (`batched`): when every env's configuration allows it
      (`etsc_gym.envs.batched.batch_support`: the native backend, no observation noise, delays
      or history, the default CoM reward), a step of all the envs is one call of
      `etsc_gym._native.BatchStepper`, the GIL released once and the envs stepped on its C++
      threads, bitwise the envs' own steps; otherwise each env steps on a Python thread.
      `batched` (bool) says which, `batch_reason` why not ("" when batched).

    Args:
        num_envs: number of envs, an int >= 1.
        num_threads: threads, an int >= 1 (at most num_envs are used); None: min(num_envs,
            os.cpu_count()).
        autoreset_mode: an `AutoresetMode` or its value ("next_step", "same_step", "disabled").
        max_episode_steps: None (the envs truncate themselves when the plan ends), or an int
            >= 1: each env is wrapped in Gymnasium's `TimeLimit` (as `gymnasium.make` does).
        batched: None (the batched step when the configuration allows it), False (each env
            steps on a Python thread) or True (the batched step; ValueError naming the reason
            when the configuration does not allow it).
        **env_kwargs: the `ETSCMarchEnv` arguments, the same for every env (`gymnasium.make_vec`
            passes the registered spec's kwargs and the caller's here). A name that is not an
            `ETSCMarchEnv` argument raises `TypeError` naming it and the valid names.

    Raises:
        ValueError: a bad `num_envs`, `num_threads`, `autoreset_mode` or `max_episode_steps`
            (naming it), a bad env argument (the env's own error), or render_mode="human".
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        num_threads: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        batched: bool | None = None,
        **env_kwargs: Any,
    ) -> None:
        owner = type(self).__name__
        unknown = sorted(set(env_kwargs) - set(ENV_ARGUMENTS))
        if unknown:
            raise TypeError(
                f"{owner}: unknown argument(s) {unknown}; valid: {list(_VECTOR_ARGUMENTS)} and "
                f"the ETSCMarchEnv arguments {list(ENV_ARGUMENTS)}"
            )
        num_envs = check_count(owner, "num_envs", num_envs)
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"{owner}: autoreset_mode must be one of {[m.value for m in AutoresetMode]}, "
                f"got {autoreset_mode!r}"
            ) from None
        if max_episode_steps is not None:
            check_count(owner, "max_episode_steps", max_episode_steps)
        if env_kwargs.get("render_mode") == "human":
            raise ValueError(
                f"{owner}: render_mode='human' is not supported (the viewer would run in the "
                "worker threads); use render_mode='rgb_array' or gymnasium.make_vec(..., "
                "vectorization_mode='sync')"
            )
        self._pool = EnvThreadPool(num_envs, num_threads, owner)
        self.num_threads: int = self._pool.num_threads
        self.env_kwargs: dict[str, Any] = dict(env_kwargs)
        self.envs: list[gymnasium.Env[np.ndarray, np.ndarray]] = []
        for _ in range(num_envs):
            env: gymnasium.Env[np.ndarray, np.ndarray] = ETSCMarchEnv(**env_kwargs)
            if max_episode_steps is not None:
                env = TimeLimit(env, int(max_episode_steps))
            self.envs.append(env)

        self.num_envs = num_envs
        first = self.envs[0]
        self.metadata = {**first.metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = first.render_mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

        self._env_obs: list[np.ndarray | None] = [None] * num_envs
        self._observations: Any = create_empty_array(
            self.single_observation_space, num_envs, np.zeros
        )
        self._rewards = np.zeros((num_envs,), dtype=np.float64)
        self._terminations = np.zeros((num_envs,), dtype=np.bool_)
        self._truncations = np.zeros((num_envs,), dtype=np.bool_)
        self._autoreset_envs = np.zeros((num_envs,), dtype=np.bool_)
        self._step_all = np.zeros((num_envs,), dtype=np.bool_)
        self._step_all.flags.writeable = False
        if batched not in (None, True, False):
            raise ValueError(f"{owner}: batched must be None, True or False, got {batched!r}")
        self._batched: BatchedSteps | None = None
        self.batch_reason: str = "batched=False" if batched is False else self._support()
        if batched is True and self.batch_reason:
            raise ValueError(
                f"{owner}: batched=True, but the batched step cannot run: {self.batch_reason}"
            )
        if not self.batch_reason:
            self._batched = BatchedSteps(self.envs, self.num_threads)

    @property
    def batched(self) -> bool:
        """True while a step of all the envs is one compiled call (see `batch_reason`)."""
        return self._batched is not None

    def _support(self) -> str:
        """Why the batched step cannot run these envs ("" when it can)."""
        for env in self.envs:
            reason = batch_support(env)
            if reason:
                return reason
        return ""

    # ---------------------------------------------------------------- reset and step
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the envs (those of `options["reset_mask"]`, else all); env i gets seed[i].

        Args:
            seed: None (fresh entropy), an int s (env i gets s + i) or one seed per env.
            options: passed to each env's reset; its optional "reset_mask" (bool array of
                shape (num_envs,), at least one True) picks the envs to reset.
        """
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, bool) or not isinstance(seed, (Integral, Sequence)):
            raise ValueError(
                f"reset: seed must be None, an int or a list of {n} ints or None, got {seed!r}"
            )
        elif isinstance(seed, Integral):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(
                    f"reset: a list of seeds must have num_envs={n} entries, got {len(seeds)}"
                )
        mask = np.ones((n,), dtype=np.bool_)
        if options is not None and "reset_mask" in options:
            options = dict(options)
            mask = _check_mask(options.pop("reset_mask"), n)
        self._terminations[mask] = False
        self._truncations[mask] = False
        self._autoreset_envs[mask] = False

        def reset_one(i: int) -> tuple[np.ndarray, dict[str, Any]] | None:
            if not mask[i]:
                return None
            return self.envs[i].reset(seed=seeds[i], options=options)

        batch = self._batched
        if batch is not None:
            for i in np.flatnonzero(mask).tolist():
                batch.sync(i)
        env_infos: list[dict[str, Any] | None] = [None] * n
        for i, result in enumerate(self._pool.map(reset_one)):
            if result is not None:
                self._env_obs[i], env_infos[i] = result
                if batch is not None:
                    batch.start_episode(i, result[0])
        infos: dict[str, Any] = {}
        for i, env_info in enumerate(env_infos):
            if env_info is not None:
                infos = self._add_info(infos, env_info, i)
        if batch is not None:
            return batch.observations(), infos
        return self._gather_observations(), infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env with its row of `actions` (shape (num_envs, d)), concurrently.

        Returns:
            (observations, rewards, terminations, truncations, infos), batched; with
            "next_step" autoreset an env whose episode ended at the previous step is reset
            instead of stepped (reward 0, not terminated, not truncated, the reset's info).
        """
        batch = self._batched
        rows = (
            self._batch_actions(actions)
            if batch is not None
            else list(iterate(self.action_space, actions))
        )
        if len(rows) != self.num_envs:
            raise ValueError(
                f"step: actions must have num_envs={self.num_envs} rows "
                f"(shape {self.action_space.shape}), got {len(rows)}"
            )
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._autoreset_envs.any():
            done = np.flatnonzero(self._autoreset_envs).tolist()
            raise RuntimeError(
                f"step: envs {done} ended their episode and autoreset_mode is 'disabled'; "
                "reset them first with reset(options={'reset_mask': mask})"
            )
        if batch is not None:
            assert isinstance(rows, np.ndarray)
            return self._batched_step(batch, rows)

        def step_one(i: int) -> _Step:
            env = self.envs[i]
            if mode == AutoresetMode.NEXT_STEP and self._autoreset_envs[i]:
                obs, info = env.reset()
                return obs, 0.0, False, False, info, None
            obs, reward, terminated, truncated, info = env.step(rows[i])
            if mode == AutoresetMode.SAME_STEP and (terminated or truncated):
                final = {"final_obs": obs, "final_info": info}
                obs, info = env.reset()
                return obs, float(reward), terminated, truncated, info, final
            return obs, float(reward), terminated, truncated, info, None

        infos: dict[str, Any] = {}
        for i, (obs, reward, terminated, truncated, info, final) in enumerate(
            self._pool.map(step_one)
        ):
            self._env_obs[i] = obs
            self._rewards[i] = reward
            self._terminations[i] = terminated
            self._truncations[i] = truncated
            if final is not None:
                infos = self._add_info(infos, final, i)
            infos = self._add_info(infos, info, i)
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        return (
            self._gather_observations(),
            np.copy(self._rewards),
            np.copy(self._terminations),
            np.copy(self._truncations),
            infos,
        )

    def _batch_actions(self, actions: Any) -> np.ndarray:
        """`actions` as a C-ordered float64 (num_envs, d) array; ValueError for bad ones."""
        n, d = self.num_envs, self.single_action_space.shape[0]  # type: ignore[index]
        if type(actions) is np.ndarray and actions.dtype.kind == "f" and actions.shape == (n, d):
            return np.ascontiguousarray(actions, dtype=np.float64)
        expected = f"a number array of shape ({n}, {d}) (num_envs rows of the env's action)"
        raw = number_array(actions, "step: actions", expected)
        if raw.ndim != 2 or raw.shape[0] != n:
            raise ValueError(
                f"step: actions must have num_envs={n} rows (shape ({n}, {d})), got shape "
                f"{raw.shape}"
            )
        if raw.shape[1] != d:
            raise ValueError(f"step: actions must be {expected}, got shape {raw.shape}")
        return np.ascontiguousarray(raw, dtype=np.float64)

    def _batched_step(
        self, batch: BatchedSteps, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One compiled call for the envs' steps; the (rare) resets in Python around it."""
        mode = self.autoreset_mode
        if not all(batch.started):
            raise RuntimeError("step: call reset() before step()")
        skip = self._step_all  # (read-only: no env skipped)
        resets: dict[int, dict[str, Any]] = {}
        if mode == AutoresetMode.NEXT_STEP and True in self._autoreset_envs.tolist():
            skip = self._autoreset_envs.copy()
            for i in np.flatnonzero(skip).tolist():
                batch.sync(i)
                obs_i, resets[i] = self.envs[i].reset()
                batch.start_episode(i, obs_i)
        obs, rewards, terminated, truncated, infos = batch.step(actions, skip)
        ended = np.logical_or(terminated, truncated)
        if (mode == AutoresetMode.SAME_STEP and ended.any()) or infos is None:
            infos = {}
            for i in range(self.num_envs):
                if i in resets:
                    infos = self._add_info(infos, resets[i], i)
                    continue
                info = batch.env_info(i)
                if mode == AutoresetMode.SAME_STEP and ended[i]:
                    final = {"final_obs": obs[i].copy(), "final_info": info}
                    batch.sync(i)
                    obs_i, info = self.envs[i].reset()
                    batch.start_episode(i, obs_i)
                    obs[i] = obs_i
                    infos = self._add_info(infos, final, i)
                infos = self._add_info(infos, info, i)
        self._terminations[:] = terminated
        self._truncations[:] = truncated
        self._autoreset_envs = ended
        return obs, rewards, terminated, truncated, infos

    def _sync(self) -> None:
        """Bring the envs' Python objects up to the batched step's state (before reading them)."""
        if self._batched is not None:
            self._batched.sync_all()

    def _reconfigure(self) -> None:
        """After `call` / `set_attr`: give the batch the envs' configuration again, or stop it."""
        batch = self._batched
        if batch is None:
            return
        self.batch_reason = self._support()
        if self.batch_reason:
            for i in range(self.num_envs):
                self._env_obs[i] = batch.observations()[i]
            batch.close()
            self._batched = None
            gymnasium.logger.warn(
                f"ETSCMarchVectorEnv: the envs' new configuration is not batched "
                f"({self.batch_reason}); each env steps on a Python thread from now on"
            )
            return
        for i in range(self.num_envs):
            batch.attach(i)

    def _gather_observations(self) -> np.ndarray:
        self._observations = concatenate(
            self.single_observation_space, self._env_obs, self._observations
        )
        return np.copy(self._observations)

    # ---------------------------------------------------------------- the rest of the API
    def render(self) -> tuple[RenderFrame, ...] | None:
        """Each env's frame (from the calling thread), as `SyncVectorEnv.render`."""
        self._sync()
        return tuple(env.render() for env in self.envs)  # type: ignore[misc]

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Each env's method `name` called with the arguments (or its attribute `name`)."""
        self._sync()
        results = []
        for env in self.envs:
            value = env.get_wrapper_attr(name)
            results.append(value(*args, **kwargs) if callable(value) else value)
        if any(callable(env.get_wrapper_attr(name)) for env in self.envs[:1]):
            self._reconfigure()  # a method may have changed the envs
        return tuple(results)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Each env's attribute `name`."""
        return self.call(name)

    def set_attr(self, name: str, values: list[Any] | tuple[Any, ...] | Any) -> None:
        """Set attribute `name` of each env: one value per env (list/tuple) or one for all."""
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(
                f"set_attr: values must have num_envs={self.num_envs} entries, got {len(values)}"
            )
        self._sync()
        for env, value in zip(self.envs, values, strict=True):
            env.set_wrapper_attr(name, value)
        self._reconfigure()

    @property
    def np_random_seed(self) -> tuple[int, ...]:  # type: ignore[override]
        """Each env's np_random seed."""
        return self.get_attr("np_random_seed")

    def close_extras(self, **kwargs: Any) -> None:
        """Close the envs and stop the thread pools."""
        if self._batched is not None:
            self._batched.close()
            self._batched = None
        for env in self.envs:
            env.close()
        self._pool.shutdown()


def _check_mask(mask: Any, n: int) -> np.ndarray:
    if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
        raise ValueError(
            f"reset: options['reset_mask'] must be a bool numpy array of shape ({n},), got {mask!r}"
        )
    if not mask.any():
        raise ValueError("reset: options['reset_mask'] must have at least one True entry")
    return mask
